r"""Swing-up and catch: energy shaping within the rig's voltage and track limits.

The pendulum's energy relative to upright (zero upright, :math:`-2mgl` hanging
at rest), with :math:`J_p = J + m l^2` its inertia about the pivot,

.. math:: E = \tfrac12 J_p \dot θ^2 + m g l (\cos θ - 1),

changes with the cart's acceleration :math:`a` as
:math:`\dot E = -m l \cos θ\, \dot θ\, a` (from eq. 2 of :mod:`invpend.model`).
:class:`EnergySwingUp` (Åström & Furuta, 2000) asks for

.. math:: a = \operatorname{sat}_{a_{max}}\big(k\,(E - E_r)\,\dot θ \cos θ\big) - k_x x - k_v \dot x,

so :math:`\dot E = -m l k (E - E_r)(\dot θ\cos θ)^2` drives E to a small
:math:`E_r > 0` (enough to reach the top), a weak spring keeps the cart near
the centre, and a *track guard* brakes at full deceleration whenever the
cart could not otherwise stop before ``soft_limit`` of the half-travel.
The acceleration becomes a voltage through the drive's force law, back-EMF
included: :math:`u = (M a + (c + K_t K_e G^2/R)\,\dot x) / (K_t G / R)`.

:class:`LyapunovCatch` switches to the balancing LQR inside the level set
:math:`V = e^T P e < c_{in}` of its Riccati solution (``e`` the state with θ
wrapped to [−π, π)), with :math:`c_{in}` a multiple of the largest level on
which the LQR's command stays within the voltage limit, and back to
swing-up above :math:`c_{out}` or beyond ``fall_angle`` (hysteresis).

Angles: the energy uses θ as it comes (any number of turns); the balancer
and the catch rule wrap it.

References:
    K. J. Åström, K. Furuta, "Swinging up a pendulum by energy control",
    Automatica 36 (2000) 287-295.
"""

from __future__ import annotations

import math

import numpy as np

from invpend.controllers import StateFeedbackControl, describe_gain
from invpend.gains import StateFeedback
from invpend.interfaces import Controller
from invpend.model import wrap
from invpend.params import Plant

__all__ = ["EnergySwingUp", "LyapunovCatch", "WrappedFeedback", "drive_coefficients"]


def drive_coefficients(plant: Plant) -> tuple[float, float]:
    """``(β, γ)`` of the drive force F = β·u − γ·ẋ [N/unit, N·s/m] (no inductance)."""
    if plant.motor is None:
        return plant.force.gain, 0.0
    mot = plant.motor
    G = mot.transmission
    return mot.torque_constant * G / mot.resistance, mot.torque_constant * mot.back_emf_constant * G * G / mot.resistance


