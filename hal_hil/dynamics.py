"""The host's own dynamics model of the arm, for inertia segments and gravity feed-forward.

The seed's "prepare move" computes the joint loading at each via point. Here the host loads the
arm's MJCF into MuJoCo (its own copy: the host never touches the simulation, and the same code
serves real drives on a real arm) and reads, at a configuration q with the arm at rest, each
joint's diagonal of the mass matrix (its effective inertia, armature included) and its gravity
load (the bias force at zero velocity).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hal_hil.mujoco_timers import quiet_timers_where_clocks_are_slow
from hal_hil.trajectory import LocationSegment

DRIVE = 0x4  # inertia segment control word: servo with feed-forward J a + G


@dataclass(frozen=True)
class InertiaSegment:
    """The seed's inertia-joint-segment table: J(s) = j1 s + j0, G(s) = g1 s + g0."""

    j1: float
    j0: float
    g1: float
    g0: float
    duration_ms: int
    control: int = DRIVE


class ArmModel:
    def __init__(self, mjcf: str | Path, joint_names: Sequence[str]) -> None:
        quiet_timers_where_clocks_are_slow()
        self.model = mujoco.MjModel.from_xml_path(str(mjcf))
        # the arm's own dynamics, never a contact's: a scene model (a hand at rest on a block,
        # a table) may touch in the reference pose the other joints are left at
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.data = mujoco.MjData(self.model)
        self.names = list(joint_names)
        ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.names]
        missing = [n for n, i in zip(self.names, ids, strict=True) if i < 0]
        if missing:
            raise ValueError(f"{mjcf}: no joint named {', '.join(missing)}")
        self._qadr = np.array([int(self.model.jnt_qposadr[i]) for i in ids], dtype=np.intp)
        self._dof = np.array([int(self.model.jnt_dofadr[i]) for i in ids], dtype=np.intp)
        self._M = np.zeros((self.model.nv, self.model.nv))
        # MjData's arrays as numpy views, taken once: the inverse dynamics runs every SYNC
        d = self.data
        self._qpos, self._qvel, self._qacc = d.qpos, d.qvel, d.qacc
        self._qfrc_inverse, self._qpos0 = d.qfrc_inverse, self.model.qpos0.copy()

    def loading(self, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """(effective inertia per joint, gravity load per joint) at rest at ``q``."""
        d = self.data
        self._set_q(q)
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)
        mujoco.mj_fullM(self.model, d, self._M)
        inertia = self._M[self._dof, self._dof].copy()
        gravity = d.qfrc_bias[self._dof].copy()
        return inertia, gravity

    def _set_q(self, q: Sequence[float]) -> None:
        """qpos: the model's reference pose, the named joints at ``q``."""
        if len(q) != len(self._qadr):
            raise ValueError(f"{len(q)} joint positions for {len(self._qadr)} joints")
        self._qpos[:] = self._qpos0
        self._qpos[self._qadr] = q

    def inverse(self, q: Sequence[float], qd: Sequence[float],
                qdd: Sequence[float]) -> np.ndarray:
        """Joint torques for the motion (q, qd, qdd): inverse dynamics of the whole arm
        (inertia with its coupling, Coriolis and centrifugal terms, gravity, damping)."""
        if not len(q) == len(qd) == len(qdd):
            raise ValueError("q, qd and qdd differ in length")
        self._set_q(q)
        self._qvel[:] = 0.0
        self._qacc[:] = 0.0
        self._qvel[self._dof] = qd
        self._qacc[self._dof] = qdd
        mujoco.mj_inverse(self.model, self.data)
        return self._qfrc_inverse[self._dof]

    def inertia_tables(self, start: Sequence[float],
                       location: Sequence[Sequence[LocationSegment]]
                       ) -> list[list[InertiaSegment]]:
        """Inertia segments matching the location segments, from the loading at each via."""
        n_seg = len(location[0])
        vias = [list(start)] + [[table[k].position(1.0) for table in location]
                                for k in range(n_seg)]
        loads = [self.loading(q) for q in vias]
        out: list[list[InertiaSegment]] = []
        for j, table in enumerate(location):
            segs = []
            for k, seg in enumerate(table):
                (J0, G0), (J1, G1) = loads[k], loads[k + 1]
                segs.append(InertiaSegment(float(J1[j] - J0[j]), float(J0[j]),
                                           float(G1[j] - G0[j]), float(G0[j]),
                                           seg.duration_ms))
            out.append(segs)
        return out
