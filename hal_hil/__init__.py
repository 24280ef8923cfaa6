"""hal-hil host: the CANopen master, drive drivers and the HAL/AL runtime."""

from hal_hil.compiled import guard

guard()  # before any module that may be compiled: a stale build never runs
