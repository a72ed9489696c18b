r"""The analytic model: Lagrange equations of the cart-pole and their linearisation.

State ``x = [x, θ, ẋ, θ̇]`` (plus the motor current ``i`` [A] when the motor
has inductance): cart position [m], positive to the right; pendulum angle
[rad] from upright, positive when the top moves toward +x; their rates.
Input ``u``: terminal voltage [V] for a motor plant, the command of a force
drive otherwise.

Derivation. With cart mass :math:`M = m_c + J_m (K_g/r)^2` (the rotor
inertia reflected through gearbox and pinion), pendulum mass :math:`m`,
pivot-to-centre distance :math:`l`, inertia about the centre :math:`J`,
the pendulum's centre is at :math:`(x + l\sin θ,\; l\cos θ)` and

.. math::

    T = \tfrac12 M \dot x^2 + \tfrac12 m\big[(\dot x + l\cos θ\,\dot θ)^2
        + (l\sin θ\,\dot θ)^2\big] + \tfrac12 J\dot θ^2, \qquad
    V = m g l\cos θ .

Lagrange's equations with cart friction :math:`c\dot x`, pivot friction
:math:`b\dot θ` and drive force :math:`F` give (eq. 1, 2)

.. math::

    (M + m)\ddot x + m l\cos θ\,\ddot θ - m l\sin θ\,\dot θ^2 = F - c\dot x

    m l\cos θ\,\ddot x + (J + m l^2)\ddot θ - m g l\sin θ = -b\dot θ

The drive (eq. 3): a DC motor turning :math:`G = K_g/r` rad per metre
pushes with :math:`F = K_t G\, i`, with the current from
:math:`L\,di/dt = u - R i - K_e G \dot x`; for :math:`L = 0`,
:math:`F = (K_t G/R)\,u - (K_t K_e G^2/R)\,\dot x`. A force drive gives
:math:`F = k u`.

References:
    Seed 000 (UERJ 2010), eqs. 9-17, derives the same system by
    Newton-Euler; its back-EMF term carries Kg where Kg² is right.
    Seed 002 (USP LASI 2017) writes eq. 1-2 with F = k·u.
"""

from __future__ import annotations

import itertools

import numpy as np

from invpend.errors import InvpendError
from invpend.params import Plant

__all__ = ["FRICTION_IMPEDANCE", "FRICTION_TIME_CONSTANT", "dynamics", "energy", "friction_force", "mass_matrix", "linearize", "linearize_discrete", "operating_point", "pendulum_energy", "wrap"]

_ABOUT = {"upright": 0.0, "hanging": np.pi}


def wrap(angle):
    """An angle (or array of angles) in [−π, π) [rad]: the distance from upright, whatever the turns.

    An array already in [−π, π) comes back as a copy of itself: the modulo would change nothing but its
    last bits, and costs ten times the check (a balance run's ten thousand angles all are).
    """
    if isinstance(angle, np.ndarray) and angle.size and -np.pi <= angle.min() and angle.max() < np.pi:
        return angle.copy()
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _drive(plant: Plant, x_dot: float, u: float, current: float | None) -> float:
    """Drive force on the cart [N] (eq. 3)."""
    if plant.motor is None:
        return plant.force.gain * u
    mot = plant.motor
    G = mot.transmission
    if current is None:
        current = (u - mot.back_emf_constant * G * x_dot) / mot.resistance
    return mot.torque_constant * G * current


def mass_matrix(plant: Plant, theta: float = 0.0) -> np.ndarray:
    """The mass matrix of eqs. 1-2 at angle θ [rad]: ``[[M + m, m·l·cos θ], [m·l·cos θ, J + m·l²]]`` [kg, kg·m, kg·m²]."""
    m, l = plant.pendulum.mass, plant.pendulum.com_distance
    c = m * l * np.cos(theta)
    return np.array([[plant.cart_mass_total + m, c], [c, plant.pendulum.inertia + m * l * l]])


FRICTION_TIME_CONSTANT = 0.01
"""Time constant of MuJoCo's friction-loss constraints (``solreffriction``, damping ratio 1) [s]."""
FRICTION_IMPEDANCE = 0.99
"""Their impedance (``solimpfriction``'s d0 = dmax) [-]: the closer to 1, the harder the stick."""


