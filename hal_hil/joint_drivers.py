"""The two ways the host moves a joint, behind one small protocol (:class:`JointDriver`).

``CspDriver`` (cyclic synchronous position, mode 8: every CiA 402 drive's path) evaluates the
joint's quintics itself and streams the target position every SYNC, with the feed-forward the
drive maps (torque offset from the runtime's inverse dynamics, or the plan's velocity as
velocity offset), through the seed's swing-time formula where the drive has no warning tracks.
A joint is TERMINATED once its plan has ended and its actual position has stayed within the
position window of the goal for the window time (judged here, never on statusword bit 10,
which CiA 402 leaves undefined in CSP).

``SegmentDriver`` (the seed's segment tables, manufacturer mode -1) downloads the tables by SDO,
arms them by PDO for a common start SYNC and follows the drive's own report of progress and
termination in TPDO3. A drive keeps reporting the joint status and THEN tag of its last move
until it starts the next one (docs/protocol.md says nothing else), so a report counts for the
new move only once the drive has shown it runs it: RUNNING, or the cleared status of an armed
table, reported for a SYNC at or after the start SYNC.
"""

from __future__ import annotations

from typing import Protocol

from hal_hil import cia402
from hal_hil.dynamics import InertiaSegment
from hal_hil.joint_link import JointLink
from hal_hil.master import Master
from hal_hil.swing_time import swing_time_set_point
from hal_hil.tables import (
    INERTIA_TABLE_INDEX,
    LOCATION_TABLE_INDEX,
    encode_inertia,
    encode_location,
)
from hal_hil.trajectory import LocationSegment, Plan

STARTED, RUNNING, TERMINATED, ERROR, STOPPED = 0x01, 0x02, 0x04, 0x08, 0x10
STATUS_NAMES = {STARTED: "STARTED", RUNNING: "RUNNING", TERMINATED: "TERMINATED",
                ERROR: "ERROR", STOPPED: "STOPPED"}


def status_text(bits: int) -> str:
    """A joint's status bits as the seed names them, e.g. ``STARTED|TERMINATED``."""
    return "|".join(n for b, n in STATUS_NAMES.items() if bits & b) or "-"


class MoveError(RuntimeError):
    """A move that cannot be prepared or started; the message says which joint and why."""


class JointDriver(Protocol):
    """What the runtime asks of a joint's driver; ``status`` holds the seed's bits."""

    link: JointLink
    mode: int
    status: int
    loc: list[LocationSegment]
    plan: Plan  # the same table, ready to be evaluated

    def prepare(self, loc: list[LocationSegment],
                ine: list[InertiaSegment] | None) -> None: ...

    def hold(self, gravity: float) -> None:
        """Before enabling: a set point where the joint is, so transition 4 does not jump."""

    def start(self, k0: int) -> None: ...

    def time_at(self, k: int) -> float | None:
        """Time into the move of SYNC k + 1 when the host streams this joint, else None."""

    def plan_time(self, k: int, lag: int = 0) -> float | None:
        """Time into the joint's plan at SYNC k - lag while it runs, else None."""

    def on_sync(self, k: int, torque: float | None) -> None:
        """SYNC k went out: send what the drive latches at SYNC k + 1."""

    def update(self, k: int) -> None:
        """After SYNC k's feedback: finish the joint when it has."""

    def stop(self) -> None: ...

    @property
    def running(self) -> bool:
        """The move is under way (its RUNNING bit)."""

    def progress(self) -> str:
        """For error messages: where the joint is against what it awaits."""


class _JointMove:
    """What both drivers share (not behaviour of either): the master and link, the seed's
    status bits and start SYNC of this joint's part in a device, and stopping it."""

    mode: int

    def __init__(self, master: Master, link: JointLink) -> None:
        self.master, self.link = master, link
        self.status = 0
        self.k0: int | None = None
        self.loc = []

    @property
    def loc(self) -> list[LocationSegment]:
        """The joint's location table of the move it is prepared for."""
        return self._loc

    @loc.setter
    def loc(self, table: list[LocationSegment]) -> None:
        self._loc = table
        self.plan = Plan(table)

    def begin(self, k0: int) -> None:
        self.k0, self.status = k0, STARTED | RUNNING

    def end(self, bits: int) -> None:
        self.status = (self.status & ~RUNNING) | bits

    @property
    def running(self) -> bool:
        return bool(self.status & RUNNING)

    def plan_time(self, k: int, lag: int = 0) -> float | None:
        """Time into this joint's plan at SYNC k - ``lag`` (negative before the start SYNC),
        None unless the joint is running in a device."""
        if self.k0 is None or not self.running:
            return None
        return (k - self.k0 - lag) * self.master.cfg.sync_period_us * 1e-6

    def stop(self) -> None:
        """Quick stop, to a drive the host may have enabled (never after the master's own
        stop has disabled it: the last controlword a stopped drive saw stays disable voltage)."""
        self.end(STOPPED)
        if self.link.commanded:
            self.master.controlword(self.link.cfg.node_id, cia402.QUICK_STOP)


