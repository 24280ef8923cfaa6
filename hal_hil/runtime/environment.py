"""The environment a program's expressions are evaluated in: its variables (frames carried
by others resolved: ``affixment``), the program's time, the events' counts, the joints'
positions, velocities, torques and following errors (``hal_hil.runtime.expressions``'s
``Environment``). A mixin of :class:`~hal_hil.runtime.program.ProgramRuntime`, whose state
it reads."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hal_hil.runtime.affixment import Affixments, Carried
from hal_hil.runtime.expressions import ProgramError

if TYPE_CHECKING:
    from hal_hil.clock import Clock
    from hal_hil.master import Master
    from hal_hil.motion import MotionRuntime
    from hal_hil.runtime.effectors import Effectors
    from hal_hil.runtime.scheduler import Scheduler


class ProgramEnvironment:
    affixments: Affixments
    clock: Clock
    t0: float
    sched: Scheduler
    motion: MotionRuntime
    master: Master
    joint_index: dict[str, int]
    effectors: Effectors

    def variable(self, name: str) -> Any:
        return self.affixments.value(name)

    def affix(self, name: str, parent: str) -> Carried:
        return self.affixments.affix(name, parent)

    def now(self) -> float:
        return self.clock.now() - self.t0

    def signals(self, event: int) -> int:
        return self.sched.counts.get(event, 0)

    def joint(self, quantity: str, name: str) -> float:
        d = self.motion.drivers[self.joint_index[name]]
        link = d.link
        if quantity == "THETA":
            return link.position
        if quantity == "VELOCITY":
            return link.estimator.jcb.velocity
        if quantity == "TORQUE":
            torque = link.torque()
            if torque is None:
                raise ProgramError(f"TORQUE({name}): the drive's actual torque 0x6077 is not "
                                   "mapped (drive profile: pdo: tpdo2)")
            return torque
        if quantity == "ERROR":
            return self._following_error(d)
        raise ProgramError(f"no joint quantity {quantity}")

    def _following_error(self, d) -> float:
        t = d.plan_time(self.master.sync_count)
        if t is None:
            return 0.0
        return d.plan.at(max(0.0, t))[1] - d.link.position

    def sensor(self, quantity: str, axis: int) -> float:
        return self.effectors.read(quantity, axis)

    def hand_value(self, quantity: str, hand: str) -> float:
        return self.effectors.hand_value(quantity)