def friction_force(plant: Plant, Minv: np.ndarray, acc: np.ndarray, v: np.ndarray) -> np.ndarray:
    r"""Dry friction on (cart, pendulum) [N, N·m], by the law MuJoCo's friction-loss constraints follow.

    MuJoCo does not switch between stick and slip: each step it solves for the
    friction forces λ the box-constrained quadratic program

    .. math::

        \min_{|λ_i| ≤ η_i}\; \tfrac12 λ^T (A + R) λ + λ^T (a_0 - a_{ref}),
        \qquad A = M^{-1},\; a_{ref} = -\frac{2}{d\,τ} v,\;
        R = \frac{1 - d}{d}\,\mathrm{diag}(M^{-1}(q_0))

    (its Computation chapter: soft constraints, friction loss): without the
    limits η the joint would decelerate as :math:`\dot v = a_{ref}`, a stop
    within about τ; within them the friction sticks, outside them it slides
    with :math:`|λ_i| = η_i`. Here :math:`a_0` is the acceleration without
    friction, :math:`M^{-1}` the inverse mass matrix, :math:`q_0` the model's
    reference pose (upright), τ = :data:`FRICTION_TIME_CONSTANT` and
    d = :data:`FRICTION_IMPEDANCE`. MuJoCo raises τ to two timesteps when it
    is shorter (``refsafe``), so above a 5 ms timestep the laws differ. As a
    constraint it is computed from the velocity at the start of each step,
    so MuJoCo's trajectory approaches this continuous law as the timestep
    shrinks. The program is solved exactly, by its active set (at most 9).

    Args:
        plant: the rig (its :attr:`~invpend.params.Plant.coulomb_limits` are η).
        Minv: the inverse mass matrix at the current pose (2×2).
        acc: the accelerations without dry friction [m/s², rad/s²].
        v: the velocities [m/s, rad/s].
    """
    eta = np.asarray(plant.coulomb_limits, float)
    d, tau = FRICTION_IMPEDANCE, FRICTION_TIME_CONSTANT
    on = eta > 0
    H = (Minv + np.diag((1 - d) / d * np.diag(np.linalg.inv(mass_matrix(plant)))))[np.ix_(on, on)]
    c = (acc + 2 / (d * tau) * v)[on]
    limits = eta[on]
    best = None
    for signs in itertools.product((-1, 0, 1), repeat=len(limits)):  # -1/+1: at the limit, 0: free
        signs = np.array(signs)
        lam = signs * limits
        free = signs == 0
        if free.any():
            rest = c[free] + H[np.ix_(free, ~free)] @ lam[~free]
            lam[free] = -np.linalg.solve(H[np.ix_(free, free)], rest)
        grad = H @ lam + c
        inside = np.all(np.abs(lam[free]) <= limits[free] * (1 + 1e-12))
        held = np.all(signs[~free] * grad[~free] <= 1e-12 * (1 + np.abs(c[~free])))  # no gain in leaving a limit
        if inside and held:
            best = lam
            break
    if best is None:  # round-off at a boundary between two active sets: the nearest feasible one
        best = np.clip(-np.linalg.solve(H, c), -limits, limits)
    out = np.zeros(2)
    out[on] = best
    return out


def dynamics(plant: Plant, x, u: float) -> np.ndarray:
    """Time derivative of the state, ``ẋ = f(x, u)`` (eqs. 1-3), with dry friction by :func:`friction_force`.

    Args:
        plant: the rig.
        x: state ``[x, θ, ẋ, θ̇]`` [m, rad, m/s, rad/s], with the current
            [A] appended when the motor has inductance.
        u: voltage [V] or force command.

    Returns:
        The derivative, same length as ``x``.
    """
    M, m = plant.cart_mass_total, plant.pendulum.mass
    l, J = plant.pendulum.com_distance, plant.pendulum.inertia
    c, b, g = plant.cart_viscous_total, plant.pendulum.viscous_friction, plant.gravity
    _, th, xd, thd = x[:4]
    current = x[4] if plant.has_current_state else None

    F = _drive(plant, xd, u, current)
    s, co = np.sin(th), np.cos(th)
    # Mass matrix [[M + m, m l cos θ], [m l cos θ, J + m l²]] and right-hand side.
    a11, a12, a22 = M + m, m * l * co, J + m * l * l
    r1 = F - c * xd + m * l * s * thd * thd
    r2 = m * g * l * s - b * thd
    det = a11 * a22 - a12 * a12
    Minv = np.array([[a22, -a12], [-a12, a11]]) / det
    acc = Minv @ np.array([r1, r2])
    if any(plant.coulomb_limits):
        acc = acc + Minv @ friction_force(plant, Minv, acc, np.array([xd, thd]))
    xdd, thdd = acc
    out = [xd, thd, xdd, thdd]
    if current is not None:
        mot = plant.motor
        out.append((u - mot.resistance * current - mot.back_emf_constant * mot.transmission * xd) / mot.inductance)
    return np.array(out, dtype=float)