class EnergySwingUp(Controller):
    """Energy shaping for the voltage- (or force-) driven cart (see module docstring).

    Args:
        plant: the rig (its analytic parameters).
        limit: the loop's input limit [V].
        energy_margin: E_r as a fraction of the energy 2·m·g·l the swing needs [-].
        gain: k as a multiple of a_max / (2·m·g·l) [-].
        accel_fraction: a_max as a fraction of the drive's acceleration at
            standstill and full input [-].
        centring: (k_x [1/s²], k_v [1/s]) of the spring keeping the cart near 0.
        soft_limit: fraction of the half-travel the track guard keeps the cart within [-].
    """

    def __init__(self, plant: Plant, limit: float, *, energy_margin: float = 0.05, gain: float = 3.0,
                 accel_fraction: float = 0.5, centring: tuple[float, float] = (2.0, 2.4), soft_limit: float = 0.7):
        p = plant.pendulum
        self.m, self.l, self.g = p.mass, p.com_distance, plant.gravity
        self.jp = p.inertia + p.mass * p.com_distance**2
        self.mass = plant.cart_mass_total + p.mass
        self.beta, self.gamma = drive_coefficients(plant)
        self.friction = plant.cart_viscous_total
        self.energy_needed = 2 * self.m * self.g * self.l
        self.a_max = accel_fraction * limit * self.beta / self.mass
        self.e_ref = energy_margin * self.energy_needed
        self.k = gain * self.a_max / self.energy_needed
        self.kx, self.kv = centring
        self.x_soft = soft_limit * plant.cart.travel / 2
        self.steps = 0
        self.guard_steps = 0  # steps on which the track guard overrode the swing-up

    def reset(self) -> None:
        self.steps = self.guard_steps = 0

    def step(self, t: float, x, r: float) -> float:
        pos, th, vel, thd = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        energy = 0.5 * self.jp * thd * thd + self.m * self.g * self.l * (math.cos(th) - 1.0)
        w = thd * math.cos(th)
        if abs(w) < 1e-3 and energy < -0.9 * self.energy_needed:
            a = self.a_max  # at rest hanging: any push starts the swing
        else:
            a = max(-self.a_max, min(self.a_max, self.k * (energy - self.e_ref) * w))
        a -= self.kx * pos + self.kv * vel
        self.steps += 1
        room = self.x_soft - abs(pos)
        if vel * pos > 0 and vel * vel >= 2 * self.a_max * max(room, 0.0):
            self.guard_steps += 1
            a = -self.a_max if vel > 0 else self.a_max
        return (self.mass * a + (self.friction + self.gamma) * vel) / self.beta


class WrappedFeedback(Controller):
    """State feedback on the state with θ wrapped to [−π, π) (balancing after any number of turns).

    Args:
        gain: the :class:`~invpend.design.StateFeedback` to apply.
    """

    def __init__(self, gain: StateFeedback):
        self.gain = gain
        self._inner = StateFeedbackControl(gain)
        self._buffer: np.ndarray | None = None

    def reset(self) -> None:
        self._inner.reset()

    def describe(self) -> list[str]:
        return describe_gain(self.gain)

    def step(self, t: float, x, r: float) -> float:
        if self._buffer is None or len(self._buffer) != len(x):
            self._buffer = np.zeros(len(x))
        buf = self._buffer
        buf[:] = x
        buf[1] = wrap(buf[1])
        return self._inner.step(t, buf, r)


class LyapunovCatch:
    """Switching rule between "swing" and "balance" (see module docstring).

    Args:
        gain: the balancing LQR (its K and Riccati P).
        limit: the loop's input limit [V].
        level: c_in as a multiple of the largest unsaturated level [-].
        hysteresis: c_out / c_in [-].
        catch_angle: never catch beyond this |θ| [rad].
        fall_angle: back to swing-up beyond this |θ| [rad].
    """

    def __init__(self, gain: StateFeedback, limit: float, *, level: float = 2.0, hysteresis: float = 10.0,
                 catch_angle: float = 0.6, fall_angle: float = 1.0):
        K = np.atleast_2d(gain.K)
        self.P = np.asarray(gain.P)
        n = self.P.shape[0]
        self.unsaturated = limit**2 / (K[:, :n] @ np.linalg.solve(self.P, K[:, :n].T)).item()
        self.c_in = level * self.unsaturated
        self.c_out = hysteresis * self.c_in
        self.catch_angle, self.fall_angle = catch_angle, fall_angle
        self._e = np.zeros(n)

    def value(self, x) -> float:
        """V = eᵀ·P·e with θ wrapped."""
        e = self._e
        e[:] = x[: len(e)]
        e[1] = wrap(e[1])
        return float(e @ self.P @ e)

    def __call__(self, t: float, x, mode: str) -> str:
        th = abs(wrap(float(x[1])))
        if mode == "swing":
            return "balance" if th < self.catch_angle and self.value(x) < self.c_in else "swing"
        return "swing" if th > self.fall_angle or self.value(x) > self.c_out else "balance"
