"""Scenario-specific checks: rows computed from a scenario's runs.

Each check is a small frozen dataclass called as ``check(plant, runs) ->
rows`` (see :class:`invpend.scenario.Scenario`), so scenarios stay plain
data. Rows come from :meth:`invpend.metrics.Row.bound` (judged) and
:meth:`invpend.metrics.Row.info` (shown).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import solve_ivp

from invpend.controllers import Switching
from invpend.metrics import Row, apart, ratio, recovery, rms
from invpend.model import dynamics, linearize, ode_method, operating_point, wrap
from invpend.params import Plant
from invpend.runner import simulate
from invpend.model import pendulum_energy

__all__ = ["EstimatorComparison", "EstimationError", "OpenLoopChecks", "Recovery", "TrackingSteps", "run_named"]


def run_named(runs, label: str):
    """The run with this label."""
    for r in runs:
        if r.label == label:
            return r
    raise KeyError(label)


def _integrated(fun, t: np.ndarray, x0: np.ndarray, method: str) -> np.ndarray:
    """``solve_ivp`` of ``fun`` from ``x0`` at the times ``t``; NaN where it fails (a model too stiff for it to
    integrate: a drive's back-EMF damping many orders above the mechanics)."""
    try:
        with np.errstate(all="ignore"):
            sol = solve_ivp(fun, (0, t[-1]), x0, t_eval=t, method=method, rtol=1e-10, atol=1e-12)
    except (ValueError, np.linalg.LinAlgError):
        sol = None
    if sol is None or not sol.success or sol.y.shape[1] != len(t):
        return np.full((len(t), len(x0)), math.nan)
    return sol.y.T


@dataclass(frozen=True)
class OpenLoopChecks:
    """Seed 000, Fig. 7: directions of the open-loop response, and the models against MuJoCo.

    Attributes:
        window: how long the comparison runs [s].
        theta_sign: the sign the pendulum's change must have, over the window or until it reaches the
            horizontal (:meth:`fall_end`).
        x_sign: the sign the cart's displacement must have, over the same time.
        tolerance: largest nonlinear-model difference from MuJoCo [m, rad].
    """

    window: float = 0.5
    theta_sign: int = -1
    x_sign: int = 1
    tolerance: float = 1e-3

    def models(self, plant: Plant, run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """MuJoCo, nonlinear and linear analytic states at the trace's times within the window."""
        tr = run.trace
        keep = tr.t <= self.window + 1e-12
        t, physics = tr.t[keep], tr.state[keep]
        u = run.controller.u
        x0 = physics[0]
        method = ode_method(plant, float(t[-1]))  # implicit where the motor makes the model stiff
        A, B = linearize(plant, "upright")
        op = operating_point(plant, "upright")
        nonlinear = _integrated(lambda _t, s: dynamics(plant, s, u), t, x0, method)
        linear = _integrated(lambda _t, s: A @ (s - op) + B[:, 0] * u, t, x0, method)
        return physics, nonlinear, linear

    def long_enough(self, run) -> bool:
        """Whether the run lasted the whole window (otherwise nothing here is measurable)."""
        return run.trace.t[-1] >= self.window - 1e-9

    def fall_end(self, tr) -> int:
        """The sample the directions are read at: the window's end, or where the pendulum first reaches the
        horizontal (|θ| = π/2 from upright) if that comes sooner. A fast rig's pendulum has swung past hanging
        by 0.5 s, and its cart is then pulled back the other way: the fall's directions are over by then."""
        level = self._level(tr)
        return int(np.flatnonzero(tr.t <= self.window + 1e-12)[-1]) if level is None else level

    def _level(self, tr) -> int | None:
        """The first sample within the window where the pendulum is at the horizontal, from one above it."""
        inside = np.flatnonzero(tr.t <= self.window + 1e-12)
        level = np.flatnonzero(np.abs(wrap(tr.state[inside, 1])) >= math.pi / 2)
        return int(level[0]) if len(level) and abs(wrap(tr.state[0, 1])) < math.pi / 2 else None

    def measurable(self, run) -> bool:
        """The run lasted the window, or stopped (at an end stop) after its pendulum reached the horizontal:
        the directions are then read there, and the models compared over the run."""
        return self.long_enough(run) or self._level(run.trace) is not None

    def _when(self, tr, k: int) -> str:
        if tr.t[k] < self.window - 1e-9:
            return f"{tr.t[k]:.3g} s, when the pendulum reaches the horizontal"
        return f"{self.window:g} s"

    def findings(self, plant: Plant, runs) -> list[str]:
        """The directions and the model agreement in two sentences."""
        tr = runs[0].trace
        if not self.measurable(runs[0]):
            out = (f"The run ({tr.t[-1]:g} s{f', {tr.stop_reason}' if tr.stop_reason else ''}) is shorter than the "
                   f"{self.window:g} s the checks need: they are not measured")
            if len(tr) < 2:
                return [out + "."]
            return [out + f"; over the {tr.t[-1]:g} s it ran, " + self._directions(tr.state[-1] - tr.state[0])]
        physics, nonlinear, linear = self.models(plant, runs[0])
        k = self.fall_end(tr)
        span = "" if self.long_enough(runs[0]) else \
            f" over the {tr.t[-1]:.3g} s it ran" + (f" ({tr.stop_reason})" if tr.stop_reason else "")
        failed = "could not be integrated on this rig (solve_ivp failed: too stiff), so it is not compared"
        near = (f"stays within {abs(nonlinear[:, 1] - physics[:, 1]).max():.1e} rad of MuJoCo"
                if np.isfinite(nonlinear).all() else failed)
        drift = (f"drifts {abs(linear[:, 1] - physics[:, 1]).max():.1e} rad away as the angle grows"
                 if np.isfinite(linear).all() else failed)
        return [f"By {self._when(tr, k)}, " + self._directions(physics[k] - physics[0]),
                f"The nonlinear model {near}{span}; the linear one {drift}."]

    def _directions(self, change) -> str:
        """The pendulum's and the cart's change (``change``: the state's end minus its start), against seed 000."""
        dth, dx = change[1], change[0]
        side = "to the left" if dth < 0 else "on, the way it leant"
        as_seed = dth * self.theta_sign > 0 and dx * self.x_sign > 0
        return (f"the pendulum has fallen {side} (θ {dth:+.3f} rad) and the cart has moved "
                f"{'right' if dx > 0 else 'left'} ({dx:+.4f} m), {'as' if as_seed else 'not as'} seed 000 reports.")

    def __call__(self, plant: Plant, runs) -> list[Row]:
        w = f"{self.window:g} s"
        if self.measurable(runs[0]):
            physics, nonlinear, linear = self.models(plant, runs[0])
            k = self.fall_end(runs[0].trace)
        else:  # every row NaN: not measurable
            physics = nonlinear = linear = np.full((2, 2), math.nan)
            k = -1
        dth = physics[k, 1] - physics[0, 1]
        dx = physics[k, 0] - physics[0, 0]
        fall = "left (θ decreases)" if self.theta_sign < 0 else "on (θ keeps growing)"
        cart = "right" if self.x_sign > 0 else "left"
        by = f"by {w} or the horizontal"
        return [
            Row.bound(f"pendulum falls {fall}: θ − θ(0) {by}", dth, 0.0, "rad", at_least=self.theta_sign > 0),
            Row.bound(f"cart moves {cart}: x − x(0) {by}", dx, 0.0, "m", at_least=self.x_sign > 0),
            Row.bound(f"nonlinear model vs MuJoCo: max |Δθ| over {w}", np.abs(nonlinear[:, 1] - physics[:, 1]).max(),
                      self.tolerance, "rad"),
            Row.bound(f"nonlinear model vs MuJoCo: max |Δx| over {w}", np.abs(nonlinear[:, 0] - physics[:, 0]).max(),
                      self.tolerance, "m"),
            Row.info(f"linear model vs MuJoCo: max |Δθ| over {w}", np.abs(linear[:, 1] - physics[:, 1]).max(), "rad"),
            Row.info(f"linear model vs MuJoCo: max |Δx| over {w}", np.abs(linear[:, 0] - physics[:, 0]).max(), "m"),
        ]


def _estimation_errors(run, after: float) -> np.ndarray:
    """RMS of estimate − true for x, θ, ẋ, θ̇ after ``after`` seconds."""
    tr = run.trace
    keep = tr.t >= after
    err = tr.estimate[keep, :4] - tr.state[keep, :4]
    return np.array([rms(err[:, j]) for j in range(4)])


_STATE = (("x", "m"), ("θ", "rad"), ("dx/dt", "m/s"), ("dθ/dt", "rad/s"))


@dataclass(frozen=True)
class EstimationError:
    """RMS estimation error of each state after the initial transient (informative rows).

    Attributes:
        after: ignore the first ``after`` seconds [s].
    """

    after: float = 0.5

    def __call__(self, plant: Plant, runs) -> list[Row]:
        return [row for run in runs for row in _error_rows(run, _estimation_errors(run, self.after))]


def _error_rows(run, errors: np.ndarray) -> list[Row]:
    prefix = f"{run.label}: " if run.label else ""
    return [Row.info(f"{prefix}RMS error of {name} estimate", value, unit) for (name, unit), value in zip(_STATE, errors)]


@dataclass(frozen=True)
class EstimatorComparison:
    """The RMS velocity errors of one estimator against another's, on the same noise.

    Passes when ``better``'s RMS error of both velocities is below ``worse``'s.
    """

    better: str
    worse: str
    after: float = 0.5

    def __call__(self, plant: Plant, runs) -> list[Row]:
        better, worse = run_named(runs, self.better), run_named(runs, self.worse)
        good, bad = _estimation_errors(better, self.after), _estimation_errors(worse, self.after)
        rows = _error_rows(better, good) + _error_rows(worse, bad)
        for j in (2, 3):
            rows.append(Row.bound(f"RMS {_STATE[j][0]} error, {self.better} / {self.worse}", ratio(good[j], bad[j]), 1.0))
        return rows


@dataclass(frozen=True)
class Recovery:
    """Peak deflection and recovery time after each disturbance of the first run.

    A disturbance timed at or after the run's planned end never acts (a run
    shortened by ``--duration``): its rows are informative n/a, not failures.

    Attributes:
        band: |θ| below which the pendulum counts as recovered [rad].
        within: largest recovery time allowed [s].
    """

    band: float = 0.01
    within: float = 2.0

    def __call__(self, plant: Plant, runs) -> list[Row]:
        run = runs[0]
        tr = run.trace
        starts = sorted(d.time for d in run.scenario.disturbances)
        ends = starts[1:] + [float(tr.t[-1]) + tr.control_period]
        rows = []
        for d, end in zip(sorted(run.scenario.disturbances, key=lambda d: d.time), ends):
            what = (f"{d.torque:+g} N·m tap" if d.torque else f"{d.force:+g} N push") + f" of {d.duration * 1e3:g} ms"
            peak_th, rec_th = recovery(tr.t, tr.state[:, 1], d.time, end, self.band)
            peak_x, _ = recovery(tr.t, tr.state[:, 0], d.time, end, math.inf)
            back = f"t = {d.time:g} s {what}: back within {self.band:g} rad after"
            rows += [
                Row.info(f"t = {d.time:g} s {what}: peak |θ|", peak_th, "rad"),
                Row.info(f"t = {d.time:g} s {what}: peak |x|", peak_x, "m"),
                Row.info(back, math.nan, "s") if d.time >= run.scenario.duration else
                Row.bound(back, rec_th, self.within, "s"),
            ]
        return rows


@dataclass(frozen=True)
class TrackingSteps:
    """Steady-state error at the end of each constant stretch of the reference, and the track. A stretch that a
    stopped run did not finish has no row: a sweep's rows keep the same columns whatever the samples do. A
    completed run too short for any stretch fails one row saying so (it judged no tracking).

    Attributes:
        tail: length of the window before each reference change that defines
            the steady state [s].
        tolerance: largest |x − r| there, as a fraction of the reference step.
    """

    tail: float = 0.5
    tolerance: float = 0.02

    def __call__(self, plant: Plant, runs) -> list[Row]:
        return self.rows(plant, runs[0].trace)

    def rows(self, plant: Plant, tr) -> list[Row]:
        """The rows of one run's trace (a sweep judges each sample on them)."""
        r = tr.reference
        changes = np.flatnonzero(np.diff(r) != 0) + 1
        bounds = list(changes) + [len(r)]
        rows = []
        for start, stop in zip([0] + list(changes), bounds):
            if tr.t[stop - 1] - tr.t[start] < 2 * self.tail:
                continue
            if stop == len(r) and not tr.completed:  # cut short by the stop: its end (and its row's name) never came
                continue
            window = (tr.t >= tr.t[stop - 1] - self.tail) & (np.arange(len(r)) < stop) & (np.arange(len(r)) >= start)
            step = abs(r[start] - r[start - 1]) if start > 0 else abs(r[start])
            if step == 0:
                continue
            err = np.abs(tr.state[window, 0] - r[window]).mean() / step
            rows.append(Row.bound(f"r = {r[start]:+.2f} m until t = {tr.t[stop - 1]:.1f} s: |x − r| / step", err,
                                  self.tolerance))
        if not rows and tr.completed:  # a run too short for any stretch (--duration): it judged no tracking at all
            rows.append(Row.bound("stretches of the reference long enough to judge", 0.0, 1.0, at_least=True))
        half = plant.cart.travel / 2
        rows.append(Row.bound("largest |x| / (travel/2)", np.abs(tr.state[:, 0]).max() / half, 1.0))
        return rows


@dataclass(frozen=True)
class CampaignStart:
    """One random start of a swing-up campaign: where it began, whether it passed every margin, when it was caught
    (inf: never), and if it failed why."""

    index: int
    x0: tuple[float, float, float, float]
    passed: bool
    t_catch: float = math.inf
    why: str = ""


@functools.lru_cache(maxsize=8)
def _campaign(check: SwingUpChecks, plant: Plant, scenario) -> list[CampaignStart]:
    out = []
    for i, x0 in enumerate(check.starts(plant, scenario.seed)):
        trace, controller, _, _ = simulate(replace(scenario, x0=x0, seed=check.seed + scenario.seed + i), plant)
        passed = check.passed(plant, trace)
        why = "" if passed else _missed(check, plant, trace, controller)
        out.append(CampaignStart(i, x0, passed, check.catch_time(trace), why))
    return out


def _missed(check: SwingUpChecks, plant: Plant, trace, controller) -> str:
    """Why a start did not pass every margin: those it failed with their values; for one not caught in time also
    the energy reached, the closest approach to upright and the budget that ran out."""
    t_catch = check.catch_time(trace)
    failed = ["never caught"] if t_catch == math.inf else []
    for r in check.margins(plant, trace):
        unit = f" {r.unit}" if r.unit else ""
        if r.passed or math.isinf(r.value):  # inf: a window after a catch that never came
            continue
        failed.append(f"{r.name} (not measured: caught too late)" if math.isnan(r.value) else
                      f"{r.name} ({apart(r.value, r.limit, 3)}{unit} {'<' if r.at_least else '>'} {r.limit:.3g}{unit})")
    failed = ", ".join(failed) or (trace.stop_reason or "not completed")
    if t_catch <= check.deadline:
        return f"caught at {t_catch:.2f} s; failed: {failed}"
    closest = float(np.abs(wrap(trace.state[:, 1])).min())
    return f"{check.budget(plant, trace, controller)}; closest to upright {closest:.2f} rad; failed: {failed}"


@dataclass(frozen=True)
class SwingUpChecks:
    """Swing-up and catch: caught in time, balanced after, inside the track and the input limit.

    Also runs a campaign of random hanging starts (θ within ``spread`` of
    hanging, θ̇ within ±1 rad/s, x within ±``start_offset`` but at most
    ``start_room`` of the half-travel; the scenario's sensors and estimator,
    a fresh noise seed each) and counts those that pass the same margins.

    Attributes:
        deadline: caught (last switch to balance) by this time [s].
        settle: after the catch, within this long [s] ...
        angle: ... |θ| stays below this [rad] ...
        centre: ... and |x| below this fraction of the half-travel [-] (10 %: 0.046 m on the 0.914 m track of
            quanser_ip01), so that "balanced near the centre" means the same on a short track and on a long one.
        margin: largest |x| as a fraction of the half-travel [-].
        campaign: number of random starts; 0 for none.
        required: how many of them must pass every margin.
        spread: half-width of the random hanging angle [rad].
        start_offset: half-width of the random cart position [m] ...
        start_room: ... or this fraction of the half-travel, if smaller [-]: a start at most a quarter of the way
            out, so that the pumping's own swing (half of the guarded 70 %, see :class:`invpend.swingup.EnergySwingUp`)
            still fits within the guard on any track (every shipped rig's track keeps the full ±0.1 m).
        seed: seed of the random starts.
    """

    deadline: float = 10.0
    settle: float = 5.0
    angle: float = 0.05
    centre: float = 0.1
    margin: float = 0.9
    campaign: int = 50
    required: int = 48
    spread: float = 0.3
    start_offset: float = 0.1
    start_room: float = 0.25
    seed: int = 2026

    def catch_time(self, trace) -> float:
        """Time of the last switch into balance [s], inf if the run does not end balancing."""
        switches = [e for e in trace.events if e[1] == "mode"]
        if not switches or not switches[-1][2].endswith("balance"):
            return math.inf
        return switches[-1][0]

    def position_limit(self, plant: Plant) -> float:
        """The largest |x| [m] allowed from ``settle`` after the catch on this plant's track."""
        return self.centre * plant.cart.travel / 2

    def margins(self, plant: Plant, trace) -> list[Row]:
        """The catch time, the balance after it, the track and input margins, as rows."""
        t_catch = self.catch_time(trace)
        after = trace.t >= t_catch + self.settle
        # Never caught: inf. Caught too late for the window to begin before the run ends: not measured (nan).
        unmeasured = math.nan if math.isfinite(t_catch) else math.inf
        late_th = float(np.abs(wrap(trace.state[after, 1])).max()) if after.any() else unmeasured
        late_x = float(np.abs(trace.state[after, 0]).max()) if after.any() else unmeasured
        return [
            Row.bound("caught (last switch to balance) at", t_catch, self.deadline, "s"),
            Row.bound(f"max |θ| from {self.settle:g} s after the catch", late_th, self.angle, "rad"),
            Row.bound(f"max |x| from {self.settle:g} s after the catch", late_x, self.position_limit(plant), "m"),
            Row.bound("largest |x| / (travel/2)", np.abs(trace.state[:, 0]).max() / (plant.cart.travel / 2), self.margin),
            Row.bound("largest |u| applied / limit", np.abs(trace.u_applied).max() / trace.input_limit, 1.0,
                      guaranteed=True),
        ]

    def passed(self, plant: Plant, trace) -> bool:
        """Whether a run completes and meets every margin (caught in time, balanced after, track, input)."""
        return trace.completed and all(r.passed for r in self.margins(plant, trace))

    def start_spread(self, plant: Plant) -> float:
        """Half-width [m] of the campaign's random cart positions on this plant's track."""
        return min(self.start_offset, self.start_room * plant.cart.travel / 2)

    def starts(self, plant: Plant, offset: int = 0) -> list[tuple[float, float, float, float]]:
        """The campaign's random hanging starts on this plant's track, drawn with seed ``seed + offset`` (the run's
        ``--seed``)."""
        rng = np.random.default_rng(self.seed + offset)
        dx = self.start_spread(plant)
        return [(rng.uniform(-dx, dx), math.pi + rng.uniform(-self.spread, self.spread), 0.0, rng.uniform(-1.0, 1.0))
                for _ in range(self.campaign)]

    def run_campaign(self, plant: Plant, scenario) -> list[CampaignStart]:
        """Each random start, run as the scenario runs (its ``seed`` moves the starts and the noise), judged."""
        return _campaign(self, plant, replace(scenario, checks=None, findings=None, report=None))

    def feasibility(self, controller) -> tuple[float, float, bool]:
        """``(a_max [m/s²], ideal pumping time [s], feasible)`` for the run's swing-up.

        Feasible when even ideal pumping within the swing-up's acceleration bound
        (:func:`invpend.swingup.pumping_time`) needs at most half the deadline: the other half is for
        the energy controller's gentler pumping close to its target and for the catch.
        """
        swing = controller.modes["swing"]
        needed = swing.ideal_pumping_time
        return swing.a_max, needed, needed <= self.deadline / 2

    def infeasible(self, plant: Plant, run) -> str | None:
        """Why this plant cannot be swung up within the deadline and its limits, or None when it can."""
        a_max, needed, feasible = self.feasibility(run.controller)
        if feasible:
            return None
        swing = run.controller.modes["swing"]
        dry = f" after the {swing.dry_friction:.3g} N of the cart's dry friction" if swing.dry_friction else ""
        return (f"{plant.name}: a swing-up within the {self.deadline:g} s allowed is not feasible by the rule: even "
                f"ideal bang-bang pumping within a_max = {a_max:.3g} m/s² (the drive sustains {swing.a_drive:.3g} m/s² "
                f"at the pendulum's frequency{dry}, the track allows {swing.a_track:.3g}) "
                + (f"needs {needed:.3g} s to bring it up, more than half of that time (a swing-up that must also "
                   "catch takes up to twice the ideal)" if math.isfinite(needed) else
                   "does not bring it up within a minute: the pivot's losses take what that pumping gives"))

    def __call__(self, plant: Plant, runs) -> list[Row]:
        run = runs[0]
        rows = self.margins(plant, run.trace)
        a_max, needed, feasible = self.feasibility(run.controller)
        rows += [Row.info("swing-up's acceleration bound a_max", a_max, "m/s²"),
                 Row.info("ideal pumping time within a_max", needed, "s"),
                 Row.info("feasible by the rule, ideal pumping ≤ half the deadline (1) or not (0)", float(feasible))]
        if self.campaign:
            passed = [start.passed for start in self.run_campaign(plant, run.scenario)]
            rows.append(Row.bound(f"random hanging starts that passed every margin (of {self.campaign})", sum(passed),
                                  self.required, at_least=True))
        return rows

    def campaign_finding(self, plant: Plant, run) -> str:
        """The campaign in one sentence: how many starts passed every margin (named), and for the others why."""
        starts = self.run_campaign(plant, run.scenario)
        missed = [s for s in starts if not s.passed]
        head = (f"{len(starts) - len(missed)} of {len(starts)} random hanging starts passed every margin (caught by "
                f"{self.deadline:g} s; from {self.settle:g} s after the catch |θ| ≤ {self.angle:g} rad and |x| ≤ "
                f"{self.position_limit(plant):.3g} m; |x| within {100 * self.margin:.0f} % of the half-travel; |u| "
                "within its limit)")
        if not missed:
            return head + "."
        late = sum(s.t_catch <= self.deadline for s in missed)
        if late:
            head += f"; {late} of the {len(missed)} that did not were caught in time and failed a margin after"
        shown = "; ".join(f"#{s.index} (x0 = {s.x0[0]:+.3f} m, θ0 = {s.x0[1]:.2f} rad, θ̇0 = {s.x0[3]:+.2f} rad/s): "
                          f"{s.why}" for s in missed[:3])
        more = f"; and {len(missed) - 3} more" if len(missed) > 3 else ""
        return f"{head}; not passed: {shown}{more}."

    def diagnosis(self, plant: Plant, run) -> str:
        """Why a swing-up did not pass: caught in time, the margins it failed after; else the energy reached, the
        budget that ran out (or what the run shows), the closest approach to upright and the margins failed."""
        return _missed(self, plant, run.trace, run.controller)

    def budget(self, plant: Plant, tr, controller) -> str:
        """The energy reached and which budget ran out (track, force) or, when none did, what the run shows (the
        command kept small, the energy still rising, or levelled off against named losses)."""
        need = 2 * plant.pendulum.mass * plant.gravity * plant.pendulum.com_distance
        energy = (pendulum_energy(plant, tr.state[:, 1], tr.state[:, 3]) + need) / need
        reached = float(np.max(energy))
        swing = controller.modes.get("swing") if isinstance(controller, Switching) else None
        guard = swing.guard_steps / max(1, swing.steps) if swing is not None else 0.0
        saturated = float(tr.saturated.mean())
        t_catch = self.catch_time(tr)
        ended = float(tr.t[-1]) if len(tr) else 0.0
        if self.deadline < t_catch < math.inf:
            budget = f"caught late, at {t_catch:.2f} s (the deadline is {self.deadline:g} s)"
        elif t_catch == math.inf and tr.completed and ended < self.deadline:
            budget = (f"the run ends at {ended:.3g} s, before the {self.deadline:g} s a swing-up is allowed: too short "
                      "to say (give a longer --duration)")
        elif guard > 0.2:
            budget = (f"track budget: the track guard braked the cart {100 * guard:.0f} % of the time to keep it within "
                      f"{swing.x_soft:.2f} m of the centre")
        elif reached >= 1:
            first = float(tr.t[np.argmax(energy >= 1)])
            budget = (f"the energy was there by t = {first:.2f} s: the catch, or the balance after it, missed (see "
                      "the margins)" if first <= self.deadline else
                      f"too slow: the energy needed was reached only at t = {first:.2f} s, after the "
                      f"{self.deadline:g} s deadline")
        elif saturated > 0.3:
            budget = f"force budget: the input was at its limit {100 * saturated:.0f} % of the time"
        else:
            budget = self._unspent(plant, tr, energy, saturated)
        return (f"the swing reached {100 * min(reached, 9.99):.0f} % of the {need:.2f} J it needs to reach the top; {budget}")

    SMALL_COMMAND = 0.5
    """A peak |command| below this fraction of the input limit: the swing-up did not push hard (the budget left)."""
    STILL_RISING = 0.02
    """A rise of the swing's energy (fraction of the energy needed) over the run's last third above which it counts
    as still rising, not levelled off."""

    def _unspent(self, plant: Plant, tr, energy: np.ndarray, saturated: float) -> str:
        """What a run that was stopped by no budget shows: a small command (and the dry friction that may have held
        it), an energy still rising when the run ended (too slow), or levelled off (against the losses it names)."""
        peak = float(np.abs(tr.u_commanded).max()) / tr.input_limit
        cart_dry, pivot_dry = plant.coulomb_limits
        if peak < self.SMALL_COMMAND:
            held = []
            if cart_dry:
                moved = float(np.abs(tr.state[:, 0] - tr.state[0, 0]).max())
                held.append(f"the cart's {cart_dry:.3g} N (the cart moved {1000 * moved:.0f} mm at most)")
            if pivot_dry:
                swung = float(np.abs(wrap(tr.state[:, 1] - math.pi)).max())
                held.append(f"the pivot's {pivot_dry:.3g} N·m (the pendulum swung {swung:.2f} rad at most)")
            dry = f"; dry friction may have held it: {' and '.join(held)}" if held else ""
            return f"the command stayed within {100 * peak:.0f} % of its limit: the swing-up did not push harder{dry}"
        third = float(tr.t[-1]) / 3
        last, before = energy[tr.t >= 2 * third], energy[(tr.t >= third) & (tr.t < 2 * third)]
        at_limit = f"the input at its limit {100 * saturated:.0f} % of the time"
        if last.max() - before.max() > self.STILL_RISING:
            return (f"the energy was still rising when the run ended ({100 * before.max():.0f} % to "
                    f"{100 * last.max():.0f} % over its last {2 * third:.3g} s, {at_limit}): pumping this slow needs "
                    f"longer than the {self.deadline:g} s allowed")
        losses = [name for name, value in (("the cart's viscous friction", plant.cart_viscous_total),
                                           ("the cart's dry friction", cart_dry),
                                           ("the pivot's viscous friction", plant.pendulum.viscous_friction),
                                           ("the pivot's dry friction", pivot_dry)) if value]
        took = f": the pumping added no more than {' and '.join(losses)} took" if losses else ""
        return f"the energy levelled off at {100 * last.max():.0f} % ({at_limit}){took}"