class CspDriver(_JointMove):
    mode = cia402.Mode.CSP

    def __init__(self, master: Master, link: JointLink) -> None:
        super().__init__(master, link)
        self.end_time = 0.0
        self.goal = 0.0
        jc = link.cfg
        self._host_tracks = None if link.drive_tracks else (jc.limits[0], *jc.tracks,
                                                            jc.limits[1])
        self.feed_forward = link.layout.feed_forward  # torque | velocity | off

    def deflect(self, p: float) -> float:
        """The set point the joint is sent: the seed's swing-time formula on the host when the
        drive has no warning tracks (a drive that has them deflects it itself)."""
        t = self._host_tracks
        return p if t is None else swing_time_set_point(p, *t)

    def prepare(self, loc: list[LocationSegment], ine: list[InertiaSegment] | None) -> None:
        self.loc = loc
        self.end_time = sum(s.duration_ms for s in loc) * 1e-3
        self.goal = self.link.expected_rest(self.plan.at(self.end_time)[1])
        self.status, self.k0 = 0, None

    def hold(self, gravity: float) -> None:
        ff = gravity if self.feed_forward == "torque" else 0.0
        self.master.target(self.link.cfg.node_id, self.link.position, ff)

    def start(self, k0: int) -> None:
        self.link.in_position.reset()
        self.begin(k0)

    def time_at(self, k: int) -> float | None:
        k0 = self.k0
        if k0 is None or k + 1 < k0 or not self.running:
            return None
        return (k + 1 - k0) * self.master.cfg.sync_period_us * 1e-6

    def on_sync(self, k: int, torque: float | None) -> None:
        t = self.time_at(k)
        if t is None:
            return
        self.link.estimator.jcb.traj, p, v, _ = self.plan.at(t)
        kind = self.feed_forward
        ff = (torque or 0.0) if kind == "torque" else v if kind == "velocity" else 0.0
        self.master.target(self.link.cfg.node_id, self.deflect(p), ff)

    def update(self, k: int) -> None:
        if self.k0 is None or not self.running:
            return
        t = (k - self.k0) * self.master.cfg.sync_period_us * 1e-6
        if t > self.end_time and self.link.in_position.feed(t, self.link.position, self.goal):
            self.end(TERMINATED)

    def progress(self) -> str:
        w = self.link.in_position
        return (f"at {self.link.position:.6f}, goal {self.goal:.6f} (position window {w.window:g}"
                f" for {w.hold_s * 1e3:g} ms)")


class SegmentDriver(_JointMove):
    """Follows the drive's TPDO3 (0x2310 joint status, 0x2312 THEN tag) for the move it armed.

    What the drive reports before it starts the new table belongs to the previous move (a
    finished STARTED|TERMINATED, its last THEN tag): it is ignored until the drive has shown
    the new move in a report for a SYNC at or after the start SYNC k0 (the feedback the host
    has at SYNC k was sampled at SYNC k - 1 at the latest, so only from SYNC k0 + 1 on):

    * RUNNING set: the new table runs (no earlier move can still be running: the host
      disables a joint between devices, which ends any move on a CiA 402 drive); or
    * joint status 0: the table is armed and not yet started (START clears 0x2310, e.g. while
      the brake still opens), so any status that follows is the new move's.

    Only then are TERMINATED / ERROR / STOPPED accepted, and the THEN tag only once the report
    also shows STARTED (an armed drive may still hold the last move's tag in 0x2312).
    """

    mode = cia402.Mode.SEGMENT_TABLES

    def __init__(self, master: Master, link: JointLink) -> None:
        super().__init__(master, link)
        self.seen: str | None = None  # what the drive has shown of this move: armed, started

    def prepare(self, loc: list[LocationSegment], ine: list[InertiaSegment] | None) -> None:
        self.loc = loc
        self.status, self.k0, self.seen = 0, None, None
        m, link = self.master, self.link
        m.download_block(link, LOCATION_TABLE_INDEX, 0, encode_location(loc))
        if ine is not None:
            m.download_block(link, INERTIA_TABLE_INDEX, 0, encode_inertia(ine))
        got = m.read(link, LOCATION_TABLE_INDEX + 1)
        if got != len(loc):
            raise MoveError(f"joint {link.cfg.name}: drive holds {got} location segments, "
                            f"{len(loc)} were sent")

    def hold(self, gravity: float) -> None:
        """Nothing to send: in segment mode without an armed table the drive holds the
        position it has at transition 4, with the gravity load of its own model."""

    def start(self, k0: int) -> None:
        self.begin(k0)
        self.seen = None

    def time_at(self, k: int) -> float | None:
        return None  # the drive follows its own tables

    def on_sync(self, k: int, torque: float | None) -> None:
        """Arm the table right after SYNC k0 - 1: the drive starts it at SYNC k0, together
        with every other joint of the device. Not for a joint the host has stopped or seen
        end meanwhile: it is being disabled, and a START then is refused (EMCY 0x6320)."""
        if self.k0 is not None and k + 1 == self.k0 and self.running:
            self.master.arm_segments(self.link.cfg.node_id)

    @property
    def then_tag(self) -> int:
        """The last THEN tag of this move the drive reported, 0 before it started it."""
        return self.link.then_tag if self.seen == "started" else 0

    def update(self, k: int) -> None:
        if self.k0 is None:
            return
        js = self.link.joint_status
        if self.running:
            if self.seen is None and k > self.k0:
                if js & RUNNING:
                    self.seen = "started"
                elif js == 0:
                    self.seen = "armed"
            elif self.seen == "armed" and js & STARTED:
                self.seen = "started"
        ended = js & (TERMINATED | ERROR | STOPPED)
        if self.running and self.seen is not None and ended:  # (settling ends the move)
            self.end(ended)

    def progress(self) -> str:
        lk = self.link
        shown = {None: "not yet shown the new table", "armed": "armed",
                 "started": "started"}[self.seen]
        return (f"at {lk.position:.6f}, segment {lk.segment}, joint status "
                f"0x{lk.joint_status:02X} (drive {shown})")


DRIVERS: dict[str, type[CspDriver] | type[SegmentDriver]] = {
    "csp": CspDriver, "segments": SegmentDriver}

