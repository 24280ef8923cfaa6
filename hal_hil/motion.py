"""Moves, devices and the two drive drivers: the seed's prepare move / start move / wait.

* ``prepare_move``: trajectory tables for a GO table (the clamped quintic spline through its
  vias), the joint loading at each via from the host's dynamics model (inertia segments), and
  the limit check that refuses a move leaving [L1, L2], naming the joint and the segment.
* ``start_move``: a **device** of the joints named by a bit pattern (bit i = the i-th joint of
  the robot config); every joint of the device starts on the same SYNC.
* ``wait``: until every joint of the device has TERMINATED, or one has an ERROR (then the
  others are STOPPED: a lost or faulted drive stops its device).
* ``terminate``: motors stopped, brakes applied (disable operation), resting point determined.

Two drivers give the same operations (prepare, start, stop, terminate) to the runtime:
``CspDriver`` evaluates the quintics itself and streams target position + torque offset
(J a + G from the inertia segments) every SYNC, the path every CiA 402 drive supports;
``SegmentDriver`` downloads the tables by SDO and lets the drive follow them, reporting
progress, THEN tags and termination in TPDO3 (the seed's low-bus-load path).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

from hal_hil.clock import HostTimeoutError
from hal_hil.dynamics import ArmModel, InertiaSegment
from hal_hil.master import JointLink, Master
from hal_hil.tables import (
    INERTIA_TABLE_INDEX,
    LOCATION_TABLE_INDEX,
    encode_inertia,
    encode_location,
)
from hal_hil.trajectory import (
    GoTable,
    LocationSegment,
    Via,
    check_limits,
    location_tables,
    plan_at,
    segment_at,
)

logger = logging.getLogger(__name__)

STARTED, RUNNING, TERMINATED, ERROR, STOPPED = 0x01, 0x02, 0x04, 0x08, 0x10
MODE_CSP, MODE_SEGMENTS = 8, -1
CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE, CW_QUICK_STOP, CW_HALT = 0x06, 0x07, 0x0F, 0x02, 0x10F
SW_OE_MASK, SW_OE = 0x6F, 0x27
SW_TARGET_REACHED, SW_FOLLOWING = 0x0400, 0x1000


class MoveError(RuntimeError):
    """A move that cannot be prepared or started; the message says which joint and why."""


@dataclass
class Move:
    go: GoTable
    location: list[list[LocationSegment]]
    inertia: list[list[InertiaSegment]] | None

    @property
    def duration_s(self) -> float:
        return sum(v.duration_ms for v in self.go.vias) * 1e-3


def _feed_forward(loc: Sequence[LocationSegment], ine: Sequence[InertiaSegment] | None,
                  t: float) -> tuple[float, float]:
    """Set point and the seed's J a + G at time t into a joint's table (held at the end)."""
    p, _, a = plan_at(loc, t)
    if ine is None:
        return p, 0.0
    k, s = segment_at(loc, t)
    i = ine[min(k, len(ine) - 1)]
    return p, (i.j1 * s + i.j0) * a + (i.g1 * s + i.g0)


class CspDriver:
    """Cyclic synchronous position: the host streams every SYNC."""

    mode = MODE_CSP

    def __init__(self, master: Master, link: JointLink) -> None:
        self.master, self.link = master, link
        self.loc: list[LocationSegment] = []
        self.ine: list[InertiaSegment] | None = None
        self.k0: int | None = None
        self.feed_forward = True
        self.status = 0
        self.end_time = 0.0

    def prepare(self, loc: list[LocationSegment], ine: list[InertiaSegment] | None) -> None:
        self.loc, self.ine = loc, ine
        self.end_time = sum(s.duration_ms for s in loc) * 1e-3
        self.status = 0

    def hold(self, gravity: float = 0.0) -> None:
        """Before enabling: the target is where the joint is (no jump at transition 4), with
        the gravity load as torque offset so the axis does not sag when its brake opens."""
        self.master.target(self.link.cfg.node_id, self.link.position,
                           gravity if self.feed_forward else 0.0)

    def start(self, k0: int) -> None:
        self.k0 = k0
        self.status = STARTED | RUNNING

    def time_at(self, k: int) -> float | None:
        """Time into the move of SYNC k + 1 (what is sent after SYNC k), None if not due."""
        if self.k0 is None or k + 1 < self.k0 or not self.status & RUNNING:
            return None
        return (k + 1 - self.k0) * self.master.cfg.sync_period_us * 1e-6

    def on_sync(self, k: int, torque: float | None = None) -> None:
        """SYNC k went out: send the target the drive latches at SYNC k + 1, with ``torque``
        (from the runtime's inverse dynamics) or the seed's J a + G as torque offset."""
        t = self.time_at(k)
        if t is None:
            return
        self.link.estimator.jcb.traj = segment_at(self.loc, t)[0]
        if torque is not None:
            self.master.target(self.link.cfg.node_id, plan_at(self.loc, t)[0],
                               torque if self.feed_forward else 0.0)
            return
        p, tau = _feed_forward(self.loc, self.ine if self.feed_forward else None, t)
        self.master.target(self.link.cfg.node_id, p, tau)

    def update(self, k: int) -> None:
        if self.k0 is None or not self.status & RUNNING:
            return
        t = (k - self.k0) * self.master.cfg.sync_period_us * 1e-6
        if t > self.end_time and self.link.statusword & SW_TARGET_REACHED:
            self.status = (self.status & ~RUNNING) | TERMINATED

    def stop(self) -> None:
        self.status = (self.status & ~RUNNING) | STOPPED
        self.master.controlword(self.link.cfg.node_id, CW_QUICK_STOP, self.mode)


class SegmentDriver(CspDriver):
    """Segment tables: downloaded by SDO, followed by the drive, progress in TPDO3."""

    mode = MODE_SEGMENTS

    def prepare(self, loc: list[LocationSegment], ine: list[InertiaSegment] | None) -> None:
        super().prepare(loc, ine)
        m, link = self.master, self.link
        m.download_block(link, LOCATION_TABLE_INDEX, 0, encode_location(loc))
        if ine is not None:
            m.download_block(link, INERTIA_TABLE_INDEX, 0, encode_inertia(ine))
        got = m._sdo_read(link, LOCATION_TABLE_INDEX + 1)
        if got != len(loc):
            raise MoveError(f"joint {link.cfg.name}: drive holds {got} location segments, "
                            f"{len(loc)} were sent")

    def hold(self, gravity: float = 0.0) -> None:
        pass

    def start(self, k0: int) -> None:
        self.k0 = k0
        self.status = STARTED | RUNNING

    def on_sync(self, k: int, torque: float | None = None) -> None:
        """Arm the table (0x2300 bit 0 by RPDO3) right after SYNC k0 - 1: the drive starts
        it at SYNC k0, together with every other joint of the device."""
        if self.k0 is not None and k + 1 == self.k0:
            self.master.send(0x400 + self.link.cfg.node_id, b"\x01\x00")

    def update(self, k: int) -> None:
        js = self.link.joint_status
        ended = js & (TERMINATED | ERROR | STOPPED)
        if self.status & RUNNING and js & STARTED and ended:  # (settling ends the move)
            self.status = (self.status & ~RUNNING) | ended


@dataclass
class Device:
    """The seed's device: the joints started together and the status of each."""

    drivers: list[CspDriver]
    start_sync: int = 0
    stopped_by: str | None = None
    errors: dict[str, int] = field(default_factory=dict)

    @property
    def jcount(self) -> int:
        return len(self.drivers)

    @property
    def rcount(self) -> int:
        return sum(1 for d in self.drivers if d.status & RUNNING)

    def status(self) -> dict[str, int]:
        return {d.link.cfg.name: d.status for d in self.drivers}

    @property
    def finished(self) -> bool:
        return self.rcount == 0


def go_from_here(start: Sequence[float], offsets: Sequence[Sequence[float]],
                 duration_ms: int) -> GoTable:
    """A GO table through vias at ``offsets`` from ``start``, THEN tags 1, 2, ..."""
    return GoTable(tuple(float(q) for q in start), tuple(
        Via(tuple(float(q) + float(o) for q, o in zip(start, off, strict=True)), duration_ms,
            i + 1) for i, off in enumerate(offsets)))


class MotionRuntime:
    @classmethod
    def running(cls, master: Master, settle_s: float = 0.05) -> MotionRuntime:
        """Boot the robot, produce SYNC, let it settle; with the config's dynamics model."""
        master.boot()
        master.start_sync()
        master.clock.sleep(settle_s)
        cfg = master.cfg
        model = ArmModel(cfg.model, [j.name for j in cfg.joints]) if cfg.model else None
        return cls(master, model)

    def positions(self) -> list[float]:
        return [d.link.position for d in self.drivers]

    def __init__(self, master: Master, model: ArmModel | None = None) -> None:
        self.master = master
        self.model = model
        names = [j.name for j in master.cfg.joints]
        self.drivers: list[CspDriver] = []
        for jc in master.cfg.joints:
            link = master.joints[jc.node_id]
            cls = SegmentDriver if jc.mode == "segments" else CspDriver
            self.drivers.append(cls(master, link))
        self.names = names
        self.device: Device | None = None
        master.on_sync.append(self._on_sync)
        master.on_emcy = self._on_emcy
        master.on_lost = self._on_lost

    # ---- events -------------------------------------------------------------------------------
    def _on_sync(self, k: int) -> None:
        dev = self.device
        if dev is None:
            return
        for d in dev.drivers:
            d.update(k)
        torques = self._inverse_dynamics(dev, k)
        for d in dev.drivers:
            d.on_sync(k, None if torques is None else torques[self.drivers.index(d)])

    def _inverse_dynamics(self, dev: Device, k: int) -> list[float] | None:
        """Torques for the whole arm's planned motion at the next SYNC (CSP joints of the
        device move, the others hold where they are); None without a model."""
        if self.model is None:
            return None
        q, qd, qdd = [], [], []
        any_due = False
        for d in self.drivers:
            t = d.time_at(k) if d in dev.drivers and d.mode == MODE_CSP else None
            if t is None:
                q.append(d.link.position)
                qd.append(0.0)
                qdd.append(0.0)
            else:
                any_due = True
                # the drive reaches this target at the end of the coming period, moving through
                # the previous one meanwhile: the torque that period needs is the plan's
                # half a period earlier
                p, v, a = plan_at(d.loc, max(0.0, t - self.ff_lead_s))
                q.append(p)
                qd.append(v)
                qdd.append(a)
        return list(self.model.inverse(q, qd, qdd)) if any_due else None

    def _fail(self, link: JointLink, why: str) -> None:
        dev = self.device
        if dev is None:
            return
        for d in dev.drivers:
            if d.link is link:
                d.status = (d.status & ~RUNNING) | ERROR
                dev.errors[link.cfg.name] = link.error_code
        if dev.stopped_by is None:
            dev.stopped_by = why
            for d in dev.drivers:
                if d.status & RUNNING:
                    d.stop()

    def _on_emcy(self, link: JointLink, code: int) -> None:
        logger.warning("node %d (%s): EMCY 0x%04X", link.cfg.node_id, link.cfg.name, code)
        self._fail(link, f"EMCY 0x{code:04X} from {link.cfg.name}")

    def _on_lost(self, link: JointLink) -> None:
        self._fail(link, f"{link.cfg.name} lost")

    # ---- the seed's instructions -----------------------------------------------------------------
    def prepare_move(self, go: GoTable) -> Move:
        loc = location_tables(go)
        check_limits(loc, [j.limits for j in self.master.cfg.joints], self.names)
        inertia = self.model.inertia_tables(go.start, loc) if self.model is not None else None
        return Move(go, loc, inertia)

    enable_timeout_s = 2.0  # real time on a loaded machine may want more

    @property
    def ff_lead_s(self) -> float:
        return self.master.cfg.sync_period_us * 1e-6 * self.ff_shift_periods

    ff_shift_periods = 0.5

    def enable(self, mask: int, timeout_s: float | None = None) -> list[CspDriver]:
        timeout_s = self.enable_timeout_s if timeout_s is None else timeout_s
        drivers = [d for i, d in enumerate(self.drivers) if mask >> i & 1]
        if not drivers:
            raise MoveError(f"bit pattern 0x{mask:X} names no joint")
        m = self.master
        gravity = [0.0] * len(self.drivers)
        if self.model is not None:
            _, g = self.model.loading([d.link.position for d in self.drivers])
            gravity = list(g)
        for i, d in enumerate(self.drivers):
            if d in drivers:
                d.hold(gravity[i])
        for cw in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE):
            for d in drivers:
                m.controlword(d.link.cfg.node_id, cw, d.mode)
        try:
            # enabled, brakes open and settled where they hold (target reached), so a move
            # starts from rest and not from the transient of a brake letting go
            m.clock.wait_until(lambda: all(
                d.link.statusword & SW_OE_MASK == SW_OE
                and (d.mode != MODE_CSP or (d.link.statusword & SW_FOLLOWING
                                            and d.link.statusword & SW_TARGET_REACHED))
                for d in drivers), timeout_s, "Operation enabled with the brakes open")
        except HostTimeoutError as exc:
            bad = [d.link.cfg.name for d in drivers
                   if d.link.statusword & SW_OE_MASK != SW_OE]
            raise MoveError(f"{exc} (not enabled: {', '.join(bad) or 'brakes still closed'})") \
                from None
        return drivers

    def start_move(self, move: Move, mask: int) -> Device:
        drivers = self.enable(mask)
        for i, d in enumerate(self.drivers):
            if mask >> i & 1:
                d.prepare(move.location[i], move.inertia[i] if move.inertia else None)
        # all joints of the device on the same SYNC: the first one whose targets can still be
        # sent after the next SYNC
        k0 = self.master.sync_count + 2
        for d in drivers:
            d.start(k0)
        self.device = Device(drivers, k0)
        return self.device

    def wait(self, device: Device, timeout_s: float) -> Device:
        self.master.clock.wait_until(lambda: device.finished, timeout_s,
                                     "the device to finish")
        return device

    def terminate(self, device: Device, timeout_s: float = 1.0) -> dict[str, float]:
        """Stop the motors, apply the brakes (disable operation), determine resting points."""
        m = self.master
        for d in device.drivers:
            m.controlword(d.link.cfg.node_id, CW_SWITCH_ON, d.mode)
        m.clock.wait_until(lambda: all(d.link.statusword & 0x6F in (0x23, 0x21, 0x40, 0x08)
                                       or d.link.lost for d in device.drivers), timeout_s,
                           "the brakes to close")
        rest = {}
        for d in device.drivers:
            rest[d.link.cfg.name] = d.link.estimator.mark_resting_point()
        self.device = None
        return rest
