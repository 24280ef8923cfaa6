"""The one explicit launcher of the embedded default: the host and the simulated arm in one
process, on the in-process bus, in virtual time.

This is the only module of hal_hil that imports the simulation; everything else in hal_hil
talks to drives over a python-can bus and would drive real ones unchanged.
"""

from __future__ import annotations

from pathlib import Path

from hal_hil.clock import VirtualClock
from hal_hil.config import RobotConfig, load_robot_config
from hal_hil.master import Master
from hal_hil.project import CONFIGS


class EmbeddedRobot:
    """Host master + simulated rack; ``arm`` is sim_bridge's EmbeddedArm."""

    def __init__(self, robot: str | Path = CONFIGS / "robot.yaml",
                 rack: str | Path = CONFIGS / "stanford_arm.yaml",
                 candump: str | Path | None = None, with_master: bool = True) -> None:
        from sim_bridge.embedded import EmbeddedArm  # the explicit launcher's one import

        self.config: RobotConfig = load_robot_config(robot)
        self.arm = EmbeddedArm(rack, candump=candump)
        self.clock = VirtualClock(self.arm.wire)
        self.master = Master(self.config, self.arm.host_bus, self.clock) if with_master \
            else None

    def close(self) -> None:
        if self.master is not None:
            self.master.close()
        self.arm.close()

    def __enter__(self) -> EmbeddedRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
