"""Drive firmware of a simulated CiA 402 servo node: CANopen services, power state machine,
modes (profile position, cyclic synchronous position, segment tables), brake, servo and safety.

It talks to its joint only through :class:`firmware_model.port.JointPort` and never imports
MuJoCo; the plant and the rack of nodes live in ``sim_bridge``.
"""

from firmware_model.node import DEFAULT_EDS, ServoNode

__all__ = ["DEFAULT_EDS", "ServoNode"]
