"""Random frames into the embedded rack (issue 10, scope 3): nothing may crash or hang, no
single frame may cost unbounded work, and afterwards an NMT reset node brings every drive back
to a state a master can configure.

Every SDO request the drive answers with an abort is checked to have left its object store as
it was (a refused input changes no state). Frames are seeded (the same seed, the same frames)
and weighted toward what a drive listens to: NMT, SYNC, its RPDOs, SDO requests (random, and
well-formed ones to random objects) and heartbeats, with a share of other identifiers; lengths
0-8, random bytes. Virtual time moves 0-2 ms between frames. ``bench/fuzz_rack.py`` runs a
million; a test runs a few thousand.
"""

from __future__ import annotations

import logging
import random
import struct
import time
from dataclasses import dataclass, field

import can

from firmware_model.cia402 import State
from firmware_model.nmt import NmtState
from sim_bridge.embedded import EmbeddedArm

SDO_COMMANDS = (0x40, 0x2F, 0x2B, 0x23, 0x22, 0x60, 0x70, 0x00, 0x10, 0xA0, 0xA4, 0xC2, 0xC0,
                0x80, 0x21)
OBJECTS = (0x1000, 0x1006, 0x1016, 0x1017, 0x1400, 0x1401, 0x1600, 0x1601, 0x1800, 0x1A00,
           0x6040, 0x6060, 0x607A, 0x6081, 0x6085, 0x2100, 0x2200, 0x2300, 0x2600, 0x60C2)


@dataclass
class FuzzReport:
    frames: int = 0
    seconds: float = 0.0
    bus_s: float = 0.0
    slowest_s: float = 0.0
    slowest_frame: str = ""
    errors: list[str] = field(default_factory=list)
    not_recovered: list[str] = field(default_factory=list)
    sdo_requests: int = 0
    sdo_refused: int = 0  # answered with an abort; each checked to have changed nothing

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds else 0.0


def random_frame(rng: random.Random, node_ids: list[int]) -> tuple[int, bytes]:
    """One frame a drive might see: weighted toward its own services."""
    node = rng.choice(node_ids)
    r = rng.random()
    if r < 0.03:
        return 0x080, bytes(rng.randrange(256) for _ in range(rng.choice((0, 0, 0, 1, 2))))
    if r < 0.06:
        cmd = rng.choice((0x01, 0x02, 0x80, 0x81, 0x82, rng.randrange(256)))
        return 0x000, bytes([cmd, rng.choice((0, node, rng.randrange(128)))])
    if r < 0.35:
        return 0x600 + node, _sdo_request(rng)
    if r < 0.60:
        cob = rng.choice((0x200, 0x300, 0x400, 0x500)) + node
        return cob, bytes(rng.randrange(256) for _ in range(rng.randrange(9)))
    if r < 0.65:
        return 0x700 + rng.randrange(1, 128), bytes([rng.choice((0x00, 0x04, 0x05, 0x7F))])
    return rng.randrange(0x800), bytes(rng.randrange(256) for _ in range(rng.randrange(9)))


def _sdo_request(rng: random.Random) -> bytes:
    if rng.random() < 0.5:
        return bytes(rng.randrange(256) for _ in range(8 if rng.random() < 0.9 else
                                                      rng.randrange(9)))
    cmd = rng.choice(SDO_COMMANDS)
    index, sub = rng.choice(OBJECTS), rng.choice((0, 1, 2, 3, rng.randrange(256)))
    value = rng.choice((0, 1, 8, 10_000, 0x7FFFFFFF, 0xFFFFFFFF, rng.randrange(1 << 32)))
    return struct.pack("<BHBI", cmd, index, sub, value)


def fuzz(frames: int, seed: int = 0, progress=None) -> FuzzReport:
    """Send ``frames`` random frames into a fresh embedded rack, then reset it and check."""
    rng = random.Random(seed)
    report = FuzzReport()
    rack_log = logging.getLogger("sim_bridge.rack")
    level = rack_log.level
    rack_log.setLevel(logging.ERROR)  # SYNC lost / found again, thousands of times: expected
    arm = EmbeddedArm()
    # the fuzzer reads nothing back: without a listener the host side's receive queue would
    # keep every frame the rack sent (an in-process bus queues for recv() without bound)
    answers: list[bytes] = []
    arm.host_bus.add_listener(lambda m: answers.append(bytes(m.data))
                              if 0x581 <= m.arbitration_id <= 0x5FF else None)
    try:
        ids = [n.id for n in arm.nodes]
        by_id = {n.id: n for n in arm.nodes}
        t0 = time.perf_counter()
        for k in range(frames):
            can_id, data = random_frame(rng, ids)
            msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
            # an SDO request the drive refuses must leave its object store as it was
            node = by_id.get(can_id - 0x600) if 0x601 <= can_id <= 0x67F else None
            before = _store_state(node) if node is not None else None
            answers.clear()
            start = time.perf_counter()
            try:
                arm.host_bus.send(msg)
                if before is not None:
                    report.sdo_requests += 1
                    if answers and answers[-1][:1] == b"\x80":
                        report.sdo_refused += 1
                        if _store_state(node) != before:
                            report.errors.append(
                                f"frame {k} {can_id:03X}#{data.hex().upper()}: refused "
                                f"({answers[-1].hex().upper()}) but the object store changed")
                arm.run_for(rng.choice((0.0, 0.0001, 0.0005, 0.001, 0.002)))
            except can.CanError:
                arm.run_for(0.01)  # a full transmit queue: the bus drains, as on a real bus
            except Exception as exc:  # every escape is a finding
                report.errors.append(f"frame {k} {can_id:03X}#{data.hex().upper()}: "
                                     f"{type(exc).__name__}: {exc}")
            took = time.perf_counter() - start
            if took > report.slowest_s:
                report.slowest_s, report.slowest_frame = took, f"{can_id:03X}#{data.hex().upper()}"
            if progress is not None:
                progress(k)
        report.frames = frames
        report.seconds = time.perf_counter() - t0
        report.bus_s = arm.wire.now_ns * 1e-9
        report.not_recovered = recovered_after_reset(arm)
    finally:
        arm.close()
        rack_log.setLevel(level)
    return report


def _store_state(node) -> dict:
    """What a refused SDO request must not change: every value the drive holds."""
    return {i: dict(subs) for i, subs in node.store.data_store.items()}


def recovered_after_reset(arm: EmbeddedArm) -> list[str]:
    """NMT reset node to all, then each drive must be pre-operational in Switch on disabled
    and answer an SDO upload of 0x1000: a state a master can configure. What is not, named."""
    arm.run_for(0.05)
    answers: list[can.Message] = []
    arm.host_bus.add_listener(lambda m: answers.append(m) if 0x581 <= m.arbitration_id <= 0x5FF
                              else None)
    arm.host_bus.send(can.Message(arbitration_id=0x000, data=bytes([0x81, 0]),
                                  is_extended_id=False))
    arm.run_for(0.05)
    bad = []
    for n in arm.nodes:
        answers.clear()
        arm.host_bus.send(can.Message(arbitration_id=0x600 + n.id,
                                      data=bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]),
                                      is_extended_id=False))
        arm.run_for(0.01)
        ok = [m for m in answers if m.arbitration_id == 0x580 + n.id and m.data[0] == 0x43]
        if n.nmt.state != NmtState.PRE_OPERATIONAL or \
                n.drive.sm.state != State.SWITCH_ON_DISABLED or not ok:
            bad.append(f"node {n.id}: {n.nmt.state.name}, {n.drive.sm.state.name}, "
                       f"SDO {'answered' if ok else 'silent'}")
    return bad
