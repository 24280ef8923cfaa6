"""Motion generators of the drive: stop ramps and the profile-position trapezoid.

Pure functions of (position, velocity) state and a time step, in the joint's SI units. The
drive's servo follows the demand they produce.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Demand:
    """A servo set point: position, velocity and acceleration demand."""

    position: float
    velocity: float = 0.0
    acceleration: float = 0.0


def ramp_to_standstill(d: Demand, decel: float, dt: float) -> bool:
    """Advance ``d`` one step of a constant-deceleration stop; True once it stands still."""
    v = d.velocity
    if v == 0.0 or decel <= 0.0:
        d.velocity = 0.0
        d.acceleration = 0.0
        return True
    dv = decel * dt
    if abs(v) <= dv:
        # Stops inside this step: the exact stopping point.
        d.position += v * abs(v) / (2.0 * decel)
        d.velocity = 0.0
        d.acceleration = 0.0
        return True
    a = -math.copysign(decel, v)
    d.position += v * dt + 0.5 * a * dt * dt
    d.velocity = v + a * dt
    d.acceleration = a
    return False


def profile_step(d: Demand, target: float, v_max: float, accel: float, decel: float,
                 dt: float) -> bool:
    """One step of a trapezoidal move toward ``target``; True when it has arrived.

    The generator brakes when one more step would leave less than the stopping distance at
    ``decel``, at the deceleration (at most ``decel``) that lands exactly on the target with
    no overshoot; otherwise it accelerates at ``accel`` up to ``v_max``, never faster than
    it can still stop from. It handles a target that changes mid-move (including a reversal)
    because it only looks at the present state; a target moved closer than the stopping
    distance is passed and approached again, braking at ``decel``.
    """
    v_max = max(v_max, 1e-12)
    accel = max(accel, 1e-12)
    decel = max(decel, 1e-12)
    err = target - d.position
    v = d.velocity
    if abs(err) < 1e-12 and abs(v) < 1e-12:
        d.position, d.velocity, d.acceleration = target, 0.0, 0.0
        return True
    direction = math.copysign(1.0, err) if err != 0.0 else -math.copysign(1.0, v)
    stopping = v * v / (2.0 * decel)
    moving_toward = v * direction > 0.0
    if moving_toward and stopping >= abs(err) - abs(v) * dt:
        # Brake now: one more step at this speed would leave less than the stopping distance.
        # At the deceleration that lands exactly on the target (at most ``decel``, since the
        # decision looks a step ahead); a target moved closer than that overshoots at decel.
        a_land = v * v / (2.0 * abs(err)) if err != 0.0 else math.inf
        a = -direction * min(a_land, decel)
        # Land exactly when the remaining distance fits in this step.
        if abs(v) <= abs(a) * dt:
            d.position, d.velocity, d.acceleration = target, 0.0, 0.0
            return True
    elif not moving_toward and v != 0.0:
        a = direction * decel  # moving away: brake first
    else:
        a = direction * accel if abs(v) < v_max else 0.0
    v_new = v + a * dt
    # Never faster than what can still be stopped at ``decel`` in the distance left after this
    # step (else a high acceleration with a low deceleration overshoots): the largest v_new
    # with v_new^2 / (2 decel) <= |err| - (|v| + v_new) dt / 2.
    c = decel * dt
    v_stop = 0.5 * (math.sqrt(max(c * c + 8.0 * decel * abs(err) - 4.0 * c * abs(v), 0.0)) - c)
    if moving_toward and abs(v_new) > v_stop:
        v_new = direction * max(v_stop, abs(v) - decel * dt)
        a = (v_new - v) / dt
    if abs(v_new) > v_max and v_new * direction > 0:
        v_new = direction * v_max
        a = (v_new - v) / dt
    d.position += 0.5 * (v + v_new) * dt
    d.velocity = v_new
    d.acceleration = a
    if (target - d.position) * direction < 0.0 and abs(v_new) <= decel * dt * 2:
        d.position, d.velocity, d.acceleration = target, 0.0, 0.0
        return True
    return False
