"""Moves and devices: the seed's prepare move / start move / wait / terminate.

* ``prepare_move``: trajectory tables for a GO table (the clamped quintic spline through its
  vias), the joint loading at each via from the host's dynamics model (inertia segments), and
  the limit check that refuses a move leaving [L1, L2], naming the joint and the segment.
* ``start_move``: a **device** of the joints named by a bit pattern (bit i = the i-th joint of
  the robot config); every joint of the device starts on the same SYNC.
* ``wait``: until every joint of the device has TERMINATED, or one has an ERROR (then the
  others are STOPPED: a lost or faulted drive stops its device). A drive that booted again is
  re-configured meanwhile (or, if it refuses, named in the device's failures).
* ``terminate``: motors stopped, brakes applied (disable operation), resting point determined.

The joints are moved by the drivers of ``joint_drivers`` (CSP or segment tables, per joint).
``MotionRuntime`` is a context manager: leaving it by any way stops every drive the host enabled
(``Master.stop_drives``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from hal_hil import cia402, drive_monitors
from hal_hil.clock import HostTimeoutError
from hal_hil.drives import MODE_DISPLAY
from hal_hil.dynamics import ArmModel, InertiaSegment
from hal_hil.joint_drivers import (
    DRIVERS,
    ERROR,
    RUNNING,
    STARTED,
    STOPPED,
    TERMINATED,
    JointDriver,
    MoveError,
)
from hal_hil.joint_link import JointLink, WindowWatch
from hal_hil.master import Master
from hal_hil.trajectory import GoTable, LocationSegment, Via, check_limits, location_tables

logger = logging.getLogger(__name__)

__all__ = [
    "ERROR",
    "RUNNING",
    "STARTED",
    "STOPPED",
    "TERMINATED",
    "Device",
    "MotionRuntime",
    "Move",
    "MoveError",
    "go_from_here",
]


@dataclass
class Move:
    go: GoTable
    location: list[list[LocationSegment]]
    inertia: list[list[InertiaSegment]] | None

    @property
    def duration_s(self) -> float:
        return sum(v.duration_ms for v in self.go.vias) * 1e-3


@dataclass
class Device:
    """The seed's device: the joints started together and the status of each."""

    drivers: list[JointDriver]
    start_sync: int = 0
    stopped_by: str | None = None
    errors: dict[str, int] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)  # joint -> why it cannot go on
    voltage_off: set[str] = field(default_factory=set)  # joints sent disable voltage
    final: dict[str, int] | None = None  # the status when it was terminated

    @property
    def jcount(self) -> int:
        return len(self.drivers)

    @property
    def rcount(self) -> int:
        return sum(1 for d in self.drivers if d.status & RUNNING)

    def status(self) -> dict[str, int]:
        """Per joint; frozen at termination (the joints' drivers serve the next device)."""
        if self.final is not None:
            return dict(self.final)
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
    """The seed's motion instructions over one master (a context manager: leaving it stops
    every drive the host enabled)."""

    enable_timeout_s = 2.0  # real time on a loaded machine may want more
    # the drive reaches a CSP target at the end of the coming period, moving through the
    # previous one meanwhile: the torque that period needs is the plan's half a period earlier
    ff_shift_periods = 0.5

    @classmethod
    def running(cls, master: Master, settle_s: float = 0.05) -> MotionRuntime:
        """Boot the robot, produce SYNC, let it settle; with the config's dynamics model."""
        master.boot()
        master.start_sync()
        master.clock.sleep(settle_s)
        cfg = master.cfg
        model = ArmModel(cfg.model, [j.name for j in cfg.joints]) if cfg.model else None
        return cls(master, model)

    def __init__(self, master: Master, model: ArmModel | None = None) -> None:
        self.master = master
        self.model = model
        self.names = [j.name for j in master.cfg.joints]
        self.drivers: list[JointDriver] = [
            DRIVERS[jc.mode](master, master.joints[jc.node_id]) for jc in master.cfg.joints]
        self._index = {d: i for i, d in enumerate(self.drivers)}  # driver -> its joint
        self.devices: list[Device] = []  # started and not yet terminated, disjoint joints
        # asked first about each EMCY: True when it is a hardware monitor's trip that a
        # program armed and takes as its monitor firing (hal_hil.runtime.drive_armed)
        self.on_trip: Callable[[JointLink, int], bool] | None = None
        master.on_sync.append(self._on_sync)
        master.on_emcy = self._on_emcy
        master.on_lost = self._on_lost

    def __enter__(self) -> MotionRuntime:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    @property
    def device(self) -> Device | None:
        """The device started last and not yet terminated."""
        return self.devices[-1] if self.devices else None

    def shutdown(self) -> list[str]:
        """Stop every device and every drive the host enabled; returns what could not be
        confirmed stopped (see ``Master.stop_drives``)."""
        for dev in self.devices:
            for d in dev.drivers:
                if d.status & RUNNING:
                    d.status = (d.status & ~RUNNING) | STOPPED
            dev.stopped_by = dev.stopped_by or "the host stopped"
        return self.master.stop_drives()

    def positions(self) -> list[float]:
        return [d.link.position for d in self.drivers]

    @property
    def ff_lead_s(self) -> float:
        return self.master.cfg.sync_period_us * 1e-6 * self.ff_shift_periods

    # ---- events -------------------------------------------------------------------------------
    def _on_sync(self, k: int) -> None:
        devices = self.devices
        if not devices:
            return
        for dev in devices:
            for d in dev.drivers:
                d.update(k)
        torques = self._inverse_dynamics(k)
        index = self._index
        for dev in devices:
            for d in dev.drivers:
                d.on_sync(k, None if torques is None else torques[index[d]])

    def _inverse_dynamics(self, k: int) -> list[float] | None:
        """Torques for the whole arm's planned motion at the next SYNC (streamed joints of the
        running devices move, the others hold where they are); None without a model."""
        if self.model is None:
            return None
        q, qd, qdd = [], [], []
        any_due = False
        lead = self.ff_lead_s
        for d in self.drivers:
            t = d.time_at(k)
            if t is None:
                q.append(d.link.position)
                qd.append(0.0)
                qdd.append(0.0)
            else:
                any_due = True
                _, p, v, a = d.plan.at(max(0.0, t - lead))
                q.append(p)
                qd.append(v)
                qdd.append(a)
        return self.model.inverse(q, qd, qdd).tolist() if any_due else None

    def _fail(self, link: JointLink, why: str) -> None:
        dev = next((v for v in self.devices if any(d.link is link for d in v.drivers)), None)
        if dev is None:
            return
        for d in dev.drivers:
            if d.link is link:
                if d.running:  # a drive that reported and runs on (a warning, a lost
                    d.stop()  # heartbeat) is quick-stopped with the rest; one in Fault ignores it
                d.status = (d.status & ~(RUNNING | STOPPED)) | ERROR
                dev.errors[link.cfg.name] = link.error_code
        if dev.stopped_by is None:
            dev.stopped_by = why
            for d in dev.drivers:
                if d.status & RUNNING:
                    d.stop()

    def _on_emcy(self, link: JointLink, code: int) -> None:
        logger.warning("node %d (%s): EMCY 0x%04X", link.cfg.node_id, link.cfg.name, code)
        if self.on_trip is not None and self.on_trip(link, code):
            return  # a hardware monitor a program armed: it fires, the device does not fail
        n = drive_monitors.trip_number(code)
        self._fail(link, f"EMCY 0x{code:04X} from {link.cfg.name}" if n is None else
                   f"hardware monitor {n} of {link.cfg.name} tripped (EMCY 0x{code:04X})")

    def _on_lost(self, link: JointLink) -> None:
        self._fail(link, link.lost_why or f"{link.cfg.name} lost")

    # ---- the seed's instructions -----------------------------------------------------------------
    def prepare_move(self, go: GoTable, mask: int | None = None) -> Move:
        """Tables through the GO table's vias, limit-checked for the joints of ``mask``
        (default: all), with the joint loading at the vias."""
        loc = location_tables(go)
        moving = None if mask is None else [i for i in range(len(self.names)) if mask >> i & 1]
        check_limits(loc, [j.limits for j in self.master.cfg.joints], self.names, go.start,
                     moving)
        inertia = self.model.inertia_tables(go.start, loc) if self.model is not None else None
        return Move(go, loc, inertia)

    def enable(self, mask: int, timeout_s: float | None = None) -> list[JointDriver]:
        """Enable the joints of ``mask``: hold where they are, walk the state machine to
        Operation enabled, wait for the brakes to release (the profile's brake bit, else its
        release time) and for each joint to settle within its position window."""
        timeout_s = self.enable_timeout_s if timeout_s is None else timeout_s
        drivers = [d for i, d in enumerate(self.drivers) if mask >> i & 1]
        if not drivers:
            raise MoveError(f"bit pattern 0x{mask:X} names no joint")
        m, clock = self.master, self.master.clock
        gravity = [0.0] * len(self.drivers)
        if self.model is not None:
            gravity = list(self.model.loading([d.link.position for d in self.drivers])[1])
        held = {}
        for i, d in enumerate(self.drivers):
            if d in drivers:
                held[d.link.cfg.name] = d.link.expected_rest(d.link.position)
                d.hold(gravity[i])
        for cw in (cia402.SHUTDOWN, cia402.SWITCH_ON, cia402.ENABLE_OPERATION):
            for d in drivers:
                m.controlword(d.link.cfg.node_id, cw, d.mode)
        deadline = clock.now() + timeout_s

        def left() -> float:
            return max(0.0, deadline - clock.now())

        def await_all(ok, what: str, seen) -> None:
            try:
                # a list, not a generator: every watch is fed each time
                clock.wait_until(lambda: all([ok(d) for d in drivers]), left(), what)
            except HostTimeoutError as exc:
                bad = [f"{d.link.cfg.name} {seen(d)}" for d in drivers if not ok(d)]
                raise MoveError(f"{exc}: {'; '.join(bad)}") from None

        await_all(lambda d: d.link.state is cia402.State.OPERATION_ENABLED
                  and d.link.value(MODE_DISPLAY, d.mode) == d.mode,
                  "Operation enabled", lambda d: f"in {cia402.describe(d.link.statusword)}"
                  f", mode {d.link.mode_display}")
        if all(d.link.brake_released() is not None for d in drivers):
            await_all(lambda d: d.link.brake_released(), "the brakes to release",
                      lambda d: f"statusword 0x{d.link.statusword:04X}")
        else:
            clock.sleep(max(d.link.cfg.drive.brake_release_ms for d in drivers) * 1e-3)
        watches = {d.link.cfg.name: WindowWatch(d.link.in_position.window,
                                                d.link.in_position.hold_s) for d in drivers}
        await_all(lambda d: watches[d.link.cfg.name].feed(
                      clock.now(), d.link.position, held[d.link.cfg.name]),
                  "the joints to settle where they are held",
                  lambda d: f"at {d.link.position:.5f}, held at {held[d.link.cfg.name]:.5f} "
                  f"(window {d.link.in_position.window:g})")
        return drivers

    def busy(self, mask: int) -> list[str]:
        """Joints of ``mask`` in a device not yet terminated."""
        return [self.names[i] for i, d in enumerate(self.drivers) if mask >> i & 1
                and any(d in dev.drivers for dev in self.devices)]

    def start_move(self, move: Move, mask: int) -> Device:
        """A device of the joints of ``mask``, enabled, all started on the same SYNC; a joint
        already in a device that has not terminated is refused, naming it."""
        taken = self.busy(mask)
        if taken:
            raise MoveError(f"joint {', '.join(taken)} already in a running device")
        drivers = self.enable(mask)
        for i, d in enumerate(self.drivers):
            if mask >> i & 1:
                d.prepare(move.location[i], move.inertia[i] if move.inertia else None)
        # all joints of the device on the same SYNC: the first one whose targets can still be
        # sent after the next SYNC
        k0 = self.master.sync_count + 2
        for d in drivers:
            d.start(k0)
        dev = Device(drivers, k0)
        self.devices.append(dev)
        return dev

    def wait(self, device: Device, timeout_s: float) -> Device:
        """Until the device has finished; drives that booted again meanwhile are re-configured
        (between frames, never inside a bus callback)."""
        clock = self.master.clock
        deadline = clock.now() + timeout_s
        while True:
            try:
                clock.wait_until(lambda: device.finished or self.rebooted(),
                                 max(0.0, deadline - clock.now()), "the device to finish")
            except HostTimeoutError as exc:
                late = [f"{d.link.cfg.name} {d.progress()}" for d in device.drivers
                        if d.status & RUNNING]
                raise MoveError(f"{exc}: {'; '.join(late)}") from None
            self.service_reboots([device])
            if device.finished:
                return device

    def rebooted(self) -> bool:
        """A drive booted again and waits to be re-configured."""
        if not self.master.any_reboot:  # (asked about every millisecond a program waits)
            return False
        return any(lk.rebooted and lk.failed is None for lk in self.master.joints.values())

    def service_reboots(self, devices: Sequence[Device]) -> list[JointLink]:
        """Re-configure drives that booted again (between frames, never inside a bus
        callback); one that refuses is named in the failures of the device it is in. Returns
        the drives re-configured."""
        if not self.rebooted():
            return []
        done = self.master.service()
        for lk in self.master.joints.values():
            if lk.failed is not None:
                for dev in devices:
                    if any(d.link is lk for d in dev.drivers):
                        dev.failures.setdefault(lk.cfg.name, lk.failed)
        return done

    def terminate(self, device: Device, timeout_s: float = 1.0) -> dict[str, float]:
        """Stop the motors, apply the brakes (disable operation), determine resting points."""
        self.begin_termination(device)
        self.master.clock.wait_until(lambda: self.advance_termination(device), timeout_s,
                                     "the brakes to close")
        return self.end_termination(device)

    # termination in three steps, for callers that must not block (the program runtime)
    def begin_termination(self, device: Device) -> None:
        """Disable operation on every joint of the device: motors stop, brakes close (a joint
        in Quick stop active is left to ``advance_termination``)."""
        for d in device.drivers:
            if d.status & RUNNING:  # terminated before it finished: it stopped
                d.status = (d.status & ~RUNNING) | STOPPED
            if d.link.state is not cia402.State.QUICK_STOP_ACTIVE:
                self.master.controlword(d.link.cfg.node_id, cia402.SWITCH_ON, d.mode)

    def advance_termination(self, device: Device) -> bool:
        """True once every brake of the device is closed. A joint that was quick-stopped
        stays in Quick stop active (0x605A 5-8, brake open), where disable operation is no
        transition: once it stands still it gets disable voltage."""
        for d in device.drivers:
            lk = d.link
            if lk.state is cia402.State.QUICK_STOP_ACTIVE and lk.at_standstill() \
                    and lk.cfg.name not in device.voltage_off:
                device.voltage_off.add(lk.cfg.name)
                self.master.controlword(lk.cfg.node_id, cia402.DISABLE_VOLTAGE, d.mode)
        return self.brakes_closed(device)

    @staticmethod
    def brakes_closed(device: Device) -> bool:
        return all(d.link.power_off_seen() or d.link.silent() for d in device.drivers)

    def end_termination(self, device: Device) -> dict[str, float]:
        """The joints are free for another device; their resting points are determined."""
        rest = {d.link.cfg.name: d.link.estimator.mark_resting_point() for d in device.drivers}
        device.final = device.status()
        if device in self.devices:
            self.devices.remove(device)
        return rest
