"""The hand and the wrist force sensor as a program uses them (issue 12).

``OPEN hand``, ``CLOSE hand`` and ``CENTER hand`` are moves of the hand's own CiA 402 drive
(``hal_hil.hand.Hand``, profile position): the statement starts the action and its process
waits, suspended like a PAUSE, until the hand reports it done (the servo level looks every
SYNC); a hand that fails (a fault, a lost drive, nothing to CENTER on, a time-out) ends the
program there, naming the statement. ``FORCE(a)`` and ``MOMENT(a)`` read the wrist sensor's
last sample (``hal_hil.force_sensor.ForceSensor``), N and N m along its axis a.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hal_hil.hand import Hand, HandError
from hal_hil.runtime.code import Code
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.scheduler import Process

if TYPE_CHECKING:
    from hal_hil.master import Master


class Effectors:
    """The program's hand actions in progress and its sensor readings."""

    def __init__(self, master: Master, code: Code) -> None:
        self.hand: Hand | None = master.hand
        self.sensor = master.force_sensor
        self.code = code
        self.waits: list[tuple[Process, str]] = []  # (the process, the statement's place)
        self._told: str | None = None  # the hand failure already reported
        for pc, ins in enumerate(code.instructions):
            if ins.op == "HAND" and (self.hand is None or self.hand.cfg.name != ins.args[1]):
                raise ProgramError(f"{code.where(pc)}: {ins.args[0]} {ins.args[1]}: the robot "
                                   "config's hand: is " + ("none" if self.hand is None
                                                            else self.hand.cfg.name))

    def start(self, p: Process, action: str, width: float | None,
              force: float | None) -> None:
        """Start the action (interpreter level); the caller suspends ``p``."""
        hand = self.hand
        assert hand is not None  # (checked when the program runtime was made)
        try:
            if action == "OPEN":
                hand.open(width)
            elif action == "CLOSE":
                hand.close(force, width)
            else:
                hand.center(force if force is not None else hand.cfg.max_force)
        except HandError as exc:
            raise ProgramError(str(exc)) from None
        self.waits.append((p, self.code.where(p.pc - 1)))

    def servo_level(self) -> list[tuple]:
        """Each SYNC: the processes whose hand action has ended, to resume (or the error).
        A hand that fails while no statement waits for it (it faulted, or was lost, holding
        what the arm carries) ends the program too: the arm must not go on without it."""
        hand = self.hand
        if hand is None or hand.busy:
            return []
        failed = hand.failed
        if not self.waits:
            if failed is None or failed is self._told:
                return []
            self._told = failed
            return [("error", f"{self.code.source}: the hand failed: {failed}")]
        self._told = failed
        out = [("error", f"{where}: {failed}") if failed else ("resume", p)
               for p, where in self.waits]
        self.waits.clear()
        return out

    def read(self, quantity: str, axis: int) -> float:
        if self.sensor is None:
            raise ProgramError(f"{quantity}(): the robot config has no force_sensor:")
        if self.sensor.stale:
            raise ProgramError(f"{quantity}(): the force sensor's sample is stale")
        return self.sensor.force(axis) if quantity == "FORCE" else self.sensor.torque(axis)

    def hand_value(self, quantity: str) -> float:
        """GRIP (N, squeezing positive) or OPENING (m) from the hand drive's last report."""
        if self.hand is None:
            raise ProgramError(f"{quantity}(): the robot config has no hand:")
        return self.hand.grip_force() if quantity == "GRIP" else self.hand.width()
