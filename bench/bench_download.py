"""Segment-table download of 6 joints x 50 segments (issue 4), block against segmented SDO.

The host's master downloads a 50-segment location table (1600 bytes) to each of the six drives
of the embedded robot, once by SDO block download (what the segment driver uses) and once by
segmented SDO, in the same run. The in-process bus models the wire at 1 Mbit/s, so the bus time
is each frame's exact stuffed length; the minimum is the payload alone in full 8-byte frames of
the same COB-ID.

Run:  python bench/bench_download.py
"""

from __future__ import annotations

import json

from hal_hil.can_timing import frame_bits, payload_minimum_frames
from hal_hil.embedded import EmbeddedRobot
from hal_hil.tables import LOCATION_TABLE_INDEX, encode_location
from hal_hil.trajectory import LocationSegment


def table() -> bytes:
    return encode_location([LocationSegment((0.0, 0.0, 0.0, 0.0, 0.01 * i, 0.001 * i), 100, i)
                            for i in range(50)])


def run(block: bool) -> dict:
    data = table()
    with EmbeddedRobot() as robot:
        m = robot.master
        m.boot()
        wire = robot.arm.wire
        frames: list[tuple[int, bytes]] = []
        wire.monitors.append(lambda msg: frames.append((msg.arbitration_id, bytes(msg.data))))
        t0 = wire.now_ns
        for link in m.joints.values():
            if block:
                m.download_block(link, LOCATION_TABLE_INDEX, 0, data)
            else:
                m.write(link, LOCATION_TABLE_INDEX, 0, data)
        elapsed = wire.now_ns - t0
        sdo = [(c, d) for c, d in frames if 0x581 <= c <= 0x67F]
        bits = sum(frame_bits(c, d) for c, d in sdo)
        assert all(n.store.value(0x2101) == 50 for n in robot.arm.nodes)
    minimum = 6 * payload_minimum_frames(len(data))
    min_bits = 6 * sum(frame_bits(0x601, bytes(8)) for _ in range(payload_minimum_frames(
        len(data))))
    return {"transfer": "block" if block else "segmented", "payload_bytes": 6 * len(data),
            "frames": len(sdo), "payload_minimum_frames": minimum,
            "frames_over_minimum": round(len(sdo) / minimum, 2),
            "bus_time_ms_1mbit": round(bits / 1e3, 2),
            "minimum_bus_time_ms_1mbit": round(min_bits / 1e3, 2),
            "bus_time_over_minimum": round(bits / min_bits, 2),
            "virtual_time_elapsed_ms": round(elapsed / 1e6, 2)}


def main() -> None:
    out = {"benchmark": "6 joints x 50 location segments by SDO",
           "cases": [run(True), run(False)]}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
