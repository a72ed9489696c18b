"""Running a scenario: design from the plant, simulate every variant, judge it against the spec.

:func:`run_scenario` is the one runner for every scenario; :func:`simulate`
and :func:`judge` are its two halves, shared with the sweeps (which design
on the nominal plant and simulate on perturbed ones).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from invpend.errors import InvpendError
from invpend.metrics import Row, figures
from invpend.params import Plant, load_plant
from invpend.reports import INFORMATIVE, about_markdown, rows_markdown, verdict_markdown
from invpend.scenario import Scenario, Variant
from invpend.sim import RunInterrupted, check_pieces, paced, run as run_loop
from invpend.trace import Trace

__all__ = ["ScenarioResult", "VariantRun", "initial_state", "judge", "run_scenario", "simulate"]


@dataclass
class VariantRun:
    """One variant as run.

    Attributes:
        label: the variant's label ("" for a scenario without variants).
        scenario: the scenario with the variant's changes applied.
        trace: the closed-loop trace.
        values: every figure (see :data:`invpend.metrics.FIGURES`).
        rows: the spec's rows for this run.
        design: lines describing the controller and estimator designs.
        controller, estimator: the objects that ran (their gains, designs).
        informative: the variant's rows do not count for the verdict.
    """

    label: str
    scenario: Scenario
    trace: Trace
    values: dict[str, float]
    rows: list[Row]
    design: list[str]
    controller: object
    estimator: object
    informative: bool = False


def gain_json(controller) -> dict | None:
    """A linear controller's gains and achieved poles as numbers (``[re, im]`` per pole; z-plane when ``dt`` is
    set), or None for another controller (a swing-up, an open loop)."""
    from invpend.controllers import IntegralTracking, StateFeedbackControl

    if not isinstance(controller, (StateFeedbackControl, IntegralTracking)):
        return None
    gain = controller.gain
    out = {"K": np.ravel(gain.K).tolist(), "poles": [[float(z.real), float(z.imag)] for z in np.ravel(gain.poles)],
           "dt": gain.dt}
    if isinstance(controller, IntegralTracking):
        out["ki"] = np.ravel(gain.ki).tolist()
    return out


@dataclass
class ScenarioResult:
    """What a scenario produced.

    Attributes:
        scenario: the scenario as run (with command-line overrides applied).
        plant: the plant it ran on.
        runs: one per variant.
        rows: the verdict table (each run's rows, labelled, then the checks).
        passed: the verdict.
        findings: plain sentences stating what the runs show.
        report: extra lines (published values, designs) printed above the table.
    """

    scenario: Scenario
    plant: Plant
    runs: list[VariantRun]
    rows: list[Row]
    passed: bool
    findings: list[str] = field(default_factory=list)
    report: list[str] = field(default_factory=list)

    @property
    def trace(self) -> Trace:
        """The first run's trace."""
        return self.runs[0].trace

    @property
    def values(self) -> dict[str, float]:
        """The first run's figures."""
        return self.runs[0].values

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario.name,
            "summary": self.scenario.summary,
            "plant": self.plant.name,
            "plant_file": str(self.plant.path) if self.plant.path else None,
            "duration": self.scenario.duration,
            "seed": self.scenario.seed,
            "runs": [{"label": r.label, "stop_reason": r.trace.stop_reason, "design": r.design,
                      "controller": gain_json(r.controller)} for r in self.runs],
            "expect_fail": list(self.scenario.expect_fail),
            "verdict": "pass" if self.passed else "fail",
            "metrics": [row.to_json() for row in self.rows],
            "findings": self.findings,
            "report": self.report,
        }


def initial_state(sc: Scenario, plant: Plant) -> np.ndarray:
    """The scenario's ``x0`` on this plant's state, zeros appended (the current, on a plant with inductance); an
    entry past the plant's state must be 0 (a current on a plant without one is refused)."""
    n = len(plant.state_names)
    if any(sc.x0[n:]):
        raise InvpendError(f"scenario {sc.name}: x0 = {tuple(sc.x0)} has {len(sc.x0)} entries; this plant's state "
                           f"has {n} ({', '.join(plant.state_names)})")
    x0 = np.zeros(n)
    x0[: min(n, len(sc.x0))] = sc.x0[:n]
    return x0


def simulate(sc: Scenario, plant: Plant, *, design_plant: Plant | None = None, recorder=None, label: str = "",
             between=None):
    """Run ``sc`` once on ``plant``: ``(trace, controller, estimator, design lines)``.

    The controller and estimator are designed on ``design_plant`` (default:
    the plant itself) — a sweep designs on the nominal plant and runs on
    perturbed physics. ``between`` is the loop's hook (:func:`invpend.sim.run`), e.g. :func:`~invpend.sim.paced`.
    """
    design_for = plant if design_plant is None else design_plant
    if sc.plant_changes:
        plant, design_for = (p.with_values(dict(sc.plant_changes)) for p in (plant, design_for))
    x0 = initial_state(sc, plant)
    dt = sc.control_period
    limit = plant.input_limit if sc.input_limit is None else min(sc.input_limit, plant.input_limit)
    controller = sc.controller(design_for, dt, limit)
    estimator = None if sc.estimator is None else sc.estimator(design_for, dt)
    sensors = sc.sensors(plant) if callable(sc.sensors) else sc.sensors
    check_pieces(controller, estimator, sensors, dt)  # before their methods are called: one line for a duck
    design = controller.describe() + ([] if estimator is None else estimator.describe())
    if recorder is not None:
        recorder.begin(plant, title=f"{sc.name} {label}".strip(), input_limit=limit, estimated=estimator is not None,
                       about=about_markdown(sc, plant, limit, design, label))
    trace = run_loop(
        plant, controller, x0=x0, duration=sc.duration, estimator=estimator, sensors=sensors,
        reference=sc.reference, control_period=dt, timestep=sc.timestep, input_limit=limit,
        delay=sc.delay, disturbances=sc.disturbances, stop=sc.stop, seed=sc.seed, recorder=recorder,
        between=between,
    )
    return trace, controller, estimator, design


