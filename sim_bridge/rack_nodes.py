"""The nodes on a rack: each joint's drive, commissioned for its joint, and the nodes that are not
joints (``sensors:`` in the rack config, e.g. a wrist force/torque sensor).

Apart from ``rack.py`` (the bus side and the time loop, compiled) because building the nodes
runs once per rack: it is configuration, not the hot path.

A non-joint node is anything with the members of :class:`RackNode`: the rack hands it every
frame it receives except SYNC (``on_frame``; the node filters, as a node on a real bus does),
calls ``sync_received`` then ``transmit_sync_pdos`` on each SYNC (after the drives'), ``tick``
once per servo period (after the drives' ticks, before the plant's step), sets ``now_us`` to
the rack's time before ``power_on``, and reports its CAN controller's state changes
(``can_state_changed``) on the in-process bus. It sends through the ``transmit`` it was built
with (its own controller there: nothing while bus-off).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import can

from firmware_model.drive_profile import profile_named
from firmware_model.node import ServoNode
from sim_bridge.config import JointConfig, RackConfig, SensorConfig
from sim_bridge.plant import MujocoPlant

Transmit = Callable[[int, bytes], None]


class RackNode(Protocol):
    """What the rack uses of a node that is not a joint's drive (see the module docstring)."""

    node_id: int
    now_us: int

    def power_on(self) -> None: ...

    def on_frame(self, can_id: int, data: bytes, is_remote: bool = False) -> None: ...

    def sync_received(self) -> None: ...

    def transmit_sync_pdos(self) -> None: ...

    def tick(self) -> None: ...

    def can_state_changed(self, state: can.BusState) -> None: ...


# (sensor config, the plant's wrench reading for it, transmit, servo period in us) -> the node
SensorFactory = Callable[[SensorConfig, Callable[[], Sequence[float]], Transmit, int], RackNode]


def commissioning(jc: JointConfig, cpu: float, prismatic: bool, lo: float, hi: float,
                  master_node_id: int | None, master_hb_ms: int = 0
                  ) -> list[tuple[int, int, object]]:
    """The ordered parameter writes that configure one drive for its joint."""
    m = jc.warning_margin
    if hi - lo <= 2 * m:
        raise ValueError(f"joint {jc.name}: warning margin {m} leaves no room inside "
                         f"its range [{lo}, {hi}]")
    rated_mnm = max(1, round(jc.max_torque / 3.0 * 1000.0))
    speed = 0.3 if prismatic else 1.0
    w: list[tuple[int, int, object]] = [
        (0x2010, 1, cpu), (0x2010, 2, int(prismatic)),
        (0x608F, 1, jc.encoder_counts), (0x608F, 2, 1),
        (0x6076, 0, rated_mnm), (0x6072, 0, 3000),
        (0x2400, 1, jc.gains.kp), (0x2400, 2, jc.gains.kd), (0x2400, 3, jc.gains.ki),
        (0x2400, 4, jc.gains.integral_limit),
        # widen the tracks first so that every intermediate write stays ordered
        (0x2500, 1, -1e9), (0x2500, 4, 1e9),
        (0x2500, 2, lo + m), (0x2500, 3, hi - m), (0x2500, 1, lo), (0x2500, 4, hi),
        (0x607D, 2, 0x7FFFFFFF), (0x607D, 1, round(lo * cpu)), (0x607D, 2, round(hi * cpu)),
        (0x2600, 1, jc.brake.release_ms), (0x2600, 2, jc.brake.engage_ms),
        (0x6065, 0, round(0.1 * cpu)), (0x6067, 0, max(1, round(0.002 * cpu))),
        (0x2610, 0, max(1, round(0.005 * cpu))),
        (0x6081, 0, round(speed * cpu)), (0x6083, 0, round(2 * speed * cpu)),
        (0x6084, 0, round(2 * speed * cpu)), (0x6085, 0, round(8 * speed * cpu)),
    ]
    if master_node_id is not None and master_hb_ms:
        w.append((0x1016, 1, (master_node_id << 16) | master_hb_ms))
    return w


def joint_node(config: RackConfig, plant: MujocoPlant, i: int, transmit: Transmit
               ) -> ServoNode:
    """Joint ``i``'s drive: its profile, its encoder on the plant's port, commissioned."""
    jc = config.joints[i]
    prismatic = plant.is_prismatic(i)
    if prismatic and jc.lead is None:
        raise ValueError(f"joint {jc.name} is prismatic: it needs 'lead'")
    if not prismatic and jc.gear is None:
        raise ValueError(f"joint {jc.name} is revolute: it needs 'gear'")
    cpu = jc.counts_per_unit(prismatic)
    plant.ports[i].set_resolution(cpu)
    lo, hi = plant.joint_range(i)
    return ServoNode(jc.node_id, plant.ports[i], transmit, profile=profile_named(jc.profile),
                     servo_period_us=config.servo_period_us,
                     stored=commissioning(jc, cpu, prismatic, lo, hi, config.master_node_id,
                                          config.master_heartbeat_timeout_ms))


def default_sensor_node(sc: SensorConfig, wrench: Callable[[], Sequence[float]],
                        transmit: Transmit, servo_period_us: int) -> RackNode:
    """The node of a ``sensors:`` entry: ``force_torque`` is
    ``firmware_model.ft_sensor.ForceTorqueNode`` (imported here, when a config asks for one,
    so that a rack without sensors never needs it)."""
    if sc.kind != "force_torque":
        raise ValueError(f"sensor {sc.name}: no node for kind {sc.kind!r}")
    from firmware_model.ft_sensor import ForceTorqueNode

    node: RackNode = ForceTorqueNode(sc.node_id, wrench, transmit,
                                     servo_period_us=servo_period_us)
    return node


def sensor_nodes(config: RackConfig, plant: MujocoPlant,
                 transmitter: Callable[[int], Transmit],
                 factory: SensorFactory | None = None) -> list[RackNode]:
    """The config's ``sensors:`` as nodes, each reading its site's wrench from the plant."""
    make = factory or default_sensor_node
    out = []
    for sc in config.sensors:
        try:
            plant.wrench(sc.site)  # a site without its <force> and <torque>: refused now
        except ValueError as exc:
            raise ValueError(f"sensor {sc.name}: {exc}") from None

        def wrench(site: str = sc.site) -> Sequence[float]:
            return plant.wrench(site)

        out.append(make(sc, wrench, transmitter(sc.node_id), config.servo_period_us))
    return out