def operating_point(plant: Plant, about: str = "upright") -> np.ndarray:
    """The equilibrium state ``[0, θ0, 0, 0(, 0)]`` with θ0 = 0 (upright) or π (hanging)."""
    if about not in _ABOUT:
        raise InvpendError(f"about must be 'upright' or 'hanging', got {about!r}")
    x0 = np.zeros(len(plant.state_names))
    x0[1] = _ABOUT[about]
    return x0


def ode_method(plant: Plant, duration: float) -> str:
    """The ``solve_ivp`` method for the analytic model over ``duration`` [s]: "Radau" (implicit) when it is
    stiff — the motor current, or a back-EMF damping far faster than the run, where an explicit method takes
    about |λ|·duration steps — else "DOP853"."""
    fastest = np.abs(np.linalg.eigvals(linearize(plant)[0])).max()
    return "Radau" if plant.has_current_state or fastest * duration > 1e3 else "DOP853"


def linearize(plant: Plant, about: str = "upright") -> tuple[np.ndarray, np.ndarray]:
    r"""Continuous-time ``(A, B)`` of eqs. 1-3 at an equilibrium, in closed form.

    With :math:`σ = \cos θ_0` (+1 upright, -1 hanging) and
    :math:`Δ = (M + m)(J + m l^2) - m^2 l^2`, the inverse mass matrix is
    :math:`\frac1Δ [[J + m l^2, -m l σ], [-m l σ, M + m]]`; gravity gives
    the stiffness :math:`m g l σ` on θ, friction and back-EMF the damping
    :math:`-(c + K_t K_e G^2/R)` on ẋ (no inductance) and :math:`-b` on θ̇.

    Args:
        plant: the rig.
        about: "upright" (θ0 = 0) or "hanging" (θ0 = π).

    Returns:
        ``A`` (n×n) and ``B`` (n×1), n = 4, or 5 with inductance; the state is
        the deviation from :func:`operating_point`, u the deviation from 0.
    """
    sigma = np.cos(operating_point(plant, about)[1])
    M, m = plant.cart_mass_total, plant.pendulum.mass
    l, J = plant.pendulum.com_distance, plant.pendulum.inertia
    c, b, g = plant.cart_viscous_total, plant.pendulum.viscous_friction, plant.gravity
    delta = (M + m) * (J + m * l * l) - (m * l) ** 2
    Minv = np.array([[J + m * l * l, -m * l * sigma], [-m * l * sigma, M + m]]) / delta
    stiffness = np.array([[0.0, 0.0], [0.0, m * g * l * sigma]])
    damping = np.diag([-c, -b])

    n = len(plant.state_names)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 0:2] = Minv @ stiffness
    if plant.motor is None:
        force_per_u = plant.force.gain
    else:
        mot = plant.motor
        G = mot.transmission
        if plant.has_current_state:
            A[2:4, 4] = Minv[:, 0] * mot.torque_constant * G
            A[4, 2] = -mot.back_emf_constant * G / mot.inductance
            A[4, 4] = -mot.resistance / mot.inductance
            B[4, 0] = 1.0 / mot.inductance
            force_per_u = 0.0
        else:
            damping[0, 0] -= mot.torque_constant * mot.back_emf_constant * G * G / mot.resistance
            force_per_u = mot.torque_constant * G / mot.resistance
    A[2:4, 2:4] = Minv @ damping
    B[2:4, 0] = Minv[:, 0] * force_per_u
    return A, B


