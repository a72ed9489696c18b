"""Holding the analytic model against MuJoCo, and asking whether the plant is controllable.

:func:`validate` returns a :class:`ValidationReport` with two separate findings.

Whether **the models agree**:

- the continuous ``A, B`` of :func:`invpend.model.linearize` and of
  :func:`invpend.mujoco_linearize.linearize_mujoco`, their entry-by-entry
  relative error and open-loop poles from both;
- the discrete pair of one physics step (``mjd_transitionFD``) against the
  analytic model stepped the way MuJoCo's implicitfast integrator steps;
- the nonlinear models from the same initial state: MuJoCo against
  ``dynamics`` integrated by ``scipy.integrate.solve_ivp`` at tight
  tolerance, as the largest difference in x and θ.

Whether **the plant is controllable** from u (:func:`controllability`, on
the analytic pair): a property of the rig, not of the models' agreement.

Relative error of an entry (:func:`relative_error`): ``|a − b|`` over the
larger of ``|a|``, ``|b|`` and a floor of :data:`FLOOR` times the largest
magnitude in the entry's row of ``[A | B]``. Above the floor an entry is
compared with itself, so a 9 % error in B reads as 9e-2 however large the
rest of its row. Below it (structural zeros, h² terms of the discrete map)
the difference counts against the floor: central differences leave about
1e-11 of the row there, and with inductance MuJoCo's continuous derivative
carries about 2.5e-8 of the row (its dcmotor uses the current predicted at
the end of the 1e-12 s step; see :mod:`invpend.mujoco_linearize`), 1/L times
more for a smaller inductance L. With a 1 % floor and the 1e-4 tolerance the
smallest difference that counts is 1e-6 of the row, as with the row-scaled
error this replaces, while every larger entry is held to 1e-4 of itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from invpend.mujoco_linearize import linearize_mujoco, transition_mujoco
from invpend.model import dynamics, linearize, linearize_discrete, ode_method, operating_point
from invpend.mjcf import motor_constant_note
from invpend.params import Plant
from invpend.pbh import CONTROLLABILITY_TOLERANCE, Controllability, controllability
from invpend.sim import rollout

__all__ = [
    "CONTROLLABILITY_TOLERANCE",
    "FLOOR",
    "Controllability",
    "Tolerances",
    "ValidationReport",
    "controllability",
    "motor_constant_note",
    "relative_error",
    "validate",
]

FLOOR = 1e-2
"""Fraction of its row's largest magnitude below which an entry's error is taken against that fraction [-]
(structural zeros: finite differences and the dcmotor's end-of-step current leave up to ~1e-6 of the row)."""

@dataclass(frozen=True)
class Tolerances:
    """When the two models are said to agree.

    Attributes:
        linear: largest relative error of continuous A, B [-] (see :func:`relative_error`).
        discrete: largest relative error of the one-step Ad, Bd [-].
        angle: largest nonlinear difference in θ [rad].
        position: largest nonlinear difference in x [m].
    """

    linear: float = 1e-4
    discrete: float = 1e-6
    angle: float = 1e-3
    position: float = 1e-3


def relative_error(A_ref, B_ref, A, B, floor: float = FLOOR) -> tuple[np.ndarray, np.ndarray]:
    """Entry-wise ``|ref − other| / max(|ref|, |other|, floor·s)``, ``s`` the largest magnitude in the row.

    ``s`` is taken over the row of ``[A | B]`` of either model. Returns the
    errors of the A part and of the B part [-].
    """
    ref, other = np.hstack([A_ref, B_ref]), np.hstack([A, B])
    mag = np.maximum(np.abs(ref), np.abs(other))
    scale = np.maximum(mag, floor * mag.max(axis=1, keepdims=True))
    err = np.abs(ref - other) / np.where(scale > 0, scale, 1.0)
    n = A_ref.shape[1]
    return err[:, :n], err[:, n:]


@dataclass(frozen=True)
class ValidationReport:
    """Analytic against MuJoCo for one plant and operating point, and the plant's controllability.

    Matrices are continuous time (the discrete check keeps only its error). Poles are
    sorted by real part. ``nonlinear_*`` are the largest absolute
    differences over the run [m, rad], up to the end stop if the cart reaches
    it (``nonlinear_end_stop``; the analytic model has no stops), and
    ``nonlinear_duration`` is the time compared [s]. :attr:`agree` says whether the
    models agree, :attr:`controllable` whether the plant is controllable;
    :attr:`ok` is both.
    """

    plant: Plant
    about: str
    A_analytic: np.ndarray
    B_analytic: np.ndarray
    A_mujoco: np.ndarray
    B_mujoco: np.ndarray
    rel_error_A: np.ndarray
    rel_error_B: np.ndarray
    poles_analytic: np.ndarray
    poles_mujoco: np.ndarray
    controllability: Controllability
    timestep: float
    discrete_rel_error: float
    nonlinear_initial_angle: float
    nonlinear_duration: float
    nonlinear_timestep: float
    nonlinear_x: float
    nonlinear_theta: float
    tolerances: Tolerances
    nonlinear_end_stop: bool = False

    @property
    def max_rel_error(self) -> float:
        """Largest relative error over the continuous A and B."""
        return float(max(self.rel_error_A.max(), self.rel_error_B.max()))

    @property
    def floor(self) -> float:
        """The floor of :func:`relative_error`, as a fraction of the row's largest magnitude [-]."""
        return FLOOR

    @property
    def worst_entry(self) -> str:
        """Where :attr:`max_rel_error` is, e.g. ``"B[x_dot]"`` or ``"A[x_dot, theta]"``."""
        names = self.plant.state_names
        i, j = np.unravel_index(np.argmax(np.hstack([self.rel_error_A, self.rel_error_B])), (len(names), len(names) + 1))
        return f"B[{names[i]}]" if j == len(names) else f"A[{names[i]}, {names[j]}]"

    @property
    def cause(self) -> str | None:
        """A known cause of disagreement in this plant (Kt ≠ Ke), or None."""
        return motor_constant_note(self.plant)

    @property
    def friction_note(self) -> str | None:
        """What the linearisations leave out: the plant's dry friction, or None without it."""
        cart, pendulum = self.plant.coulomb_limits
        if not (cart or pendulum):
            return None
        return (f"dry friction (cart {cart:.4g} N, pendulum {pendulum:.4g} N·m) is in both nonlinear models and left "
                "out of both linearisations: it has no derivative at rest, where it sticks (MuJoCo is differenced "
                "with its friction loss disabled)")

    @property
    def controllable(self) -> bool:
        """The plant is controllable from u (PBH test of the analytic pair)."""
        return self.controllability.controllable

    @property
    def checks(self) -> dict[str, bool]:
        """Each comparison of the two models and whether it is within tolerance."""
        tol = self.tolerances
        return {
            "continuous A, B": self.max_rel_error <= tol.linear,
            "discrete Ad, Bd": self.discrete_rel_error <= tol.discrete,
            "nonlinear x": self.nonlinear_x <= tol.position,
            "nonlinear theta": self.nonlinear_theta <= tol.angle,
        }

    @property
    def agree(self) -> bool:
        """The analytic model and MuJoCo agree: every check holds (controllability is not one of them)."""
        return all(self.checks.values())

    @property
    def ok(self) -> bool:
        """The models agree and the plant is controllable (exit code 0 of ``invpend validate``)."""
        return self.agree and self.controllable

    def to_json(self) -> dict:
        """Plain JSON-ready data (complex numbers as ``[re, im]``)."""

        def cx(z):
            return [float(z.real), float(z.imag)]

        c = self.controllability
        return {
            "plant": self.plant.name,
            "plant_file": str(self.plant.path) if self.plant.path else None,
            "about": self.about,
            "state": list(self.plant.state_names),
            "input": self.plant.input_name,
            "A_analytic": self.A_analytic.tolist(),
            "B_analytic": self.B_analytic.tolist(),
            "A_mujoco": self.A_mujoco.tolist(),
            "B_mujoco": self.B_mujoco.tolist(),
            "rel_error_A": self.rel_error_A.tolist(),
            "rel_error_B": self.rel_error_B.tolist(),
            "rel_error_floor": self.floor,
            "max_rel_error": self.max_rel_error,
            "worst_entry": self.worst_entry,
            "cause": self.cause,
            "friction_note": self.friction_note,
            "poles_analytic": [cx(z) for z in self.poles_analytic],
            "poles_mujoco": [cx(z) for z in self.poles_mujoco],
            "discrete": {"timestep": self.timestep, "max_rel_error": self.discrete_rel_error},
            "nonlinear": {
                "initial_angle": self.nonlinear_initial_angle,
                "duration": self.nonlinear_duration,
                "timestep": self.nonlinear_timestep,
                "max_abs_error_x": self.nonlinear_x,
                "max_abs_error_theta": self.nonlinear_theta,
                "until_end_stop": self.nonlinear_end_stop,
            },
            "tolerances": vars(self.tolerances),
            "checks": self.checks,
            "agree": self.agree,
            "controllability": {"test": "PBH", "margin": c.margin, "pole": cx(c.pole), "states": list(c.states),
                                "tolerance": c.tolerance,
                                "uncontrollable": [{"pole": cx(z), "states": list(st)} for z, st in c.uncontrollable]},
            "controllable": self.controllable,
            "ok": self.ok,
        }


def compare_nonlinear(
    plant: Plant, x0, duration: float, timestep: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo and the integrated analytic model from ``x0`` with no input.

    Returns:
        ``t`` [s], MuJoCo states and analytic states at the same times.
    """
    t, X_mj = rollout(plant, x0, duration, timestep=timestep)
    sol = solve_ivp(
        lambda _t, s: dynamics(plant, s, 0.0), (0.0, t[-1]), np.asarray(x0, float),
        method=ode_method(plant, duration), t_eval=t, rtol=1e-11, atol=1e-12,
    )
    return t, X_mj, sol.y.T


def validate(
    plant: Plant,
    about: str = "upright",
    *,
    timestep: float = 1e-3,
    initial_angle: float = np.deg2rad(10.0),
    duration: float = 1.0,
    nonlinear_timestep: float = 1e-4,
    tolerances: Tolerances = Tolerances(),
) -> ValidationReport:
    """Compare the analytic model with MuJoCo and test controllability (see module docstring).

    Args:
        plant: the rig.
        about: operating point, "upright" or "hanging".
        timestep: physics step for the discrete comparison [s].
        initial_angle: nonlinear run starts this far from ``about`` [rad].
        duration: nonlinear run length [s], a whole number of ``nonlinear_timestep``.
        nonlinear_timestep: physics step of the nonlinear run [s].
        tolerances: what counts as agreement.
    """
    A, B = linearize(plant, about)
    Am, Bm = linearize_mujoco(plant, about)
    errA, errB = relative_error(A, B, Am, Bm)
    Ad, Bd = linearize_discrete(plant, timestep, about)
    Adm, Bdm = transition_mujoco(plant, timestep, about)
    errAd, errBd = relative_error(Ad, Bd, Adm, Bdm)

    x0 = operating_point(plant, about)
    x0[1] += initial_angle
    t, X_mj, X_an = compare_nonlinear(plant, x0, duration, nonlinear_timestep)
    stops = np.flatnonzero(np.abs(X_mj[:, 0]) >= plant.cart.travel / 2)  # MuJoCo's joint limit acts from here
    end = int(stops[0]) if len(stops) else len(t)
    diff = np.abs(X_mj[:end] - X_an[:end])
    return ValidationReport(
        plant=plant,
        about=about,
        A_analytic=A,
        B_analytic=B,
        A_mujoco=Am,
        B_mujoco=Bm,
        rel_error_A=errA,
        rel_error_B=errB,
        poles_analytic=np.sort_complex(np.linalg.eigvals(A)),
        poles_mujoco=np.sort_complex(np.linalg.eigvals(Am)),
        controllability=controllability(A, B, plant.state_names),
        timestep=timestep,
        discrete_rel_error=float(max(errAd.max(), errBd.max())),
        nonlinear_initial_angle=float(initial_angle),
        nonlinear_duration=float(t[end - 1]),
        nonlinear_end_stop=bool(len(stops)),
        nonlinear_timestep=float(nonlinear_timestep),
        nonlinear_x=float(diff[:, 0].max()),
        nonlinear_theta=float(diff[:, 1].max()),
        tolerances=tolerances,
    )
