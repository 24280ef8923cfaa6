"""Kinematics of the arm (issue 12): forward from the MJCF, inverse in closed form for the
Stanford arm's geometry, numeric on MuJoCo's Jacobians for any other arm.

* :class:`ArmKinematics` loads the model (the same MJCF the rack simulates and the host's
  dynamics load), and gives the tool frame (a site, ``payload`` by default) for joint values
  (``forward``, MuJoCo's ``mj_kinematics``), the site's Jacobian and the joints' limits.
* :class:`StanfordArmIK` reads the geometry from that model and checks it is the Stanford arm's:
  waist about z, shoulder about y through the waist axis, a boom sliding along x through the
  shoulder, a spherical wrist roll (x), pitch (y), roll (x) whose axes meet at the pitch joint.
  Its inverse is closed form: the wrist centre from the goal, the boom's length and direction
  from the wrist centre, the wrist's X-Y-X angles from what rotation is left. A configuration
  is ``(arm, wrist)``: ``arm`` +1 with the boom pointing along the waist angle, -1 turned half
  round with the shoulder over the top; ``wrist`` the sign of the wrist pitch. Every
  configuration inside the joint limits is a solution; by default the one nearest the current
  joint values is taken.
* :func:`numeric_ik` solves by damped least squares on ``mj_jacSite`` from the current joint
  values, inside the limits: for models the closed form does not fit.

A goal that no solution reaches is refused with :class:`KinematicsError` naming the goal and
the joint limit (or the reach) in the way. Angles are radians, lengths metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hal_hil.frames import Frame, rot, rotation_angle

LIMIT_TOL = 1e-9  # a solution this far past a limit counts as at it


class KinematicsError(ValueError):
    """A goal the arm cannot take: the message names the goal and the limit in the way."""


@dataclass(frozen=True)
class JointLimit:
    name: str
    low: float
    high: float
    prismatic: bool

    def text(self, value: float) -> str:
        unit, k = ("m", 1.0) if self.prismatic else ("deg", 180 / math.pi)
        side, bound = ("below", self.low) if value < self.low else ("beyond", self.high)
        return (f"{self.name} would need {value * k:.4g} {unit}, {side} its limit "
                f"{bound * k:.4g} {unit}")


class ArmKinematics:
    """Forward kinematics, Jacobian and limits of the arm's joints, from its MJCF."""

    def __init__(self, model_path: str | Path, joints: Sequence[str], site: str = "payload"):
        self.model = mujoco.MjModel.from_xml_path(str(model_path))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joint_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joints]
        for name, j in zip(joints, self.joint_ids, strict=True):
            if j < 0:
                raise KinematicsError(f"the model has no joint {name!r}")
        self.site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site < 0:
            raise KinematicsError(f"the model has no site {site!r} (the tool frame)")
        self.qadr = [int(m.jnt_qposadr[j]) for j in self.joint_ids]
        self.dofadr = [int(m.jnt_dofadr[j]) for j in self.joint_ids]
        self.limits = [JointLimit(name, float(m.jnt_range[j][0]), float(m.jnt_range[j][1]),
                                  int(m.jnt_type[j]) == mujoco.mjtJoint.mjJNT_SLIDE)
                       for name, j in zip(joints, self.joint_ids, strict=True)]

    def _set(self, q: Sequence[float]) -> None:
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def forward(self, q: Sequence[float]) -> Frame:
        """The tool site's frame (world) at joint values ``q``."""
        self._set(q)
        return Frame(self.data.site_xmat[self.site].reshape(3, 3).copy(),
                     self.data.site_xpos[self.site].copy())

    def jacobian(self, q: Sequence[float]) -> np.ndarray:
        """6 x n: the site's linear then angular velocity per joint velocity."""
        self._set(q)
        mujoco.mj_comPos(self.model, self.data)
        jp = np.zeros((3, self.model.nv))
        jr = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jp, jr, self.site)
        return np.vstack([jp[:, self.dofadr], jr[:, self.dofadr]])

    def violation(self, q: Sequence[float]) -> tuple[float, JointLimit | None, float]:
        """The largest distance past a limit, the joint and its value (0, None: none)."""
        worst, which, value = 0.0, None, 0.0
        for lim, v in zip(self.limits, q, strict=True):
            over = max(lim.low - v, v - lim.high)
            if over > worst:
                worst, which, value = over, lim, v
        return worst, which, value

    def check(self, q: Sequence[float], goal: str) -> None:
        over, lim, v = self.violation(q)
        if lim is not None and over > LIMIT_TOL:
            raise KinematicsError(f"{goal}: {lim.text(v)}")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _pose_error(goal: Frame, at: Frame) -> np.ndarray:
    """Position error and rotation error (axis times angle, world) from ``at`` to ``goal``."""
    r = goal.rotation @ at.rotation.T
    angle = rotation_angle(r)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    n = float(np.linalg.norm(w))
    if n > 1e-12:
        axis = w / n
    elif angle < 1e-9:
        axis = np.zeros(3)
    else:  # half a turn: the axis from the symmetric part
        axis = np.sqrt(np.maximum(np.diag(r) + 1.0, 0.0) / 2.0)
    return np.concatenate([goal.position - at.position, axis * angle])


