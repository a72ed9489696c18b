"""Robust designs judged in MuJoCo across the plant's uncertainty set (the check of ``robust_balance``, ``robust_tracking``).

For each design of :data:`invpend.robust.METHODS`, designed once on the
nominal plant (:class:`invpend.recipes.Robust`, with integral action for
tracking), the scenario's run is repeated on ``samples`` plants drawn from
the plant's ``[uncertainty]`` table — seeded Latin hypercube, the points
``invpend sweep`` draws for those ranges and that seed — each with its own
noise seed, and on a ``stressed`` set if one is given. A sample *succeeds*
when the run completes (no fall, no end stop), its final |θ| is below
``theta_ok`` and, with ``tracking``, every stretch of the reference ends
within the tracking tolerance. Per design: the success rate with its 95 %
Wilson interval, the worst and median quadratic cost of the samples that
succeeded, ``J = Σ (eᵀ·Q·e + R·u²)·Ts`` with ``e = x − [r, 0, 0, 0]`` and the
design's own continuous weights (Q = diag(q[:4]), R = r), the peak input
over all samples, the median pendulum settling time, the nominal run's cost
against the nominal LQR's (what robustness costs on the plant the design
believed in), and the linear analysis (:func:`invpend.robust.analyse`: worst
spectral radius, a certificate for the whole set). A design that cannot be
made for this plant gets one row saying so (its reason is a finding).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from invpend.errors import InvpendError
from invpend.gains import RobustFeedback
from invpend.metrics import Row, figures
from invpend.params import Plant
from invpend.checks import TrackingSteps
from invpend.recipes import Robust, design_plant
from invpend.robust import METHODS, analyse, check_certificate, with_integrator
from invpend.sampling import samples_for
from invpend.sweep_stats import wilson
from invpend.uncertainty import dimensions, polytope

__all__ = ["Outcome", "RobustCampaign"]


@dataclass(frozen=True)
class Outcome:
    """One design across the uncertainty set.

    Attributes:
        method: the design (one of :data:`invpend.robust.METHODS`).
        why_not: why it could not be designed ("" when it was).
        K: its gain (u = −K·x), empty when not designed.
        balanced, samples: samples that balanced, of how many.
        interval: 95 % Wilson interval of the success rate.
        cost_worst, cost_median: over the samples that balanced [cost units: Q, R times s].
        cost_nominal: the nominal run's cost.
        u_peak: largest |u| applied in any sample [V, or the force command].
        settling_median: median pendulum settling time of the samples that balanced [s].
        vertex_radius, sample_radius: the largest closed-loop spectral radius of the linear models at the
            vertices, and at the sampled plants (:func:`invpend.robust.analyse`).
        certified: a common Lyapunov matrix proves the linear loop stable on the whole set (an LMI, checked
            without the solver): for guaranteed_cost its own P, for the others the one analyse finds.
        contraction: with that P, V(x⁺) ≤ c·V(x) at every vertex, this c (NaN when none was found).
        stopped, off_angle, untracked: the samples that did not succeed, by the first condition they miss: the
            run stopped early (a fall, the end stop), its final |θ| above ``theta_ok``, a stretch not tracked.
        gamma: the H∞ level the hinf design reached (< 1: stable on the norm-bounded set by small gain), else NaN.
    """

    method: str
    why_not: str = ""
    K: tuple[float, ...] = ()
    balanced: int = 0
    samples: int = 0
    interval: tuple[float, float] = (math.nan, math.nan)
    cost_worst: float = math.nan
    cost_median: float = math.nan
    cost_nominal: float = math.nan
    u_peak: float = math.nan
    settling_median: float = math.nan
    vertex_radius: float = math.nan
    sample_radius: float = math.nan
    certified: bool = False
    contraction: float = math.nan
    stopped: int = 0
    off_angle: int = 0
    untracked: int = 0
    gamma: float = math.nan

    @property
    def rate(self) -> float:
        return self.balanced / self.samples if self.samples else math.nan

    def misses(self) -> str:
        """The samples that did not succeed, by condition, as a clause ("" when none missed)."""
        parts = [f"{n} {what}" for n, what in ((self.stopped, "stopped early (a fall or the end stop)"),
                                                (self.off_angle, "end off upright"),
                                                (self.untracked, "do not track a step")) if n]
        return f"; of the {self.samples - self.balanced} missed, {', '.join(parts)}" if parts else ""


def _relative_cost(design: Outcome, lqr: Outcome) -> str:
    """A design's cost on the nominal plant against the LQR's, in words that say which way it goes."""
    ratio = design.cost_nominal / lqr.cost_nominal
    if ratio < 1:  # the LQR is optimal for its own model with the full state, not for these runs
        return (f"{ratio:.2f}× the LQR's cost, less: the LQR is optimal for its model with the full state, not for "
                "these runs on filtered, noisy measurements")
    return f"{ratio:.2f}× the LQR's cost"


def _left_out(plant: Plant, o: Outcome) -> str:
    """What a linear certificate leaves out that a design's runs met: the clamp its command reaches, or else
    the sensors, the estimator or the track."""
    limit = plant.input_limit
    return (f"here the ±{limit:g}{f' {plant.input_unit}'.rstrip()} clamp, which its command reaches (peak |u| "
            f"{o.u_peak:.3g})" if o.u_peak >= 0.999 * limit else "the sensors, the estimator or the track")


def _outside_certificate(plant: Plant, lqr: Outcome) -> str:
    """Why a gain certified for the linear loop still fails plants: what the certificate leaves out."""
    return (f" Both gains are certified for the linear loop on the whole set: the LQR's failures come from what a "
            f"linear certificate leaves out, {_left_out(plant, lqr)}.")


def _cost(trace, q, r) -> float:
    """``Σ (eᵀ·diag(q)·e + r·u²)·Ts`` with ``e = x − [r(t), 0, 0, 0]`` (the first four weights of q)."""
    e = trace.state[:, :4].copy()
    e[:, 0] -= trace.reference
    return float(((e**2 @ np.asarray(q[:4], float)) + r * trace.u_applied**2).sum() * trace.control_period)


@dataclass(frozen=True)
class RobustCampaign:
    """The check: every design on ``samples`` plants of the uncertainty set (see the module docstring).

    Attributes:
        methods: the designs compared, the nominal LQR first.
        q, r: continuous-time LQ weights of every design and of the cost.
        samples: plants drawn from the uncertainty set.
        seed: seed of the draw (sample i runs with noise seed ``seed + i``).
        theta_ok: a sample balances when its final |θ| is below this [rad].
        required: the success rate the robust designs must reach (guaranteed_cost is checked against it).
        stressed: the name of the plant file's stressed set (``[uncertainty_sets.NAME]``), run second; "" none.
        integral: design with integral action on the cart position (:class:`invpend.recipes.Robust`; q then
            has five weights).
        tracking: a sample succeeds only if it also passes these steady-state tracking rows.
    """

    methods: tuple[str, ...] = METHODS
    q: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    r: float = 1.0
    samples: int = 200
    seed: int = 2017
    theta_ok: float = 0.05
    required: float = 0.95
    stressed: str = ""
    integral: bool = False
    tracking: TrackingSteps | None = None

    def stressed_plant(self, plant: Plant) -> Plant | None:
        """The plant with its stressed set as its uncertainty, or None if its file has no such set."""
        if not self.stressed or self.stressed not in dict(plant.uncertainty_sets):
            return None
        from invpend.params import uncertainty_set

        return uncertainty_set(plant, self.stressed)

    def __call__(self, plant: Plant, runs) -> list[Row]:
        rows = self._rows(plant, runs[0].scenario, "")
        stressed = self.stressed_plant(plant)
        if stressed is not None:
            rows += self._rows(stressed, runs[0].scenario, "stressed set, ")
        return rows

    def _rows(self, plant: Plant, scenario, prefix: str) -> list[Row]:
        rows = []
        lqr = None
        for out in self.outcomes(plant, scenario):
            name = prefix + out.method
            if out.why_not:
                rows.append(Row.info(f"{name}: designed (1) or not (0)", 0.0))
                continue
            lqr = out if out.method == "lqr" else lqr
            rows.append(Row.bound(f"{name}: success_rate", out.rate, self.required, at_least=True)
                        if out.method == "guaranteed_cost" else Row.info(f"{name}: success_rate", out.rate))
            rows += [Row.info(f"{name}: success_rate, 95 % interval low", out.interval[0]),
                     Row.info(f"{name}: success_rate, 95 % interval high", out.interval[1]),
                     Row.info(f"{name}: worst cost of the samples that succeeded", out.cost_worst),
                     Row.info(f"{name}: median cost of the samples that succeeded", out.cost_median),
                     Row.info(f"{name}: largest |u| applied", out.u_peak),
                     Row.info(f"{name}: median pendulum settling time", out.settling_median, "s")]
            if lqr is not None and out.method != "lqr":
                rows.append(Row.info(f"{name}: nominal cost / the LQR's", out.cost_nominal / lqr.cost_nominal))
            rows += [Row.info(f"{name}: worst spectral radius of the linear loop, vertices", out.vertex_radius),
                     Row.info(f"{name}: worst spectral radius of the linear loop, sampled plants", out.sample_radius),
                     Row.info(f"{name}: stability certified on the whole set (1) or not (0)", float(out.certified))]
            if out.method == "guaranteed_cost":
                rows.append(Row.bound(f"{name}: certificate, worst V(x⁺)/V(x) over the vertices", out.contraction, 1.0))
            if out.method == "hinf":
                rows.append(Row.info(f"{name}: H∞ level γ (< 1: stable on the norm-bounded set)", out.gamma))
        return rows

    def findings(self, plant: Plant, runs) -> list[str]:
        """The campaign in sentences: each design on the plant's set (and the stressed one), and what they show."""
        out = self._findings(plant, runs[0].scenario, "On the plant's own set")
        stressed = self.stressed_plant(plant)
        if stressed is not None:
            changed = [f"{r.field} {r.low:g}..{r.high:g}" for r in dict(plant.uncertainty_sets)[self.stressed]]
            out += self._findings(stressed, runs[0].scenario,
                                  f"On the stressed set {self.stressed} (the plant's, with {', '.join(changed)})")
        elif self.stressed:
            out.append(f"No stressed set here: the plant file has no [uncertainty_sets.{self.stressed}]; "
                       "--uncertain FIELD=RANGE sets the plant's own set instead.")
        return out

    def _findings(self, plant: Plant, scenario, where: str) -> list[str]:
        outcomes = {o.method: o for o in self.outcomes(plant, scenario)}
        verb = "tracked the steps on" if self.tracking is not None else "balanced"
        out = []
        for o in outcomes.values():
            if o.why_not:
                out.append(f"{where}, {o.why_not}.")
                continue
            proof = "certified on the whole set" if o.certified else "no common Lyapunov matrix found"
            if o.certified and o.stopped:
                proof += f", which leaves out what these runs met: {_left_out(plant, o)}"
            elif o.certified and o.rate < self.required:
                proof += " (of stability: it says nothing of how close to upright or how fast to the step)"
            if math.isfinite(o.gamma):
                proof += f"; γ = {o.gamma:.3g}" + (" (< 1: small-gain stable on the norm-bounded set)" if o.gamma < 1
                                                   else " (≥ 1: no small-gain guarantee)")
            out.append(f"{where}, {o.method} {verb} {o.balanced} of {o.samples} plants ({100 * o.rate:.1f} %, 95 % "
                       f"interval {100 * o.interval[0]:.1f}–{100 * o.interval[1]:.1f} %){o.misses()}, peak |u| "
                       f"{o.u_peak:.3g}, "
                       + (f"median cost {o.cost_median:.3g}" if o.balanced else "no cost to give (none succeeded)")
                       + f"; linear loop: worst spectral radius {o.vertex_radius:.6f} "
                       f"at the vertices, {proof}.")
        lqr, gc = outcomes.get("lqr"), outcomes.get("guaranteed_cost")
        if lqr is None or gc is None or lqr.why_not or gc.why_not:
            return out
        apart = lqr.interval[1] < gc.interval[0]
        if apart and gc.rate >= self.required:
            how = "fails where the certified design holds" if lqr.rate < 0.8 else "falls short of the certified design"
            out.append(f"{where} the nominal LQR {how}: {100 * lqr.rate:.0f} % against {100 * gc.rate:.0f} %, "
                       f"95 % intervals apart; the certified gain asks for up to |u| = {gc.u_peak:.3g} (the LQR "
                       f"{lqr.u_peak:.3g}) and costs {_relative_cost(gc, lqr)} on the nominal plant."
                       + (_outside_certificate(plant, lqr) if lqr.certified else ""))
        elif lqr.rate < self.required:
            out.append(f"{where} no design reaches {100 * self.required:.0f} %: the nominal LQR succeeds on "
                       f"{100 * lqr.rate:.0f} % of the plants, the certified design on {100 * gc.rate:.0f} % "
                       "(which condition their samples miss is in each design's sentence above).")
        else:
            buys = ("a common Lyapunov matrix certifies the LQR on the whole set too, so robust design buys neither "
                    "a certificate nor more successes here, only its guaranteed contraction" if lqr.certified else
                    "so robust design buys a certificate by construction rather than more successes")
            out.append(f"{where} the nominal LQR already succeeds on {100 * lqr.rate:.0f} % of the plants: its own "
                       "margins (gain margin from ½ up, 60° of phase at the input, for the continuous LQR) cover "
                       f"this parametric uncertainty, {buys} (V = xᵀPx shrinks by at least {1 - gc.contraction:.2g} "
                       f"a step at every vertex); it costs {_relative_cost(gc, lqr)} on the nominal plant"
                       + ("." if gc.rate >= self.required else
                                                 f", and in the runs it succeeds on fewer plants than the LQR: "
                                                 f"{100 * gc.rate:.0f} %."))
        return out

    def outcomes(self, plant: Plant, scenario) -> list[Outcome]:
        """Each design's outcome (computed once per plant and scenario)."""
        return _outcomes(self, plant, plant.uncertainty_box, replace(scenario, checks=None, findings=None, report=None))


