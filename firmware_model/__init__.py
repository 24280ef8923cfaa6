"""Drive firmware of a simulated CiA 402 servo node: CANopen services, power state machine,
modes (profile position, cyclic synchronous position and torque, segment tables), brake,
servo and safety.

It talks to its joint only through :class:`firmware_model.port.JointPort` and never imports
MuJoCo; the plant and the rack of nodes live in ``sim_bridge``. A node is one of the drive
profiles of ``drive_profile.py``: the full hal-hil drive (default) or a plain standard-only one.
"""

from hal_hil.compiled import guard

guard()  # before any module that may be compiled: a stale build never runs

from firmware_model.drive_profile import (  # noqa: E402
    FULL_PROFILE,
    PLAIN_EDS,
    PLAIN_PROFILE,
    DriveProfile,
    profile_named,
)
from firmware_model.node import DEFAULT_EDS, ServoNode  # noqa: E402

__all__ = ["DEFAULT_EDS", "FULL_PROFILE", "PLAIN_EDS", "PLAIN_PROFILE", "DriveProfile",
           "ServoNode", "profile_named"]
