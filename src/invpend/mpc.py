"""Linear model-predictive control inside the input and track limits, as a sparse QP solved by OSQP.

At every MPC sample (every ``period`` seconds, a whole number of control
periods; the input is held in between by the 1 kHz loop) the controller
solves, from the state estimate x̂ and the cart reference r,

    min  Σ_{k<N} (x_k − x_r)ᵀQ(x_k − x_r) + R·u_k² + S·(u_k − u_{k−1})²
         + (x_N − x_r)ᵀ P (x_N − x_r) + Σ_k (ρ·s_k² + ρ₁·s_k)
    s.t. x_0 = x̂,  x_{k+1} = F·x_k + G·u_k,  |u_k| ≤ u_max  (hard),
         |x_k| ≤ x_max + s_k,  |θ_k| ≤ θ_max + σ_k,  s_k, σ_k ≥ 0  (soft),

with x_r = [r, 0, 0, 0], u_{−1} the input applied now, (F, G) MuJoCo's own
one-step map of the analytic model (:func:`invpend.model.linearize_discrete`)
composed over the MPC period with the input held, and P the discrete LQR's
Riccati solution for (F, G, Q, R) (``control.dlqr``), whose gain is also the
fallback. The QP is kept in OSQP's sparse form — states, inputs and slacks
all decision variables, the dynamics as equality rows — and only its vectors
change between samples (``update(q=, l=, u=)``). Each solve is warm-started
from the previous solution shifted one step (the last input from the LQR
gain). OSQP's status is checked every sample: anything but "solved" applies
the LQR gain with the clamp instead, and the switch is reported as a mode
change (an event in the trace and the recording).

The slack penalty ρ₁ (linear) is larger than any multiplier the hard problem
would need near the limits, so a feasible plan keeps the slacks at zero
(an exact penalty): the state limits are soft only so that a state the
limits cannot hold any more still gives a solvable QP.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from invpend.errors import InvpendError
from invpend.interfaces import Controller
from invpend.params import Plant

__all__ = ["MPC", "MPCChecks", "MPCControl", "MPCDesign", "mpc_design", "qp_matrices"]


@dataclass(frozen=True)
class MPCDesign:
    """A linear MPC: model, weights, horizon and limits (see the module docstring for the problem).

    Attributes:
        F, G: the model over one MPC period (4×4, 4×1).
        Q, R, S: state, input and input-rate weights.
        P, K: the discrete LQR's Riccati solution (terminal cost) and gain (u = −K·(x − x_r), the fallback).
        horizon: N, MPC periods.
        period: the MPC period [s].
        u_max: the hard input limit [V].
        x_max: the soft cart limit [m]; theta_max: the soft angle limit [rad] or None.
        slack_weight: ρ (quadratic) and ρ₁ = ``slack_weight`` · 10 (linear, per unit of slack).
    """

    F: np.ndarray
    G: np.ndarray
    Q: np.ndarray
    R: float
    S: float
    P: np.ndarray
    K: np.ndarray
    horizon: int
    period: float
    u_max: float
    x_max: float
    theta_max: float | None
    slack_weight: float = 1e4
    u_unit: str = "V"  # "" for a force drive's command


def mpc_design(plant: Plant, period: float, *, horizon: int, Q, R: float, S: float = 0.0, u_max: float,
               x_max: float, theta_max: float | None = None, timestep: float = 1e-3,
               slack_weight: float = 1e4) -> MPCDesign:
    """The MPC of ``plant`` (its four-state design model) at ``period`` [s], a multiple of ``timestep``."""
    import control

    from invpend.design import solving
    from invpend.model import linearize_discrete
    from invpend.recipes import design_plant

    steps = round(period / timestep)
    if steps < 1 or not np.isclose(steps * timestep, period):
        raise InvpendError(f"MPC period {period:g} s is not a whole number of {timestep:g} s steps")
    if horizon < 1:
        raise InvpendError(f"MPC horizon must be >= 1 period, got {horizon}")
    Ad, Bd = linearize_discrete(design_plant(plant), timestep)
    F, G = np.eye(4), np.zeros((4, 1))
    for _ in range(steps):  # the input held over the period
        F, G = Ad @ F, Ad @ G + Bd.reshape(4, 1)
    Q = np.atleast_2d(np.asarray(Q, float))
    with solving("MPC terminal cost (dlqr)"):
        K, P, _ = control.dlqr(F, G, Q, np.atleast_2d(R))
    return MPCDesign(F, G, Q, float(R), float(S), np.asarray(P), np.asarray(K).ravel(), horizon, period,
                     float(u_max), float(x_max), theta_max, slack_weight, plant.input_unit)


def qp_matrices(d: MPCDesign):
    """OSQP's ``(P, A, l, u)`` for the design, with the rows that change per solve at fixed places.

    Variables z = [x_0 … x_N, u_0 … u_{N−1}, s_0 … s_N (cart), σ_0 … σ_N (angle, if limited)].
    Rows: x_0 = x̂ (the first 4), the dynamics, |u_k| ≤ u_max, the soft limits as one-sided rows,
    the slacks ≥ 0. The linear cost q (which holds x_r and u_{−1}) is built per solve by :func:`_linear_cost`.
    """
    n, N = 4, d.horizon
    nx, nu = n * (N + 1), N
    soft = [(0, d.x_max)] + ([(1, d.theta_max)] if d.theta_max is not None else [])
    ns = len(soft) * (N + 1)
    # Cost: ½ zᵀ P z; each term's weight doubled for OSQP's ½.
    Qs = [d.Q] * N + [d.P]
    rate = d.S * (2 * np.eye(N) - np.eye(N, k=1) - np.eye(N, k=-1))
    rate[-1, -1] = d.S  # the last input's rate term is with the one before it only
    cost = sp.block_diag([sp.block_diag(Qs), d.R * np.eye(N) + rate, d.slack_weight * np.eye(ns)], format="csc")
    # Constraints.
    dynamics = sp.kron(sp.eye(N + 1), -np.eye(n)) + sp.kron(sp.eye(N + 1, k=-1), d.F)
    inputs = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), d.G)
    rows = [sp.hstack([dynamics, inputs, sp.csc_matrix((nx, ns))])]
    low, high = [np.zeros(nx)], [np.zeros(nx)]  # the first n rows become −x̂ per solve
    rows.append(sp.hstack([sp.csc_matrix((N, nx)), sp.eye(N), sp.csc_matrix((N, ns))]))
    low.append(np.full(N, -d.u_max))
    high.append(np.full(N, d.u_max))
    for j, (index, limit) in enumerate(soft):
        pick = sp.kron(sp.eye(N + 1), np.eye(1, n, index))
        slack = sp.eye(N + 1, ns, k=j * (N + 1))  # this limit's slacks among all of them
        rows.append(sp.hstack([pick, sp.csc_matrix((N + 1, nu)), -slack]))  # x − s ≤ limit
        low.append(np.full(N + 1, -np.inf))
        high.append(np.full(N + 1, limit))
        rows.append(sp.hstack([pick, sp.csc_matrix((N + 1, nu)), slack]))  # x + s ≥ −limit
        low.append(np.full(N + 1, -limit))
        high.append(np.full(N + 1, np.inf))
    rows.append(sp.hstack([sp.csc_matrix((ns, nx + nu)), sp.eye(ns)]))
    low.append(np.zeros(ns))
    high.append(np.full(ns, np.inf))
    return 2 * cost, sp.vstack(rows, format="csc"), np.concatenate(low), np.concatenate(high)


def _linear_cost(d: MPCDesign, r: float, u_prev: float, ns: int) -> np.ndarray:
    """q for reference r [m] and the input applied now u_prev [V] (OSQP's ½-scaled form)."""
    N = d.horizon
    xr = np.array([r, 0.0, 0.0, 0.0])
    qx = np.concatenate([-2 * d.Q @ xr] * N + [-2 * d.P @ xr])
    qu = np.zeros(N)
    qu[0] = -2 * d.S * u_prev
    return np.concatenate([qx, qu, np.full(ns, 10 * d.slack_weight)])


class MPCControl(Controller):
    """The MPC as the loop's controller: a QP every MPC period, the input held in between.

    Args:
        design: an :class:`MPCDesign`.
        control_period: the loop's period [s]; the MPC period is a whole number of them.
        limit: the loop's clamp [V] (the fallback is clamped to it).
        eps: OSQP's absolute and relative tolerances.

    After a run: ``solve_times`` [s] per QP, ``fallbacks`` the samples that used the LQR instead,
    ``slack_peak`` the largest slack of any accepted plan [m or rad].
    """

    def __init__(self, design: MPCDesign, control_period: float, limit: float, *, eps: float = 1e-5, **settings):
        import osqp

        self.design, self.limit = design, limit
        self._control_period = control_period
        self.every = round(design.period / control_period)
        if self.every < 1 or not np.isclose(self.every * control_period, design.period):
            raise InvpendError(f"MPC period {design.period:g} s is not a whole number of "
                               f"{control_period:g} s control periods")
        self._P, self._A, self._l, self._u = qp_matrices(design)
        self._ns = self._P.shape[0] - 4 * (design.horizon + 1) - design.horizon
        self._solver = osqp.OSQP()
        self._solver.setup(self._P, self._linear(0.0, 0.0), self._A, self._l, self._u, eps_abs=eps, eps_rel=eps,
                           **{"warm_starting": True, "polishing": True, "verbose": False, "max_iter": 4000, **settings})
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self.reset()

    def _linear(self, r: float, u_prev: float) -> np.ndarray:
        return _linear_cost(self.design, r, u_prev, self._ns)

    def reset(self) -> None:
        self.k, self.u, self.mode, self._z = 0, 0.0, "mpc", None
        self.solve_times, self.fallbacks, self.slack_peak = [], [], 0.0
        self._switches: list[tuple[float, str, str]] = []

    def plan(self, x, r: float, u_prev: float, *, warm: bool = True) -> tuple[np.ndarray | None, str]:
        """The optimal plan z from state x (4) and reference r, or (None, status) when OSQP did not solve it."""
        l, u = self._l.copy(), self._u.copy()
        l[:4] = u[:4] = -np.asarray(x, float)[:4]
        self._solver.update(q=self._linear(r, u_prev), l=l, u=u)
        if warm and self._z is not None:
            self._solver.warm_start(x=self._shifted(self._z))
        start = time.perf_counter()
        result = self._solver.solve(raise_error=False)  # a failed solve is a status here, not an exception
        self.solve_times.append(time.perf_counter() - start)
        status = result.info.status
        if result.info.status_val != self._solved:
            return None, status
        return result.x, status

    def _shifted(self, z: np.ndarray) -> np.ndarray:
        """The previous plan one MPC period on: states and inputs moved up, the last input from the LQR."""
        d, n, N = self.design, 4, self.design.horizon
        x, u, s = z[: n * (N + 1)].reshape(N + 1, n), z[n * (N + 1): n * (N + 1) + N], z[n * (N + 1) + N:]
        last = float(-d.K @ x[-1])
        x_next = np.vstack([x[1:], d.F @ x[-1] + d.G.ravel() * last])
        return np.concatenate([x_next.ravel(), np.append(u[1:], last), s])

    def step(self, t: float, x, r: float) -> float:
        if self.k % self.every == 0:
            z, status = self.plan(x, r, self.u)
            d, n, N = self.design, 4, self.design.horizon
            if z is None:
                self._switch(t, "lqr fallback", status)
                self.fallbacks.append(t)
                error = np.asarray(x, float)[:4] - np.array([r, 0.0, 0.0, 0.0])
                self.u = float(np.clip(-d.K @ error, -self.limit, self.limit))
                self._z = None
            else:
                self._switch(t, "mpc", status)
                self._z = z
                self.u = float(np.clip(z[n * (N + 1)], -self.limit, self.limit))
                if self._ns:
                    self.slack_peak = max(self.slack_peak, float(np.max(z[n * (N + 1) + N:])))
        self.k += 1
        return self.u

    def _switch(self, t: float, mode: str, status: str) -> None:
        if mode != self.mode:
            self._switches.append((t, self.mode, mode if mode == "mpc" else f"{mode} (OSQP: {status})"))
            self.mode = mode

    def sample_period(self) -> float:
        return self._control_period  # a QP every `every` samples

    def mode_switches(self) -> list[tuple[float, str, str]]:
        return list(self._switches)

    def describe(self) -> list[str]:
        d = self.design
        limits = f"|u| ≤ {d.u_max:g}{' ' + d.u_unit if d.u_unit else ''} hard, |x| ≤ {d.x_max:g} m soft" + (
            f", |θ| ≤ {d.theta_max:g} rad soft" if d.theta_max is not None else "")
        return [f"MPC (OSQP, sparse QP): horizon {d.horizon} × {d.period * 1e3:g} ms = {d.horizon * d.period:g} s, "
                f"{limits}; Q = diag({', '.join(f'{q:g}' for q in np.diag(d.Q))}), R = {d.R:g}, S = {d.S:g}; "
                "terminal cost: the dlqr's P",
                f"fallback (OSQP not solved): LQR K = [{', '.join(f'{k:.5g}' for k in d.K)}] with the clamp"]


@dataclass(frozen=True)
class MPC:
    """The MPC as a scenario's controller recipe: ``MPC(...)(plant, dt, limit)`` -> :class:`MPCControl`.

    Attributes:
        horizon: N, MPC periods; period: the MPC period [s] (a multiple of the control period).
        q, r, s: Q = diag(q), R = r, S = s (input rate).
        track_fraction: the soft cart limit as a fraction of half the travel (0.85: 15 % kept clear).
        theta_max: the soft angle limit [rad] (keeps the plan where the linear model holds), or None.
        eps: OSQP's tolerances; slack_weight: ρ (see :class:`MPCDesign`).

    The defaults were chosen on ``mpc_step`` and ``mpc_tracking`` (``benchmarks/bench_mpc.py``): a 0.9 s
    horizon as 10 periods of 90 ms solves with a 99th percentile under 0.5 ms and completes both; 30 × 30 ms
    completes them too at about four times the solve time; 15 × 60 ms loses the 0.55 m step. A heavier slack
    weight or a tighter tolerance made OSQP need hundreds of iterations (up to its limit, i.e. fallbacks) on
    the samples where the limits become active.
    """

    horizon: int = 10
    period: float = 0.09
    q: tuple[float, ...] = (30.0, 10.0, 1.0, 0.1)
    r: float = 0.05
    s: float = 0.0
    track_fraction: float = 0.85
    theta_max: float | None = 0.3
    eps: float = 1e-3
    slack_weight: float = 100.0

    def __call__(self, plant: Plant, dt: float, limit: float) -> MPCControl:
        design = mpc_design(plant, self.period, horizon=self.horizon, Q=np.diag(self.q), R=self.r, S=self.s,
                            u_max=limit, x_max=self.track_fraction * plant.cart.travel / 2,
                            theta_max=self.theta_max, timestep=dt, slack_weight=self.slack_weight)
        return MPCControl(design, dt, limit, eps=self.eps, polishing=False)


@dataclass(frozen=True)
class MPCChecks:
    """What an MPC run shows beside the spec, for every variant: the peak voltage, the closest approach to
    the end stops, the solve times and the fallbacks.

    Attributes:
        clear: the fraction of half the travel the cart must stay inside (0.9: out of the last 10 %).
    """

    clear: float = 0.9

    def __call__(self, plant: Plant, runs) -> list:
        from invpend.metrics import Row

        half, rows = plant.cart.travel / 2, []
        for run in runs:
            tr, tag = run.trace, f"{run.label}: " if run.label else ""
            rows += [Row.info(f"{tag}peak |u| applied", np.abs(tr.u_applied).max(), "V"),
                     Row.info(f"{tag}closest approach to an end stop", half - np.abs(tr.state[:, 0]).max(), "m")]
            if not run.informative:
                rows.append(Row.bound(f"{tag}largest |x| / (travel/2)", np.abs(tr.state[:, 0]).max() / half,
                                      self.clear))
            controller = run.controller
            if isinstance(controller, MPCControl) and controller.solve_times:
                times = np.array(controller.solve_times) * 1e3
                rows += [Row.info(f"{tag}QP solve time, median", np.median(times), "ms"),
                         Row.info(f"{tag}QP solve time, 99th percentile", np.percentile(times, 99), "ms"),
                         Row.info(f"{tag}QP solve time, worst", times.max(), "ms"),
                         Row.info(f"{tag}QPs solved", len(times), ""),
                         Row.info(f"{tag}fallbacks to the LQR", len(controller.fallbacks), ""),
                         Row.info(f"{tag}largest slack of a plan", controller.slack_peak, "")]
        return rows