@dataclass(frozen=True)
class _Run:
    """A run as a check reads it (its trace)."""

    trace: object


@functools.lru_cache(maxsize=8)
def _outcomes(campaign: RobustCampaign, plant: Plant, box: tuple, scenario) -> list[Outcome]:
    from invpend import kernels

    if not plant.uncertainty:
        raise InvpendError(f"{plant.name}: {scenario.name} needs the plant's [uncertainty] table (or --uncertain)")
    kernels.preload()  # hundreds of runs: the compiled loop pays for its load
    draws = samples_for(dimensions(plant), campaign.samples, campaign.seed)
    return [_outcome(campaign, plant, scenario, method, draws) for method in campaign.methods]


def _outcome(campaign: RobustCampaign, plant: Plant, scenario, method: str, draws) -> Outcome:
    """One design: made on the nominal plant, run on each drawn plant, and analysed on the linear models."""
    from invpend.runner import simulate

    try:
        controller = Robust(method, campaign.q, campaign.r, campaign.integral)(
            plant, scenario.control_period, plant.input_limit)
    except InvpendError as exc:
        return Outcome(method, why_not=str(exc))
    gain = controller.gain
    sc = replace(scenario, controller=lambda *_, c=controller: c)  # designed once; each run resets it
    nominal, *_ = simulate(sc, plant)
    balanced, costs, settling, u_peak = 0, [], [], 0.0
    missed = {"stopped": 0, "off_angle": 0, "untracked": 0}
    for i, draw in enumerate(draws):
        trace, *_ = simulate(replace(sc, seed=campaign.seed + i), plant.with_values(draw.values), design_plant=plant)
        values = figures(trace)
        u_peak = max(u_peak, values["u_peak_applied"])
        tracked = campaign.tracking is None or all(row.passed for row in campaign.tracking(plant, [_Run(trace)]))
        if not trace.completed:
            missed["stopped"] += 1
        elif not values["final_theta"] < campaign.theta_ok:
            missed["off_angle"] += 1
        elif not tracked:
            missed["untracked"] += 1
        else:
            balanced += 1
            costs.append(_cost(trace, campaign.q, campaign.r))
            if math.isfinite(values["pendulum_settling_time"]):
                settling.append(values["pendulum_settling_time"])
    # the same draws, on the model the design believes in (four states: a winding's inductance neglected)
    poly = polytope(design_plant(plant), sc.control_period, samples=campaign.samples, seed=campaign.seed)
    K = np.atleast_2d(gain.K)
    if campaign.integral:  # the loop with its integrator: K_a = [K, −ki] on [x; ξ]
        poly = with_integrator(poly, gain.C, sc.control_period)
        K = np.hstack([K, -np.atleast_2d(gain.ki)])
    linear = analyse(K, poly)
    certified, contraction = linear.certificate is not None, linear.contraction
    if method == "guaranteed_cost":  # its own P is the certificate
        cert = check_certificate(gain.P, K, [(v.F, v.G) for v in poly.vertices])
        certified, contraction = cert.certified, float(cert.contraction.max())
    return Outcome(
        method, K=tuple(np.ravel(gain.K)), balanced=balanced, samples=len(draws),
        interval=wilson(balanced, len(draws)), cost_worst=max(costs, default=math.nan),
        cost_median=float(np.median(costs)) if costs else math.nan, cost_nominal=_cost(nominal, campaign.q, campaign.r),
        u_peak=u_peak, settling_median=float(np.median(settling)) if settling else math.nan,
        vertex_radius=linear.vertex_radius, sample_radius=linear.sample_radius, certified=certified,
        contraction=contraction, **missed, gamma=_gamma(gain))


def _gamma(gain) -> float:
    """The H∞ level of a hinf design's gain, NaN for the others (and for an integral design, which keeps none)."""
    return gain.gamma if isinstance(gain, RobustFeedback) and gain.gamma is not None else math.nan