def judge(sc: Scenario, trace: Trace) -> tuple[dict[str, float], list[Row]]:
    """A run's figures and its spec's rows."""
    values = figures(trace, step_time=sc.step_time, pendulum_band_floor=sc.pendulum_band_floor)
    return values, sc.spec.check(values)


def _in_input_units(plant: Plant, rows: list[Row]) -> list[Row]:
    """The rows with a force drive's input as a command, not volts (a motor's rows as they are)."""
    return [replace(r, unit=plant.input_unit) if r.unit == "V" else r for r in rows]


def _run_one(sc: Scenario, plant: Plant, label: str, informative: bool, recorder, realtime: bool) -> VariantRun:
    trace, controller, estimator, design = simulate(sc, plant, recorder=recorder, label=label,
                                                    between=paced() if realtime else None)
    values, rows = judge(sc, trace)
    rows = _in_input_units(plant, rows)
    if label:
        rows = [replace(r, name=f"{label}: {r.name}") for r in rows]
    if informative:
        rows = [replace(r, limit=None, passed=True) for r in rows]
    return VariantRun(label, sc, trace, values, rows, design, controller, estimator, informative)


def holds(row: Row, expected_to_fail=()) -> bool:
    """Whether a row is as its scenario wants it: passing, or, named in ``expected_to_fail``, failing on a
    figure it has (an n/a one, the run never got there, a step on the end stop or a stop before, reproduces
    nothing)."""
    if row.name in expected_to_fail:
        return not row.passed and row.value == row.value
    return row.passed


def run_scenario(*, scenario: Scenario, plant: Plant | None = None,
        recorders: Callable[[str], object] | None = None, realtime: bool = False) -> ScenarioResult:
    """Design, simulate and judge a scenario (every variant).

    Args:
        scenario: the experiment.
        plant: run on this plant instead of ``scenario.plant``.
        recorders: ``recorders(label) -> Recorder`` for each variant (open;
            the caller closes them, also when a run raises), or None.
        realtime: pace each variant's run to the wall clock (the scenario's
            own checks, such as a swing-up campaign, run unpaced).
    """
    plant = load_plant(scenario.plant if plant is None else plant)  # a name, a path or a Plant
    if recorders is not None and not callable(recorders):
        raise InvpendError(f"recorders: got {type(recorders).__name__}; give a function of the variant's label that "
                           "returns an open Recorder, e.g. recorders=lambda label: Recorder(f\"run-{label}.rrd\")")
    variants = scenario.variants or (Variant(""),)
    for v in variants:  # before any runs: a variant that cannot start on this rig is named at once
        sc = replace(scenario, **dict(v.changes))
        half = (plant.with_values(dict(sc.plant_changes)) if sc.plant_changes else plant).cart.travel / 2
        if sc.x0 and abs(sc.x0[0]) > half:
            which = f"{scenario.name}, variant {v.label!r}" if v.label else scenario.name
            raise InvpendError(f"{which}: starts the cart at x = {sc.x0[0]:g} m, beyond this rig's end stops at "
                               f"±{half:g} m; it needs a track of at least {2 * abs(sc.x0[0]):g} m")
    runs, opened = [], []
    for v in variants:
        sc = replace(scenario, **dict(v.changes))
        recorder = None if recorders is None else recorders(v.label)
        try:
            runs.append(_run_one(sc, plant, v.label, v.informative, recorder, realtime))
        except RunInterrupted as exc:
            exc.label = v.label
            raise
        if recorder is not None:
            recorder.summary(verdict_markdown(runs[-1].rows, runs[-1].trace))
            opened.append((recorder, runs[-1]))
    rows = [row for r in runs for row in r.rows]
    try:
        checked = scenario.checks(plant, runs) if scenario.checks is not None else []
    except RunInterrupted:  # in a check's own runs (a swing-up campaign): their time is not the scenario's
        raise KeyboardInterrupt from None
    checked = _in_input_units(plant, checked)
    rows += checked
    expected = set(scenario.expect_fail)
    unknown = expected - {r.name for r in rows}
    if unknown:
        raise InvpendError(f"scenario {scenario.name}: expect_fail names rows it does not check: {sorted(unknown)}")
    passed = all(holds(r, expected) for r in rows)
    findings = scenario.findings(plant, runs) if scenario.findings else []
    report = scenario.report(plant, runs) if scenario.report else []
    for recorder, r in opened:  # now that the whole scenario is judged
        tail = [f"## scenario verdict: {'PASS' if passed else 'FAIL'}", ""] \
            + ([INFORMATIVE, ""] if r.informative else []) + [f"- {s}" for s in findings]
        if checked:
            tail += ["", "## scenario checks", "", *rows_markdown(checked)]
        recorder.summary(verdict_markdown(r.rows, r.trace) + "\n\n" + "\n".join(tail))
    return ScenarioResult(scenario, plant, runs, rows, passed, findings, report)