def numeric_ik(kin: ArmKinematics, goal: Frame, current: Sequence[float], name: str = "goal",
               tol: float = 1e-10, iterations: int = 200, damping: float = 1e-3) -> np.ndarray:
    """Joint values that put the tool at ``goal``: damped least squares from ``current``,
    each step clamped into the limits. Refused when it does not converge."""
    q = np.asarray(current, dtype=float).copy()
    low = np.array([lim.low for lim in kin.limits])
    high = np.array([lim.high for lim in kin.limits])
    q = np.clip(q, low, high)
    for _ in range(iterations):
        e = _pose_error(goal, kin.forward(q))
        if float(np.linalg.norm(e)) < tol:
            return q
        jac = kin.jacobian(q)
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping ** 2 * np.eye(6), e)
        q = np.clip(q + step, low, high)
    e = _pose_error(goal, kin.forward(q))
    raise KinematicsError(f"{name}: out of reach within the joint limits (numeric solution "
                          f"{np.linalg.norm(e[:3]) * 1e3:.3g} mm and "
                          f"{math.degrees(np.linalg.norm(e[3:])):.3g} deg away)")


@dataclass(frozen=True)
class Configuration:
    arm: int = 1  # +1 boom along the waist angle, -1 turned half round over the top
    wrist: int = 1  # the sign of the wrist pitch (0 counts as +1)


def configuration(q: Sequence[float]) -> Configuration:
    """The configuration joint values ``q`` of the Stanford arm are in."""
    return Configuration(1 if math.cos(q[1]) >= 0 else -1, 1 if q[4] >= 0 else -1)