def linearize_discrete(plant: Plant, timestep: float, about: str = "upright") -> tuple[np.ndarray, np.ndarray]:
    r"""Discrete ``(Ad, Bd)`` of eqs. 1-3 stepped the way MuJoCo's implicitfast integrator steps.

    This is not a zero-order-hold discretisation (``c2d``): it is the
    one-step map of MuJoCo's integrator applied to the analytic model, so
    it can be held against ``mjd_transitionFD`` (see
    :func:`invpend.mujoco_linearize.transition_mujoco`). With step :math:`h`, mass
    matrix :math:`M_0`, stiffness :math:`K`, velocity damping :math:`D`:

    1. current (inductance only), integrated exactly over the step with
       the velocity held, and used by the force within the same step
       (MuJoCo's ``actearly``): :math:`i' = Φ i + \frac{1-Φ}{R}(u - K_e G \dot x)`,
       :math:`Φ = e^{-hR/L}`;
    2. velocity, implicit in the damping:
       :math:`v' = v + h (M_0 - hD)^{-1}(K q + D v + b\,u)`;
    3. position, semi-implicit: :math:`q' = q + h v'`.

    Args:
        plant: the rig.
        timestep: h [s].
        about: "upright" or "hanging".
    """
    h = timestep
    A, B = linearize(plant, about)
    n = A.shape[0]
    # Work in force coordinates: M0 · [ẍ, θ̈] = stiffness·q + damping·v + drive.
    M0 = mass_matrix(plant, operating_point(plant, about)[1])
    forces = M0 @ A[2:4, :]  # rows: generalised force per state entry
    force_u = M0 @ B[2:4, 0]
    if plant.has_current_state:
        mot = plant.motor
        phi = np.exp(-h * mot.resistance / mot.inductance)
        # i' as a linear function of [x, θ, ẋ, θ̇, i] and u.
        i_next = np.zeros(n)
        i_next[2] = -(1 - phi) * mot.back_emf_constant * mot.transmission / mot.resistance
        i_next[4] = phi
        i_next_u = (1 - phi) / mot.resistance
        force_i = forces[:, 4].copy()
        forces = forces + np.outer(force_i, i_next)
        forces[:, 4] = force_i * phi
        force_u = force_u + force_i * i_next_u
    damping = forces[:, 2:4]
    W = np.linalg.inv(M0 - h * damping)
    dv = h * W @ forces  # v' - v as a function of the state
    dv_u = h * W @ force_u
    Ad = np.eye(n)
    Bd = np.zeros((n, 1))
    Ad[2:4, :] += dv
    Bd[2:4, 0] = dv_u
    Ad[0:2, :] += h * Ad[2:4, :]
    Bd[0:2, 0] = h * Bd[2:4, 0]
    if plant.has_current_state:
        Ad[4, :] = i_next
        Bd[4, 0] = i_next_u
    return Ad, Bd


def energy(plant: Plant, x) -> float:
    r"""Mechanical energy :math:`T + V` [J] (potential zero at pivot height).

    Includes the reflected rotor inertia in the kinetic energy; excludes
    the magnetic energy of the winding.
    """
    M, m = plant.cart_mass_total, plant.pendulum.mass
    l, J, g = plant.pendulum.com_distance, plant.pendulum.inertia, plant.gravity
    _, th, xd, thd = x[:4]
    kinetic = 0.5 * (M + m) * xd**2 + m * l * np.cos(th) * xd * thd + 0.5 * (J + m * l * l) * thd**2
    return float(kinetic + m * g * l * np.cos(th))


def pendulum_energy(plant: Plant, theta, theta_dot):
    r"""Pendulum energy relative to upright at rest [J]: 0 upright, −2·m·g·l hanging at rest.

    :math:`E = ½ (J + m l²) θ̇² + m g l (\cos θ − 1)`; θ [rad], θ̇ [rad/s], scalars or arrays.
    """
    p = plant.pendulum
    jp = p.inertia + p.mass * p.com_distance**2
    return 0.5 * jp * np.square(theta_dot) + p.mass * plant.gravity * p.com_distance * (np.cos(theta) - 1.0)
