"""The wrist force/torque sensor's object map as data, and its EDS rendered from it.

One table for both sides, as the drive's ``object_map.py`` is: :func:`render_eds` writes
``configs/ft_sensor.eds`` (the file a master loads, and the node too: its dictionary is that
EDS), and ``ft_sensor.py`` binds the reads and writes named here. A test checks that the
committed EDS is what :func:`render_eds` writes; after editing the table run::

    python -c "from firmware_model.ft_sensor_objects import write_eds; write_eds()"

The device follows CiA 404 (measuring devices) as far as an analog-input device needs it:
device type 0x00020194 (0x0194 = 404, additional information 0x0002 = analog input function
block), the six process values in 0x7130 (AI input PV, INTEGER16, channel 1..6 = Fx Fy Fz Tx
Ty Tz) and their status in 0x6150 (AI status: bit 0 not valid, bit 1 positive overload, bit 2
negative overload). CiA 404 scales an integer PV by decimal digits and a physical unit; this
sensor states its resolution directly instead, in the manufacturer record 0x2A10 (REAL32: N
per count, N m per count), and adds a tare (0x2A11 bias, 0x2A12 tare command). docs/ft-sensor.md
has every object.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

from firmware_model import eds_render
from firmware_model.object_map import I16, REAL32, U8, U16, U32, VSTRING, Obj, Var, group, var

FT_EDS_NAME: Final = "ft_sensor.eds"
DEVICE_TYPE: Final = 0x00020194  # CiA 404, analog input function block
VENDOR_ID: Final = 0x00000A1A  # hal-hil (as the drive)
PRODUCT_CODE: Final = 0x00000404
SERIAL_BASE: Final = "0x46540000"  # "FT", + node id

FORCE_RESOLUTION: Final = 0.01  # N per count: +-327.67 N full scale
TORQUE_RESOLUTION: Final = 0.001  # N m per count: +-32.767 N m full scale
FULL_SCALE: Final = 32767  # counts; -32768 is never sent (a symmetric range)

PV: Final = 0x7130  # AI input PV (INTEGER16), sub 1..6
AI_STATUS: Final = 0x6150  # AI status (U8), sub 1..6
RESOLUTION: Final = 0x2A10  # sub 1 force (N/count), sub 2 torque (N m/count), REAL32 ro
TARE: Final = 0x2A11  # sub 1..6 bias (N, N m) subtracted before scaling, REAL32 rw
TARE_COMMAND: Final = 0x2A12  # write 1: bias = the wrench now; reads 0
AXES: Final = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")

# default TPDOs: (COB-ID, transmission type, entries); both every SYNC
TPDOS: Final = (("$NODEID+0x180", "0x01", ("0x71300110", "0x71300210", "0x71300310")),
                ("$NODEID+0x280", "0x01", ("0x71300410", "0x71300510", "0x71300610")))


def objects() -> tuple[Obj, ...]:
    """Every object of the sensor's dictionary, by index."""
    objs: list[Obj] = [
        var(0x1000, "Device type", U32, "ro", f"0x{DEVICE_TYPE:08X}"),
        var(0x1001, "Error register", U8, "ro", "0", pdo=True, read="error_register"),
    ]
    history = group(0x1003, "Pre-defined error field", "array",
                    {i: Var(f"Standard error field {i}", U32, "ro", "0", read="error_field")
                     for i in range(1, 9)}, write="error_history")
    history.subs[0] = Var("Number of errors", U8, "rw", "0", read="error_count")
    history.command = True
    objs += [
        history,
        var(0x1005, "COB-ID SYNC", U32, "rw", "0x00000080", write="sync_cob_id"),
        var(0x1006, "Communication cycle period", U32, "rw", "0", write="cycle_period"),
        var(0x1008, "Manufacturer device name", VSTRING, "const", "hal-hil wrist F/T sensor"),
        var(0x1009, "Manufacturer hardware version", VSTRING, "const", "sim-1"),
        var(0x100A, "Manufacturer software version", VSTRING, "const", "0.1.0"),
        var(0x1014, "COB-ID EMCY", U32, "rw", "$NODEID+0x80", write="emcy_cob_id"),
        var(0x1015, "Inhibit time EMCY", U16, "rw", "0", write="emcy_inhibit"),
        group(0x1016, "Consumer heartbeat time", "array",
              {1: Var("Consumer heartbeat time 1", U32, "rw", "0"),
               2: Var("Consumer heartbeat time 2", U32, "rw", "0")},
              write="heartbeat_consumer"),
        var(0x1017, "Producer heartbeat time", U16, "rw", "0", write="heartbeat_producer"),
        group(0x1018, "Identity object", "record", {
            1: Var("Vendor-ID", U32, "ro", f"0x{VENDOR_ID:08X}"),
            2: Var("Product code", U32, "ro", f"0x{PRODUCT_CODE:08X}"),
            3: Var("Revision number", U32, "ro", "0x00010000"),
            4: Var("Serial number", U32, "ro", f"$NODEID+{SERIAL_BASE}"),
        }),
    ]
    for n, (cob, ttype, _) in enumerate(TPDOS):
        objs.append(group(0x1800 + n, f"TPDO{n + 1} communication parameter", "record", {
            1: Var("COB-ID used by TPDO", U32, "rw", cob),
            2: Var("Transmission type", U8, "rw", ttype),
            3: Var("Inhibit time", U16, "rw", "0"),
            5: Var("Event timer", U16, "rw", "0")}, write="pdo"))
    for n, (_, _, entries) in enumerate(TPDOS):
        subs = {i: Var(f"Mapped object {i}", U32, "rw", "0") for i in range(1, 9)}
        for i, e in enumerate(entries, 1):
            subs[i].default = e
        mapping = group(0x1A00 + n, f"TPDO{n + 1} mapping parameter", "record", subs,
                        write="pdo")
        mapping.subs[0] = Var("Number of mapped objects", U8, "rw", str(len(entries)))
        objs.append(mapping)
    objs += [
        group(RESOLUTION, "Resolution", "record", {
            1: Var("Force resolution (N per count)", REAL32, "ro", repr(FORCE_RESOLUTION)),
            2: Var("Torque resolution (N m per count)", REAL32, "ro",
                   repr(TORQUE_RESOLUTION))}),
        group(TARE, "Tare (bias subtracted before scaling)", "array",
              {i + 1: Var(f"Bias {a} ({'N' if i < 3 else 'N m'})", REAL32, "rw", "0.0")
               for i, a in enumerate(AXES)}, write="tare"),
        var(TARE_COMMAND, "Tare command (1: bias = the wrench now)", U8, "rw", "0", high="1",
            read="tare_command", write="tare_now", command=True),
        group(AI_STATUS, "AI status (bit 0 not valid, 1 positive overload, 2 negative "
              "overload)", "array",
              {i + 1: Var(f"AI status {a}", U8, "ro", "0", pdo=True, read="ai_status")
               for i, a in enumerate(AXES)}),
        group(PV, "AI input PV", "array",
              {i + 1: Var(f"AI input PV {a}", I16, "ro", "0", pdo=True, read="pv")
               for i, a in enumerate(AXES)}),
    ]
    return tuple(sorted(objs, key=lambda o: o.index))


