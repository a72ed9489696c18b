"""Holding the analytic model against MuJoCo: linear, discrete and nonlinear.

:func:`validate` returns a :class:`ValidationReport` with

- the continuous ``A, B`` of :func:`invpend.model.linearize` and of
  :func:`invpend.linearize.linearize_mujoco`, their entry-by-entry
  relative error, open-loop poles from both and the controllability rank;
- the discrete pair of one physics step (``mjd_transitionFD``) against the
  analytic model stepped the way MuJoCo's implicitfast integrator steps;
- the nonlinear models from the same initial state: MuJoCo against
  ``dynamics`` integrated by ``scipy.integrate.solve_ivp`` at tight
  tolerance, as the largest difference in x and θ.

Relative error of an entry: ``|a − b|`` divided by the largest magnitude in
its row of ``[A | B]`` (of either model). Scaling by the row, not by the
entry, keeps structural zeros (where finite differences leave ~1e-12)
from reading as 100 % errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from invpend.linearize import linearize_mujoco, transition_mujoco
from invpend.model import dynamics, linearize, linearize_discrete, operating_point
from invpend.params import Plant
from invpend.sim import rollout

__all__ = ["Tolerances", "ValidationReport", "row_relative_error", "validate"]


@dataclass(frozen=True)
class Tolerances:
    """When the two models are said to agree.

    Attributes:
        linear: largest relative error of continuous A, B [-].
        discrete: largest relative error of the one-step Ad, Bd [-].
        angle: largest nonlinear difference in θ [rad].
        position: largest nonlinear difference in x [m].
    """

    linear: float = 1e-6
    discrete: float = 1e-6
    angle: float = 1e-3
    position: float = 1e-3


@dataclass(frozen=True)
class ValidationReport:
    """Analytic against MuJoCo for one plant and operating point.

    Matrices are continuous time unless named ``*_discrete``. Poles are
    sorted by real part. ``nonlinear_*`` are the largest absolute
    differences over the run [m, rad].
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
    ctrb_rank: int
    timestep: float
    discrete_rel_error: float
    nonlinear_initial_angle: float
    nonlinear_duration: float
    nonlinear_timestep: float
    nonlinear_x: float
    nonlinear_theta: float
    tolerances: Tolerances

    @property
    def max_rel_error(self) -> float:
        """Largest relative error over the continuous A and B."""
        return float(max(self.rel_error_A.max(), self.rel_error_B.max()))

    @property
    def controllable(self) -> bool:
        """Full rank controllability matrix of the analytic pair."""
        return self.ctrb_rank == self.A_analytic.shape[0]

    @property
    def checks(self) -> dict[str, bool]:
        """Each comparison and whether it is within tolerance."""
        tol = self.tolerances
        return {
            "continuous A, B": self.max_rel_error <= tol.linear,
            "discrete Ad, Bd": self.discrete_rel_error <= tol.discrete,
            "nonlinear x": self.nonlinear_x <= tol.position,
            "nonlinear theta": self.nonlinear_theta <= tol.angle,
            "controllable": self.controllable,
        }

    @property
    def agree(self) -> bool:
        """True when every check holds."""
        return all(self.checks.values())

    def to_json(self) -> dict:
        """Plain JSON-ready data (complex poles as ``[re, im]``)."""

        def poles(p):
            return [[float(z.real), float(z.imag)] for z in p]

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
            "max_rel_error": self.max_rel_error,
            "poles_analytic": poles(self.poles_analytic),
            "poles_mujoco": poles(self.poles_mujoco),
            "ctrb_rank": self.ctrb_rank,
            "controllable": self.controllable,
            "discrete": {"timestep": self.timestep, "max_rel_error": self.discrete_rel_error},
            "nonlinear": {
                "initial_angle": self.nonlinear_initial_angle,
                "duration": self.nonlinear_duration,
                "timestep": self.nonlinear_timestep,
                "max_abs_error_x": self.nonlinear_x,
                "max_abs_error_theta": self.nonlinear_theta,
            },
            "checks": self.checks,
            "agree": self.agree,
        }


def row_relative_error(A_ref, B_ref, A, B) -> tuple[np.ndarray, np.ndarray]:
    """Entry-wise ``|ref − other|`` over the largest magnitude in its row of ``[A | B]``."""
    ref, other = np.hstack([A_ref, B_ref]), np.hstack([A, B])
    scale = np.maximum(np.abs(ref).max(axis=1), np.abs(other).max(axis=1))[:, None]
    err = np.abs(ref - other) / np.where(scale > 0, scale, 1.0)
    n = A_ref.shape[1]
    return err[:, :n], err[:, n:]


def _ctrb_rank(A, B) -> int:
    import control  # imported here: it takes about a second (matplotlib)

    return int(np.linalg.matrix_rank(control.ctrb(A, B)))


def compare_nonlinear(
    plant: Plant, x0, duration: float, timestep: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo and the integrated analytic model from ``x0`` with no input.

    Returns:
        ``t`` [s], MuJoCo states and analytic states at the same times.
    """
    t, X_mj = rollout(plant, x0, duration, timestep=timestep)
    # The motor current (inductance) is a fast, stiff state: use an implicit method.
    method = "Radau" if plant.has_current_state else "DOP853"
    sol = solve_ivp(
        lambda _t, s: dynamics(plant, s, 0.0), (0.0, t[-1]), np.asarray(x0, float),
        method=method, t_eval=t, rtol=1e-11, atol=1e-12,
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
    """Compare the analytic model with MuJoCo (see module docstring).

    Args:
        plant: the rig.
        about: operating point, "upright" or "hanging".
        timestep: physics step for the discrete comparison [s].
        initial_angle: nonlinear run starts this far from ``about`` [rad].
        duration: nonlinear run length [s].
        nonlinear_timestep: physics step of the nonlinear run [s].
        tolerances: what counts as agreement.
    """
    A, B = linearize(plant, about)
    Am, Bm = linearize_mujoco(plant, about)
    errA, errB = row_relative_error(A, B, Am, Bm)
    Ad, Bd = linearize_discrete(plant, timestep, about)
    Adm, Bdm = transition_mujoco(plant, timestep, about)
    errAd, errBd = row_relative_error(Ad, Bd, Adm, Bdm)

    x0 = operating_point(plant, about)
    x0[1] += initial_angle
    _, X_mj, X_an = compare_nonlinear(plant, x0, duration, nonlinear_timestep)
    diff = np.abs(X_mj - X_an)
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
        ctrb_rank=_ctrb_rank(A, B),
        timestep=timestep,
        discrete_rel_error=float(max(errAd.max(), errBd.max())),
        nonlinear_initial_angle=float(initial_angle),
        nonlinear_duration=float(duration),
        nonlinear_timestep=float(nonlinear_timestep),
        nonlinear_x=float(diff[:, 0].max()),
        nonlinear_theta=float(diff[:, 1].max()),
        tolerances=tolerances,
    )