class StanfordArmIK:
    """Closed-form inverse kinematics of an RRP arm with a spherical X-Y-X wrist."""

    def __init__(self, kin: ArmKinematics) -> None:
        if len(kin.joint_ids) != 6:
            raise KinematicsError("the closed form is for six joints")
        self.kin = kin
        m, d = kin.model, kin.data
        kin._set([0.0] * 6)
        axes = [d.xaxis[j].copy() for j in kin.joint_ids]
        anchors = [d.xanchor[j].copy() for j in kin.joint_ids]
        want = [(0, 0, 1), (0, 1, 0), (1, 0, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0)]
        kinds = [int(m.jnt_type[j]) for j in kin.joint_ids]
        hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
        ok = kinds == [hinge, hinge, slide, hinge, hinge, hinge] and all(
            np.allclose(a, w, atol=1e-9) for a, w in zip(axes, want, strict=True))
        self.shoulder = anchors[1]
        self.wrist0 = anchors[4]  # the wrist centre at q = 0
        boom = self.wrist0 - self.shoulder
        ok = ok and abs(anchors[0][0]) < 1e-9 and abs(anchors[0][1]) < 1e-9 \
            and abs(self.shoulder[0]) < 1e-9 and abs(self.shoulder[1]) < 1e-9 \
            and np.allclose(boom[1:], 0.0, atol=1e-9) and boom[0] > 0 \
            and self._on_x_line(anchors[3]) and self._on_x_line(anchors[5])
        if not ok:
            raise KinematicsError("the model is not the Stanford arm's geometry (RRP with a "
                                  "spherical X-Y-X wrist): use numeric_ik")
        self.boom0 = float(boom[0])  # shoulder to wrist centre along the boom at q3 = 0
        tool0 = kin.forward([0.0] * 6)
        self.tool_rot0 = tool0.rotation
        self.tool_offset = tool0.position - self.wrist0  # wrist centre to tool, at q = 0

    def _on_x_line(self, p: np.ndarray) -> bool:
        """On the boom's axis (the wrist rolls' axes at q = 0)."""
        return abs(p[1] - self.shoulder[1]) < 1e-9 and abs(p[2] - self.shoulder[2]) < 1e-9

    def forward(self, q: Sequence[float]) -> Frame:
        """The tool frame by the closed form (checked against MuJoCo's site in the tests)."""
        arm = rot("Z", q[0]) @ rot("Y", q[1])
        wrist = rot("X", q[3]) @ rot("Y", q[4]) @ rot("X", q[5])
        centre = self.shoulder + arm @ np.array([self.boom0 + q[2], 0.0, 0.0])
        r = arm @ wrist
        return Frame(r @ self.tool_rot0, centre + r @ self.tool_offset)

    def solutions(self, goal: Frame, current: Sequence[float] | None = None
                  ) -> list[tuple[Configuration, np.ndarray]]:
        """Every configuration's joint values for ``goal``, limits not yet applied (a wrist at
        its singularity takes the current wrist roll, or 0)."""
        r_w = goal.rotation @ self.tool_rot0.T  # the wrist's rotation, world
        centre = goal.position - r_w @ self.tool_offset
        v = centre - self.shoulder
        reach = float(np.linalg.norm(v))
        q3 = reach - self.boom0
        q1 = math.atan2(v[1], v[0])
        q2 = math.atan2(-v[2], math.hypot(v[0], v[1]))
        out = []
        for arm, (a1, a2) in ((1, (q1, q2)), (-1, (_wrap(q1 + math.pi), _wrap(math.pi - q2)))):
            m = (rot("Z", a1) @ rot("Y", a2)).T @ r_w
            c5 = m[0, 0]
            b = math.atan2(math.hypot(m[0, 1], m[0, 2]), c5)  # (acos loses digits near 0)
            if math.sin(b) < 1e-12:  # wrist singular: only q4 + q6 (or q4 - q6) is fixed
                q4, q6 = self._split_rolls(math.atan2(m[2, 1], m[1, 1]), c5 > 0,
                                           0.0 if current is None else current[3])
                for wrist in (1, -1):
                    out.append((Configuration(arm, wrist),
                                np.array([a1, a2, q3, q4, b * wrist, q6])))
                continue
            q6 = math.atan2(m[0, 1], m[0, 2])  # (sin b > 0 scales both)
            if math.sin(b) > 0.5:
                q4 = math.atan2(m[1, 0], -m[2, 0])
            else:  # near the singularity the first column is tiny: q4 from the 2x2 block,
                #     [m11 m21] = [[cos q6, -cos b sin q6], [cos b sin q6, cos q6]] [cos q4 sin q4]
                q4 = _wrap(math.atan2(m[2, 1], m[1, 1])
                           - math.atan2(math.cos(b) * math.sin(q6), math.cos(q6)))
            for wrist, (r4, r6) in ((1, (q4, q6)), (-1, (_wrap(q4 + math.pi),
                                                         _wrap(q6 + math.pi)))):
                if math.sin(b) < 1e-6:  # the rolls' split is barely determined here: inside
                    #     the limits if a shift of it can do (the pose moves by b times it)
                    r4, r6 = self._split_rolls(_wrap(r4 + r6), True, r4)
                out.append((Configuration(arm, wrist), np.array([a1, a2, q3, r4, b * wrist, r6])))
        return out

    def _split_rolls(self, total: float, same_sense: bool, preferred: float
                     ) -> tuple[float, float]:
        """Wrist roll and tool roll whose sum (``same_sense``, pitch 0) or difference (pitch
        half a turn) is ``total``: the wrist roll as near ``preferred`` as both limits allow."""
        lim4, lim6 = self.kin.limits[3], self.kin.limits[5]

        def tool_roll(q4: float) -> float:
            return _wrap(total - q4) if same_sense else _wrap(q4 - total)

        q4 = min(max(preferred, lim4.low), lim4.high)
        q6 = tool_roll(q4)
        if not lim6.low <= q6 <= lim6.high:  # move the wrist roll by what the tool roll is over
            excess = q6 - min(max(q6, lim6.low), lim6.high)
            q4 = min(max(q4 + (excess if same_sense else -excess), lim4.low), lim4.high)
            q6 = tool_roll(q4)
        return q4, q6

    def inverse(self, goal: Frame, current: Sequence[float] | None = None,
                config: Configuration | None = None, name: str = "goal") -> np.ndarray:
        """Joint values for ``goal`` inside the limits: in ``config`` if given, else the
        solution nearest ``current`` (the first configuration without ``current``)."""
        cands = [(c, q) for c, q in self.solutions(goal, current)
                 if config is None or c == config]
        inside = [(c, q) for c, q in cands if self.kin.violation(q)[0] <= LIMIT_TOL]
        if not inside:
            _, lim, value = min((self.kin.violation(q) for _, q in cands),
                                key=lambda t: t[0])
            which = "" if config is None else f" in configuration {config}"
            raise KinematicsError(f"{name}{which}: {lim.text(value)}" if lim is not None
                                  else f"{name}: no solution{which}")
        if current is None:
            return inside[0][1]
        cur = np.asarray(current, dtype=float)
        return min(inside, key=lambda cq: float(np.sum((cq[1] - cur) ** 2)))[1]