def render_eds() -> str:
    """The sensor's EDS (CiA 306 format, the drive's writer: ``eds_render``)."""
    return eds_render.render(objects(), eds_render.DeviceInfo(
        FT_EDS_NAME, "hal-hil wrist force/torque sensor (CiA 404 analog inputs, 6 axes)",
        "firmware_model/ft_sensor_objects.py", "hal-hil", VENDOR_ID,
        "hal-hil wrist F/T sensor", PRODUCT_CODE, rpdos=0, tpdos=len(TPDOS),
        dummies=(0,) * 7))


def write_eds(path: str | Path | None = None) -> Path:
    """Write :func:`render_eds` to ``path`` (default ``configs/ft_sensor.eds``)."""
    from hal_hil.project import CONFIGS

    target = Path(path) if path is not None else CONFIGS / FT_EDS_NAME
    target.write_text(render_eds())
    return target


__all__ = ["AI_STATUS", "AXES", "DEVICE_TYPE", "FORCE_RESOLUTION", "FT_EDS_NAME", "FULL_SCALE",
           "PRODUCT_CODE", "PV", "RESOLUTION", "TARE", "TARE_COMMAND", "TORQUE_RESOLUTION",
           "TPDOS", "VENDOR_ID", "objects", "render_eds", "write_eds"]
