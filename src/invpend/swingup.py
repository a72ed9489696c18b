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
The acceleration becomes a voltage through the plant's own equations
(collocated partial feedback linearisation, Spong 1994): the force that
gives the cart acceleration a with the pendulum's reaction included,
:math:`F = (M + m)a + m l\cos θ\,\ddot θ(a) - m l \sin θ\,\dot θ^2 + c\dot x`
with :math:`\ddot θ(a) = (m g l \sin θ - b\dot θ - m l \cos θ\, a)/J_p`,
plus the cart's dry friction :math:`F_c` (:attr:`~invpend.params.Plant.coulomb_limits`)
against its motion, or against the push while it is at rest,
then :math:`u = (F + K_t K_e G^2/R\,\dot x)/(K_t G/R)` (the drive's force
law, back-EMF included). Without the reaction terms a heavy pendulum on a
light cart (m/M of a half) turns the pumping into noise; without the dry
friction a cart that sticks never starts the swing (every small push is
held by it).

Derived from the plant (:class:`EnergySwingUp`), so that a rig it was not
tuned on is swung up: the bound :math:`a_{max}` on the pumping
acceleration is the smaller of what the drive sustains while the cart
oscillates at the pendulum's own frequency :math:`ω_0 = \sqrt{m g l/J_p}`
with velocity amplitude :math:`a/ω_0` (back-EMF and friction take their
share: :math:`a_{drive} = (β u_{max} - F_c)/(M + m + (c + γ)/ω_0)`), and what the
track holds (a cart oscillating at :math:`ω_0` with acceleration amplitude a
swings :math:`±a/ω_0^2`; half of the guarded travel is allowed:
:math:`a_{track} = ω_0^2 x_{soft}/2`); the energy gain is a multiple of
:math:`a_{max}/(2 m g l)`, so the pumping saturates (bang-bang, the fastest)
until the energy is close to its target. :func:`pumping_time` says how long
even ideal pumping within :math:`a_{max}` needs: a rig where that exceeds
the time allowed cannot be swung up by any controller within those bounds.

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

import functools
import math

import numpy as np

from invpend.controllers import StateFeedbackControl, describe_gain
from invpend.gains import StateFeedback
from invpend.interfaces import Controller
from invpend.model import wrap
from invpend.params import Plant

__all__ = ["EnergySwingUp", "LyapunovCatch", "WrappedFeedback", "drive_coefficients", "pumping_time"]


def drive_coefficients(plant: Plant) -> tuple[float, float]:
    """``(β, γ)`` of the drive force F = β·u − γ·ẋ [N/unit, N·s/m] (no inductance)."""
    if plant.motor is None:
        return plant.force.gain, 0.0
    mot = plant.motor
    G = mot.transmission
    return mot.torque_constant * G / mot.resistance, mot.torque_constant * mot.back_emf_constant * G * G / mot.resistance


def pumping_time(plant: Plant, a_max: float, *, start: float = 0.01, timestep: float = 1e-3,
                 horizon: float = 60.0) -> float:
    """The time [s] the fastest pumping with |a| ≤ a_max takes from hanging to the energy of upright.

    The cart's acceleration a changes the pendulum's energy at ``Ė = −m·l·cos θ·θ̇·a − b·θ̇²``, so
    bang-bang ``a = −a_max·sign(θ̇·cos θ)`` adds energy as fast as the bound allows: no controller within
    it can swing the pendulum up sooner. Integrated (semi-implicit Euler at ``timestep``) on the
    pendulum alone, with its pivot friction, from ``start`` [rad] off hanging at rest; inf when the
    energy of upright is not reached within ``horizon`` (the losses win).
    """
    p = plant.pendulum
    m, l, g, b = p.mass, p.com_distance, plant.gravity, p.viscous_friction
    jp = p.inertia + m * l * l
    th, w = math.pi - start, 0.0
    for k in range(round(horizon / timestep)):
        if 0.5 * jp * w * w + m * g * l * (math.cos(th) - 1.0) >= 0.0:
            return k * timestep
        a = -a_max if w * math.cos(th) > 0 else a_max
        w += timestep * (m * g * l * math.sin(th) - b * w - m * l * math.cos(th) * a) / jp
        th += timestep * w
    return math.inf


