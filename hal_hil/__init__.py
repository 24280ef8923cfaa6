"""hal-hil host: the CANopen master, drive drivers and the HAL/AL runtime."""
