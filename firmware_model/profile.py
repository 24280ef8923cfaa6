"""Motion generators of the drive: stop ramps and the profile-position trapezoid.

Pure functions of (position, velocity) state and a time step, in the joint's SI units. The
drive's servo follows the demand they produce.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Demand:
    """A servo set point: position and velocity demand. (No acceleration: the servo's
    feed-forward comes from the mode, J a + G of the segment tables or 0x60B2 in CSP, so a
    generated acceleration would be data nobody reads.)"""

    position: float
    velocity: float = 0.0


def ramp_to_standstill(d: Demand, decel: float, dt: float) -> bool:
    """Advance ``d`` one step of a constant-deceleration stop; True once it stands still."""
    v = d.velocity
    if v == 0.0 or decel <= 0.0:
        d.velocity = 0.0
        return True
    dv = decel * dt
    if abs(v) <= dv:
        # Stops inside this step: the exact stopping point.
        d.position += v * abs(v) / (2.0 * decel)
        d.velocity = 0.0
        return True
    a = -math.copysign(decel, v)
    d.position += v * dt + 0.5 * a * dt * dt
    d.velocity = v + a * dt
    return False


def profile_step(d: Demand, target: float, v_max: float, accel: float, decel: float,
                 dt: float) -> bool:
    """One step of a trapezoidal move toward ``target``; True when it has arrived.

    The speed toward the target rises at ``accel`` up to ``v_max`` and is never more than it
    can still stop from at ``decel`` in the distance left after this step, so the braking
    phase is exactly ``decel`` and the move lands on the target with no overshoot. Moving away
    (a reversal), it brakes at ``decel`` first; faster than ``v_max`` (lowered mid-move), it
    slows at ``decel``. It only looks at the present state, so a target or limit that changes
    mid-move is followed smoothly; a target moved closer than the stopping distance is passed
    and approached again. A demand within 1e-12 of the target and slower than 1e-12 is on it
    (it lands there in this step).
    """
    v_max = max(v_max, 1e-12)
    accel = max(accel, 1e-12)
    decel = max(decel, 1e-12)
    err = target - d.position
    v = d.velocity
    if abs(err) < 1e-12 and abs(v) < 1e-12:
        d.position, d.velocity = target, 0.0
        return True
    # toward the target (at the target exactly, +1: moving either way is then "away" from
    # the side it is on, and both readings brake the same)
    direction = math.copysign(1.0, err)
    speed = v * direction  # negative while moving away
    c = decel * dt  # the speed one step of braking takes off
    if speed < 0.0:
        new = speed + c  # moving away: brake first
    else:
        new = max(v_max, speed - c) if speed > v_max else min(speed + accel * dt, v_max)
        # the largest speed with new^2 / (2 decel) <= |err| - (speed + new) dt / 2
        bound = 0.5 * (math.sqrt(max(c * c + 8.0 * decel * abs(err) - 4.0 * c * speed, 0.0))
                       - c)
        if new > bound:
            new = max(bound, speed - c)
    v_new = direction * new
    d.position += 0.5 * (v + v_new) * dt
    d.velocity = v_new
    if (target - d.position) * direction <= 0.0 and abs(v_new) <= 2.0 * c \
            and abs(v) <= c * (1.0 + 1e-9):
        # on it or passed it at a crawl, slow enough that stopping here takes no more than
        # one braking step (from faster it passes and comes back at decel)
        d.position, d.velocity = target, 0.0
        return True
    if v_new == -v and abs(target - d.position) <= abs(v) * dt:
        # A step that reversed at half a braking step's speed moved nothing: within c dt / 8
        # of the target, braking by c alternates +-c/2 for ever. Land, no further than this
        # step's speed covers.
        d.position, d.velocity = target, 0.0
        return True
    return False
