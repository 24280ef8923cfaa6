"""The joint servo law: position control with velocity damping, feed-forward, torque limit.

    tau = Kp (p_d - p) + Kd (v_d - v) + Ki * integral(p_d - p) + tau_ff,   |tau| <= tau_max

``tau_ff`` is J(t) * a_d + G(t) from the inertia segment in segment-table mode, or the torque
offset 0x60B2 in cyclic synchronous position mode. The integrator is clamped (anti-windup) and
frozen while the output saturates.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ServoGains:
    kp: float = 2000.0
    kd: float = 60.0
    ki: float = 20000.0
    integral_limit: float = 10.0  # N m; 0 disables the integrator


class ServoLaw:
    def __init__(self, gains: ServoGains | None = None) -> None:
        self.gains = gains or ServoGains()
        self.integral = 0.0
        self.saturated = False

    def reset(self) -> None:
        self.integral = 0.0
        self.saturated = False

    def torque(self, p_d: float, v_d: float, p: float, v: float, tau_ff: float,
               tau_max: float, dt: float) -> float:
        g = self.gains
        err = p_d - p
        tau = g.kp * err + g.kd * (v_d - v) + tau_ff
        ki, lim = g.ki, g.integral_limit
        if ki and lim > 0.0:
            integral = self.integral
            if not self.saturated:
                integral += ki * err * dt
                # clamped to [-lim, lim] (a NaN goes to lim, as max(-lim, min(lim, x)) does)
                if not integral <= lim:
                    integral = lim
                elif integral < -lim:
                    integral = -lim
                self.integral = integral
            tau += integral
        if tau > tau_max:
            self.saturated = True
            return tau_max
        if tau < -tau_max:
            self.saturated = True
            return -tau_max
        self.saturated = False
        return tau
