"""The master's view of one drive: what its PDOs, heartbeats and EMCYs last said, and the
encoding of what the host sends it. No I/O (the master does the sending).

Readiness, standstill and "target reached" are judged here from standard objects only (CiA 402
statusword state bits and position actual 0x6064), so they mean the same on every vendor's drive:
a joint is *in position* once its actual position has stayed within the profile's position
window of the goal for the window time (the semantics of 0x6067/0x6068, evaluated on the host).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import canopen

from hal_hil import cia402
from hal_hil.config import JointConfig
from hal_hil.drives import (
    JOINT_STATUS,
    MODE_DISPLAY,
    POSITION_ACTUAL,
    SEGMENT_INDEX,
    STATUSWORD,
    THEN_TAG,
    TORQUE_ACTUAL,
    Capabilities,
    Pdo,
    PdoLayout,
)
from hal_hil.estimation import JointEstimator
from hal_hil.swing_time import swing_time_set_point


def _int(x: float, bits: int) -> int:
    lim = 1 << (bits - 1)
    return max(-lim, min(lim - 1, round(x)))


@dataclass
class WindowWatch:
    """Has a value stayed within ``window`` of a goal for ``hold_s``? Fed one sample at a
    time (pure; the caller gives the time)."""

    window: float
    hold_s: float
    since: float | None = None

    def feed(self, t: float, value: float, goal: float) -> bool:
        if abs(value - goal) > self.window:
            self.since = None
            return False
        if self.since is None:
            self.since = t
        return t - self.since >= self.hold_s - 1e-9

    def reset(self) -> None:
        self.since = None


@dataclass
class JointLink:
    cfg: JointConfig
    node: canopen.RemoteNode
    caps: Capabilities
    layout: PdoLayout
    period_s: float
    rated_torque: float = 1.0  # N m (0x6076), to scale the torque offset
    values: dict[int, int | float] = field(default_factory=dict)  # last TPDO value per index
    nmt_state: int | None = None
    last_heartbeat: float | None = None
    error_code: int = 0
    error_register: int = 0
    lost: bool = False
    lost_why: str | None = None  # the reason, where it is not just silence (hal_hil.rogue)
    rebooted: bool = False
    failed: str | None = None  # why a re-configuration was refused
    commanded: bool = False  # the host sent it a controlword that may enable it
    tpdo_count: int = 0
    emcy_log: list[int] = field(default_factory=list)
    previous_position: float | None = None

    def __post_init__(self) -> None:
        self.estimator = JointEstimator(self.cfg.name, self.period_s, self.cfg.counts_per_unit)
        rpdo1 = self.layout.rpdos["rpdo1"]
        self._rpdo1 = rpdo1.codec
        self._rpdo1_has_mode = len(rpdo1.entries) > 1
        self._rpdo2 = self.layout.rpdos["rpdo2"].codec
        self.rpdo2_cob_id = self.layout.rpdos["rpdo2"].cob_id
        self._ff = self.layout.feed_forward
        self.drive_tracks = self.caps.warning_tracks and self.cfg.drive.warning_tracks != "host"
        prof = self.cfg.drive
        self.in_position = WindowWatch(prof.position_window or 0.0,
                                       prof.position_window_ms * 1e-3)

    # ---- decoded feedback ---------------------------------------------------------------------
    @property
    def statusword(self) -> int:
        return int(self.values.get(STATUSWORD, 0))

    @property
    def state(self) -> cia402.State:
        return cia402.state_of(self.statusword)

    @property
    def position_counts(self) -> int:
        return int(self.values.get(POSITION_ACTUAL, 0))

    @property
    def position(self) -> float:
        return self.position_counts / self.cfg.counts_per_unit

    @property
    def mode_display(self) -> int:
        return int(self.values.get(MODE_DISPLAY, 0))

    @property
    def joint_status(self) -> int:
        """Segment mode: the seed's STATUS bits (0x2310)."""
        return int(self.values.get(JOINT_STATUS, 0))

    @property
    def segment(self) -> int:
        return int(self.values.get(SEGMENT_INDEX, 0))

    @property
    def then_tag(self) -> int:
        return int(self.values.get(THEN_TAG, 0))

    def torque(self) -> float | None:
        """Actual torque 0x6077 in N m (N for a linear joint), None when no TPDO maps it:
        CiA 402 gives it in thousandths of the rated torque 0x6076, read at configuration."""
        raw = self.values.get(TORQUE_ACTUAL)
        return None if raw is None else raw / 1000.0 * self.rated_torque

    def value(self, index: int, default: int | float = 0) -> int | float:
        return self.values.get(index, default)

    def received(self, pdo: Pdo, values: dict[int, int | float]) -> None:
        """A TPDO's decoded values (every drive, every SYNC: kept lean)."""
        counts = values.get(POSITION_ACTUAL)
        if counts is not None or STATUSWORD in values:
            self.previous_position = self.position if self.tpdo_count else None
            self.tpdo_count += 1
        self.values.update(values)
        if counts is not None:
            jcb = self.estimator.update(int(counts) / self.cfg.counts_per_unit)  # position
            jcb.drive = cia402.mode_name(int(self.values.get(MODE_DISPLAY, 0)))
        if SEGMENT_INDEX in values:
            self.estimator.jcb.traj = self.segment

    @property
    def powered(self) -> bool:
        return self.state in cia402.POWERED

    def power_off_seen(self) -> bool:
        """The drive reports a state with its power stage off (its brake applied); with a
        ``brake_open_bit`` in the profile, that bit clear too."""
        bit = self.cfg.drive.brake_open_bit
        return self.tpdo_count > 0 and self.state in cia402.DISABLED and (
            bit is None or not self.statusword >> bit & 1)

    def disabled_seen(self) -> bool:
        """Switch on disabled (or Fault) reported: where every way out of the host leaves a
        drive, its power stage off and its brake applied."""
        return self.power_off_seen() and self.state in (cia402.State.SWITCH_ON_DISABLED,
                                                        cia402.State.FAULT)

    def brake_released(self) -> bool | None:
        """From the profile's ``brake_open_bit``; None when the drive does not say."""
        bit = self.cfg.drive.brake_open_bit
        return None if bit is None else bool(self.statusword >> bit & 1)

    def at_standstill(self) -> bool:
        """Two successive TPDO positions within the position window."""
        prev = self.previous_position
        return prev is not None and abs(self.position - prev) <= self.in_position.window

    def silent(self) -> bool:
        """Lost, or refused its re-configuration: nothing more will be heard from it."""
        return self.lost or self.failed is not None

    def expected_rest(self, p: float) -> float:
        """Where the joint comes to rest for set point p: the seed's swing-time formula with the
        config's limits and tracks (applied by the drive, or by the host for a drive without
        warning tracks)."""
        jc = self.cfg
        return swing_time_set_point(p, jc.limits[0], *jc.tracks, jc.limits[1])

    def reset_run_state(self) -> None:
        self.lost = self.rebooted = False
        self.error_code = 0
        self.in_position.reset()

    # ---- what the host sends ------------------------------------------------------------------
    def encode_rpdo1(self, cw: int, mode: int) -> bytes:
        return self._rpdo1.pack(cw, mode) if self._rpdo1_has_mode else self._rpdo1.pack(cw)

    def encode_target(self, position: float, feed_forward: float) -> bytes:
        """Target position in counts, and the feed-forward in the drive's unit: torque offset
        in thousandths of rated torque (0x6076), velocity offset in counts/s."""
        counts = _int(position * self.cfg.counts_per_unit, 32)
        if self._ff == "torque":
            permille = _int(feed_forward / self.rated_torque * 1000.0, 16)
            self.estimator.jcb.torque = permille * self.rated_torque / 1000.0  # commanded
            return self._rpdo2.pack(counts, permille)
        if self._ff == "velocity":
            return self._rpdo2.pack(counts, _int(feed_forward * self.cfg.counts_per_unit, 32))
        return self._rpdo2.pack(counts)