class EnergySwingUp(Controller):
    """Energy shaping for the voltage- (or force-) driven cart (see module docstring).

    Args:
        plant: the rig (its analytic parameters).
        limit: the loop's input limit [V].
        energy_margin: E_r as a fraction of the energy 2·m·g·l the swing needs [-].
        gain: k as a multiple of a_max / (2·m·g·l) [-].
        accel_fraction: a_max as a fraction of the drive's sustained acceleration a_drive [-].
        centring: (k_x [1/s²], k_v [1/s]) of the spring keeping the cart near 0.
        soft_limit: fraction of the half-travel the track guard keeps the cart within [-].
        track_fraction: the share of that guarded half-travel the pumping may swing the cart over [-].
        stick_speed: below this |ẋ| [m/s] the cart counts as at rest for the dry-friction feed-forward, which then
            pushes the way the acceleration is asked rather than the way the cart (barely) moves.

    Attributes:
        a_drive, a_track, a_max: the bounds of the module docstring [m/s²]; a_max = min(accel_fraction·a_drive,
            a_track).
    """

    def __init__(self, plant: Plant, limit: float, *, energy_margin: float = 0.05, gain: float = 10.0,
                 accel_fraction: float = 1.0, centring: tuple[float, float] = (2.0, 2.4), soft_limit: float = 0.7,
                 track_fraction: float = 0.5, stick_speed: float = 0.01):
        p = plant.pendulum
        self.plant = plant
        self.m, self.l, self.g = p.mass, p.com_distance, plant.gravity
        self.jp = p.inertia + p.mass * p.com_distance**2
        self.mass = plant.cart_mass_total + p.mass
        self.beta, self.gamma = drive_coefficients(plant)
        self.friction = plant.cart_viscous_total
        self.dry_friction = plant.coulomb_limits[0]
        self.stick_speed = stick_speed
        self.pivot_friction = p.viscous_friction
        self.energy_needed = 2 * self.m * self.g * self.l
        self.x_soft = soft_limit * plant.cart.travel / 2
        w0 = math.sqrt(self.m * self.g * self.l / self.jp)
        self.a_drive = max(0.0, limit * self.beta - self.dry_friction) / (self.mass + (self.friction + self.gamma) / w0)
        self.a_track = track_fraction * w0 * w0 * self.x_soft
        self.a_max = min(accel_fraction * self.a_drive, self.a_track)
        self.e_ref = energy_margin * self.energy_needed
        self.k = gain * self.a_max / self.energy_needed
        self.kx, self.kv = centring
        self.steps = 0
        self.guard_steps = 0  # steps on which the track guard overrode the swing-up

    @functools.cached_property
    def ideal_pumping_time(self) -> float:
        """:func:`pumping_time` within this swing-up's a_max [s]: no controller within the bound is faster."""
        return pumping_time(self.plant, self.a_max)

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
        s, c = math.sin(th), math.cos(th)
        mlc = self.m * self.l * c
        thdd = (self.m * self.g * self.l * s - self.pivot_friction * thd - mlc * a) / self.jp
        force = self.mass * a + mlc * thdd - self.m * self.l * s * thd * thd + self.friction * vel
        if self.dry_friction:  # against the motion while the cart slides; against the push while it sticks
            way = vel if abs(vel) > self.stick_speed else a
            force += math.copysign(self.dry_friction, way) if way else 0.0
        return (force + self.gamma * vel) / self.beta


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
        track: ``(A, B, room)``: the design model and the largest |x| [m] the balance may reach. A catch
            is then also refused when the linear closed loop ``A − B·K`` from the present state would take
            the cart beyond ±room within ``horizon`` (predicted in steps of 20 ms): the voltage alone
            allows catches that a short track cannot finish.
        horizon: how far that prediction looks [s].
    """

    STEP = 0.02
    """Step of the catch's track prediction [s]."""

    def __init__(self, gain: StateFeedback, limit: float, *, level: float = 2.0, hysteresis: float = 10.0,
                 catch_angle: float = 0.6, fall_angle: float = 1.0, track: tuple | None = None,
                 horizon: float = 3.0):
        K = np.atleast_2d(gain.K)
        self.P = np.asarray(gain.P)
        n = self.P.shape[0]
        self.unsaturated = limit**2 / (K[:, :n] @ np.linalg.solve(self.P, K[:, :n].T)).item()
        self.c_in = level * self.unsaturated
        self.c_out = hysteresis * self.c_in
        self.catch_angle, self.fall_angle = catch_angle, fall_angle
        self._e = np.zeros(n)
        self._flow, self.room = None, math.inf
        if track is not None:
            from scipy.linalg import expm

            A, B, self.room = track
            step = expm((np.asarray(A) - np.asarray(B).reshape(n, -1) @ K[:, :n]) * self.STEP)
            self._flow = np.array([np.linalg.matrix_power(step, k)[0] for k in range(1, round(horizon / self.STEP) + 1)])

    def _error(self, x) -> np.ndarray:
        """The balancer's state error e: x with θ wrapped (in a buffer reused from call to call)."""
        e = self._e
        e[:] = x[: len(e)]
        e[1] = wrap(e[1])
        return e

    def fits(self, x) -> bool:
        """The linear balance from x keeps |x| within the room over the horizon (always, without ``track``)."""
        return self._flow is None or bool(np.abs(self._flow @ self._error(x)).max() <= self.room)

    def value(self, x) -> float:
        """V = eᵀ·P·e with θ wrapped."""
        e = self._error(x)
        return float(e @ self.P @ e)

    def __call__(self, t: float, x, mode: str) -> str:
        th = abs(wrap(float(x[1])))
        if mode == "swing":
            return "balance" if th < self.catch_angle and self.value(x) < self.c_in and self.fits(x) else "swing"
        return "swing" if th > self.fall_angle or self.value(x) > self.c_out else "balance"
