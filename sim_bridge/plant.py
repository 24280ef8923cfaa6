"""The MuJoCo plant: the arm's dynamics behind each drive's joint port.

Each drive sees its joint through a :class:`MujocoJointPort` (firmware_model's four-signal
port): the encoder position quantised to the encoder's resolution, the joint velocity, a torque
(force) command written to the joint's motor, and a brake output. A brake is modelled by the
joint's Coulomb friction: while it is applied the joint's ``frictionloss`` is raised to the
brake's holding torque, so the joint locks against any load below it and slips above it; when
released the model's own friction returns. :meth:`MujocoPlant.step` advances the physics at the
model's timestep.

Obstacles (a rack config's ``obstacles:``) are added to the model as static boxes in the world
when the plant loads, through MuJoCo's model-editing API (``MjSpec``), with the model's default
class ``obstacle`` (its contact bits and softness): the MJCF on disk stays the arm alone, which
is also what the host loads for its inverse dynamics.

A scene (``configs/stanford_arm_hand.xml``, docs/scene.md) has more than the arm: a hand joint
(a further drive, mapped by name like the others), joints no drive moves (the hand's coupled
finger), free bodies (a block: 7 qpos, 6 dof, so every joint is addressed by its own
``jnt_qposadr``/``jnt_dofadr``, never by its index). A rack config's ``objects:`` put free
bodies at their initial poses; :meth:`MujocoPlant.wrench` reads a force/torque sensor pair
(a wrist sensor node's measurement) and :meth:`MujocoPlant.body_pose` where a body is, for
tests: the host never reads the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hal_hil.mujoco_timers import quiet_timers_where_clocks_are_slow
from sim_bridge.config import Obstacle, SceneObject

quiet_timers_where_clocks_are_slow()  # User-Mode Linux: see hal_hil.mujoco_timers


@dataclass(frozen=True)
class JointSpec:
    """What the plant needs of a joint: its name in the model, encoder resolution, brake,
    and where it starts."""

    name: str
    counts_per_unit: float
    brake_holding: float
    initial_position: float = 0.0


def load_model(model_path: str | Path, obstacles: Sequence[Obstacle] = ()) -> mujoco.MjModel:
    """The model, with each obstacle as a static box geom of the world body.

    Without obstacles the file is loaded as it is (the very model the host loads). A model
    without an ``obstacle`` default class gets boxes that collide with every geom whose
    contype or conaffinity has bit 1 (MuJoCo's default for geoms)."""
    if not obstacles:
        return mujoco.MjModel.from_xml_path(str(model_path))
    spec = mujoco.MjSpec.from_file(str(model_path))
    default = spec.find_default("obstacle")
    for ob in obstacles:
        geom = spec.worldbody.add_geom(default=default, name=ob.name,
                                       type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(ob.pos),
                                       quat=list(ob.quat), size=list(ob.size))
        if default is None:
            geom.contype, geom.conaffinity = 1, 1
    try:
        return spec.compile()
    except ValueError as exc:
        raise ValueError(f"{model_path} with obstacles: {str(exc).splitlines()[0]}") from None


def geom_label(model: mujoco.MjModel, geom: int) -> str:
    """A geom's name, else its body's (the links' geoms are unnamed: "boom", "tool", ...)."""
    return model.geom(geom).name or model.body(model.geom_bodyid[geom]).name


def contacts(model: mujoco.MjModel, data: mujoco.MjData, bodies: set[int] | None = None
             ) -> list[tuple[str, str, float]]:
    """The active contacts: (the static geom's label, the other's, penetration depth in m);
    with ``bodies``, only the contacts of a geom of one of those bodies."""
    out = []
    for c in data.contact[:data.ncon]:
        g1, g2 = sorted((int(c.geom1), int(c.geom2)), key=lambda g: model.geom_bodyid[g])
        if bodies is not None and int(model.geom_bodyid[g1]) not in bodies \
                and int(model.geom_bodyid[g2]) not in bodies:
            continue
        out.append((geom_label(model, g1), geom_label(model, g2), -float(c.dist)))
    return out


def moved_bodies(model: mujoco.MjModel, joint_ids: Sequence[int]) -> set[int]:
    """The bodies that the given joints move: each joint's body and its whole subtree."""
    tops = {int(model.jnt_bodyid[j]) for j in joint_ids}
    out: set[int] = set()
    for b in range(model.nbody):
        a = b
        while a > 0 and a not in tops:
            a = int(model.body_parentid[a])
        if a > 0:
            out.add(b)
    return out


class MujocoJointPort:
    """One joint as its drive sees it (implements ``firmware_model.port.JointPort``)."""

    def __init__(self, plant: MujocoPlant, index: int) -> None:
        self._plant = plant
        self._i = index
        self._qadr = int(plant.model.jnt_qposadr[plant.joint_ids[index]])
        self._dof = int(plant.model.jnt_dofadr[plant.joint_ids[index]])
        self._act = plant.actuator_ids[index]
        # MjData's arrays are views on fixed buffers: keep them, as memoryviews (the port is
        # read and written every tick, and a memoryview's item is a Python float at half the
        # cost of numpy's scalar access; the same doubles, bit for bit)
        self._qpos, self._qvel, self._ctrl = plant.qpos_view, plant.qvel_view, plant.ctrl_view
        self.set_resolution(plant.specs[index].counts_per_unit)

    def set_resolution(self, counts_per_unit: float) -> None:
        """Encoder counts per unit; positions are reported to this quantum."""
        self._quantum = 1.0 / counts_per_unit

    def position(self) -> float:
        q = self._qpos[self._qadr]
        return math.floor(q / self._quantum + 0.5) * self._quantum

    def velocity(self) -> float:
        return self._qvel[self._dof]

    def set_torque(self, torque: float) -> None:
        self._ctrl[self._act] = float(torque)

    def set_brake(self, engaged: bool) -> None:
        self._plant.set_brake(self._i, engaged)


class MujocoPlant:
    def __init__(self, model_path: str | Path, joints: Sequence[JointSpec],
                 obstacles: Sequence[Obstacle] = (),
                 objects: Sequence[SceneObject] = ()) -> None:
        self.model = load_model(model_path, obstacles)
        self.data = mujoco.MjData(self.model)
        self.obstacles = tuple(obstacles)
        self.specs = list(joints)
        self.timestep = float(self.model.opt.timestep)
        self.joint_ids: list[int] = []
        self.actuator_ids: list[int] = []
        for spec in self.specs:
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, spec.name)
            if jid < 0:
                raise ValueError(f"joint {spec.name!r} is not in the model {model_path}")
            acts = [a for a in range(self.model.nu)
                    if self.model.actuator_trnid[a, 0] == jid
                    and self.model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT]
            if len(acts) != 1:
                raise ValueError(f"joint {spec.name!r} needs exactly one motor in the model")
            self.joint_ids.append(jid)
            self.actuator_ids.append(acts[0])
        dofs = [int(self.model.jnt_dofadr[j]) for j in self.joint_ids]
        self._dofs = np.array(dofs)
        self._free_friction = self.model.dof_frictionloss[self._dofs].copy()
        self._holding = np.array([s.brake_holding for s in self.specs])
        self.brakes = np.ones(len(self.specs), dtype=bool)
        self.model.dof_frictionloss[self._dofs] = np.maximum(self._free_friction, self._holding)
        # flat float64 views on MjData's buffers, made once (they live as long as self.data)
        self.qpos_view = memoryview(self.data.qpos).cast("B").cast("d")
        self.qvel_view = memoryview(self.data.qvel).cast("B").cast("d")
        self.ctrl_view = memoryview(self.data.ctrl).cast("B").cast("d")
        self._nsteps: dict[float, int] = {}  # dt -> model timesteps
        self.ports = [MujocoJointPort(self, i) for i in range(len(self.specs))]
        for jid, spec in zip(self.joint_ids, self.specs, strict=True):
            self.data.qpos[self.model.jnt_qposadr[jid]] = spec.initial_position
        for ob in objects:
            self._place(ob)
        self._wrench_adr: dict[str, tuple[int, int]] = {}
        mujoco.mj_forward(self.model, self.data)
        # an arm starting inside an obstacle would be thrown out of it (a block resting on a
        # table is a contact too, but of no body a joint moves)
        touching = contacts(self.model, self.data, moved_bodies(self.model, self.joint_ids))
        if touching:
            a, b, depth = max(touching, key=lambda c: c[2])
            raise ValueError(f"{model_path}: {a} and {b} overlap by {depth * 1000:.1f} mm "
                             f"in the initial pose")

    def _place(self, ob: SceneObject) -> None:
        """A free body of the model at its configured initial pose (at rest)."""
        m = self.model
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ob.name)
        if bid < 0:
            raise ValueError(f"object {ob.name!r}: no such body in the model")
        jnt = int(m.body_jntadr[bid])
        if jnt < 0 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"object {ob.name!r}: the body has no free joint")
        adr, dof = int(m.jnt_qposadr[jnt]), int(m.jnt_dofadr[jnt])
        self.data.qpos[adr:adr + 7] = [*ob.pos, *ob.quat]
        self.data.qvel[dof:dof + 6] = 0.0

    def is_prismatic(self, index: int) -> bool:
        return self.model.jnt_type[self.joint_ids[index]] == mujoco.mjtJoint.mjJNT_SLIDE

    def joint_range(self, index: int) -> tuple[float, float]:
        lo, hi = self.model.jnt_range[self.joint_ids[index]]
        return float(lo), float(hi)

    def set_brake(self, index: int, engaged: bool) -> None:
        if self.brakes[index] == engaged:
            return
        self.brakes[index] = engaged
        dof = self._dofs[index]
        self.model.dof_frictionloss[dof] = (max(self._free_friction[index],
                                                self._holding[index])
                                            if engaged else self._free_friction[index])

    def step(self, dt: float) -> None:
        """Advance the physics by ``dt`` (a whole number of model timesteps)."""
        n = self._nsteps.get(dt)
        if n is None:
            n = self._nsteps[dt] = max(1, round(dt / self.timestep))
        if n == 1:
            mujoco.mj_step(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data, nstep=n)

    def wrench(self, name: str) -> tuple[float, float, float, float, float, float]:
        """(Fx, Fy, Fz, Tx, Ty, Tz), N and N m, of a force/torque sensor pair: ``name`` is
        the site both are on (``wrist_ft``) or the force sensor's name (``wrist_force``).

        MuJoCo's convention: the force and torque that the site's body's parent exerts on the
        body's subtree, about the site, in the site's frame (a hand held still pointing down,
        site x down: Fx = -(hand + load) weight). As sampled at the last step (sensor data is
        computed in ``mj_step`` from the state the step starts from)."""
        adr = self._wrench_adr.get(name)
        if adr is None:
            adr = self._wrench_adr[name] = self._find_wrench(name)
        f, t = adr
        d = self.data.sensordata
        return (float(d[f]), float(d[f + 1]), float(d[f + 2]),
                float(d[t]), float(d[t + 1]), float(d[t + 2]))

    def _find_wrench(self, name: str) -> tuple[int, int]:
        """The sensordata addresses of the force and the torque sensor on a site (named, or
        the site of the force sensor named)."""
        m = self.model
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
        if site < 0:
            sensor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
            if sensor < 0 or m.sensor_type[sensor] != mujoco.mjtSensor.mjSENS_FORCE:
                raise ValueError(f"no site or force sensor {name!r} in the model")
            site = int(m.sensor_objid[sensor])
        found: dict[int, int] = {}
        for s in range(m.nsensor):
            if m.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_SITE and m.sensor_objid[s] == site:
                found.setdefault(int(m.sensor_type[s]), int(m.sensor_adr[s]))
        force = found.get(int(mujoco.mjtSensor.mjSENS_FORCE))
        torque = found.get(int(mujoco.mjtSensor.mjSENS_TORQUE))
        if force is None or torque is None:
            raise ValueError(f"site {m.site(site).name!r} needs a <force> and a <torque> "
                             f"sensor")
        return force, torque

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """A body's position (m) and orientation (unit quaternion w, x, y, z), world, as of
        the last step: for tests and reports (the host never reads the simulator)."""
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise ValueError(f"no body {name!r} in the model")
        return self.data.xpos[bid].copy(), self.data.xquat[bid].copy()

    @property
    def qpos(self) -> np.ndarray:
        return np.array([self.data.qpos[self.model.jnt_qposadr[j]] for j in self.joint_ids])

    @property
    def qvel(self) -> np.ndarray:
        return np.array([self.data.qvel[self.model.jnt_dofadr[j]] for j in self.joint_ids])

    def set_qpos(self, q: Sequence[float]) -> None:
        for j, v in zip(self.joint_ids, q, strict=True):
            self.data.qpos[self.model.jnt_qposadr[j]] = v
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
