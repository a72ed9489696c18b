"""Scenarios: one experiment as typed data, and the one runner for all of them.

A scenario names a plant and says how to design its controller and
estimator *from the plant's analytic model at run time* (so ``--plant``
works for every scenario), what the sensors, reference, disturbances and
limits are, and the :class:`~invpend.metrics.Spec` that judges the run. A
scenario may run in several variants (other initial states, sample
rates, design models, ...), each judged by the spec; scenario-specific
``checks`` add rows computed from all runs, and ``findings`` state in
plain sentences what the runs show.

Scenario scripts live in ``scenarios/NAME.py``; each defines ``SCENARIO``
and ends with ``main(SCENARIO)``, so it runs as ``python scenarios/NAME.py``
and as ``invpend run NAME``, with the same options.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from invpend.argtypes import Parser, nonneg_int, output_path, positive_float, positive_int
from invpend.catalogue import load_scenario, scenario_names
from invpend.errors import Interrupted, InvpendError
from invpend.metrics import Row, Spec, figures
from invpend.params import Plant, load_plant
from invpend.sensors import Sensors
from invpend.sim import Disturbance, RunInterrupted, StopRules, check_length, run as run_loop
from invpend.trace import Trace

__all__ = ["Result", "Run", "Scenario", "Variant", "load_scenario", "main", "run", "scenario_names"]


@dataclass(frozen=True)
class Variant:
    """One run of a scenario with some of its fields changed.

    Attributes:
        label: short name, prefixed to the variant's rows ("5 deg: completed").
        changes: Scenario field -> value for this run.
        informative: its rows are shown but never fail the verdict (for
            variants that exist to find where something breaks).
    """

    label: str
    changes: Mapping[str, object] = field(default_factory=dict)
    informative: bool = False


@dataclass(frozen=True)
class Scenario:
    """One experiment.

    Attributes:
        name: the scenario's name (its script is ``scenarios/<name>.py``).
        summary: one line for ``invpend list``.
        plant: shipped plant name or path; ``--plant`` overrides it.
        duration: simulated time [s].
        controller: ``controller(plant, dt, limit) -> controller``, designed
            from the plant's analytic model; dt [s] is the control period,
            limit [V] the loop's input clamp.
        estimator: ``estimator(plant, dt) -> estimator``, or None for full state.
        x0: initial state [m, rad, m/s, rad/s], padded with zeros to the plant's size.
        sensors: how x and θ are measured: a Sensors, or ``sensors(plant) -> Sensors``.
        reference: cart position reference r(t) [m], or None for 0.
        step_time: when the reference step starts [s] (for the step figures).
        control_period: Ts [s].
        timestep: physics step [s]; None: Ts.
        input_limit: clamp on |u| [V]; None: the plant's limit (never above it).
        delay: pure input delay [s].
        disturbances: pushes on the cart, taps on the pendulum.
        stop: early-stop rules.
        seed: seed of all randomness in the run.
        spec: what each run is judged by.
        expect_fail: rows this scenario exists to show failing (the verdict
            passes when exactly these fail); with variants, "label: metric".
        pendulum_band_floor: smallest pendulum settling band [rad].
        variants: runs with changed fields; none means one run as given.
        checks: ``checks(plant, runs) -> rows`` judged with the spec's rows.
        findings: ``findings(plant, runs) -> sentences`` stating the result.
        report: ``report(plant, runs) -> lines`` printed above the table.
    """

    name: str
    summary: str
    plant: str
    duration: float
    controller: Callable[[Plant, float, float], object]
    estimator: Callable[[Plant, float], object] | None = None
    x0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    sensors: Sensors | Callable[[Plant], Sensors] = Sensors()
    reference: Callable[[float], float] | None = None
    step_time: float = 0.0
    control_period: float = 1e-3
    timestep: float | None = None
    input_limit: float | None = None
    delay: float = 0.0
    disturbances: tuple[Disturbance, ...] = ()
    stop: StopRules = StopRules()
    seed: int = 0
    spec: Spec = Spec()
    expect_fail: tuple[str, ...] = ()
    pendulum_band_floor: float = 0.0
    variants: tuple[Variant, ...] = ()
    checks: Callable[[Plant, list], list[Row]] | None = None
    findings: Callable[[Plant, list], list[str]] | None = None
    report: Callable[[Plant, list], list[str]] | None = None


@dataclass
class Run:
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


@dataclass
class Result:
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
    runs: list[Run]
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
            "runs": [{"label": r.label, "stop_reason": r.trace.stop_reason, "design": r.design} for r in self.runs],
            "expect_fail": list(self.scenario.expect_fail),
            "verdict": "pass" if self.passed else "fail",
            "metrics": [row.to_json() for row in self.rows],
            "findings": self.findings,
            "report": self.report,
        }


def simulate(sc: Scenario, plant: Plant, *, design_plant: Plant | None = None, recorder=None, label: str = ""):
    """Run ``sc`` once on ``plant``: ``(trace, controller, estimator, design lines)``.

    The controller and estimator are designed on ``design_plant`` (default:
    the plant itself) — a sweep designs on the nominal plant and runs on
    perturbed physics.
    """
    design_for = plant if design_plant is None else design_plant
    n = len(plant.state_names)
    x0 = np.zeros(n)
    x0[: len(sc.x0)] = sc.x0[:n]
    dt = sc.control_period
    limit = plant.input_limit if sc.input_limit is None else min(sc.input_limit, plant.input_limit)
    controller = sc.controller(design_for, dt, limit)
    estimator = None if sc.estimator is None else sc.estimator(design_for, dt)
    design = controller.describe() + ([] if estimator is None else estimator.describe())
    if recorder is not None:
        recorder.begin(plant, title=f"{sc.name} {label}".strip(), input_limit=limit, estimated=estimator is not None,
                       about=_about_markdown(sc, plant, limit, design, label))
    sensors = sc.sensors(plant) if callable(sc.sensors) else sc.sensors
    trace = run_loop(
        plant, controller, x0=x0, duration=sc.duration, estimator=estimator, sensors=sensors,
        reference=sc.reference, control_period=dt, timestep=sc.timestep, input_limit=limit,
        delay=sc.delay, disturbances=sc.disturbances, stop=sc.stop, seed=sc.seed, recorder=recorder,
    )
    return trace, controller, estimator, design


def judge(sc: Scenario, trace: Trace) -> tuple[dict[str, float], list[Row]]:
    """A run's figures and its spec's rows."""
    values = figures(trace, step_time=sc.step_time, pendulum_band_floor=sc.pendulum_band_floor)
    return values, sc.spec.check(values)


def _run_one(sc: Scenario, plant: Plant, label: str, informative: bool, recorder) -> Run:
    trace, controller, estimator, design = simulate(sc, plant, recorder=recorder, label=label)
    values, rows = judge(sc, trace)
    if plant.motor is None:  # a force drive's input is a command, not volts
        rows = [replace(r, unit="") if r.unit == "V" else r for r in rows]
    if label:
        rows = [replace(r, name=f"{label}: {r.name}") for r in rows]
    if informative:
        rows = [replace(r, limit=None, passed=True) for r in rows]
    return Run(label, sc, trace, values, rows, design, controller, estimator, informative)


def run(*, scenario: Scenario, plant: Plant | None = None,
        recorders: Callable[[str], object] | None = None) -> Result:
    """Design, simulate and judge a scenario (every variant).

    Args:
        scenario: the experiment.
        plant: run on this plant instead of ``scenario.plant``.
        recorders: ``recorders(label) -> Recorder`` for each variant (open;
            the caller closes them, also when a run raises), or None.
    """
    plant = load_plant(scenario.plant) if plant is None else plant
    variants = scenario.variants or (Variant(""),)
    runs, opened = [], []
    for v in variants:
        sc = replace(scenario, **dict(v.changes))
        recorder = None if recorders is None else recorders(v.label)
        try:
            runs.append(_run_one(sc, plant, v.label, v.informative, recorder))
        except RunInterrupted as exc:
            exc.label = v.label
            raise
        if recorder is not None:
            recorder.summary(_verdict_markdown(runs[-1].rows, runs[-1].trace))
            opened.append((recorder, runs[-1]))
    rows = [row for r in runs for row in r.rows]
    try:
        rows += scenario.checks(plant, runs) if scenario.checks is not None else []
    except RunInterrupted:  # in a check's own runs (a swing-up campaign): their time is not the scenario's
        raise KeyboardInterrupt from None
    expected = set(scenario.expect_fail)
    unknown = expected - {r.name for r in rows}
    if unknown:
        raise InvpendError(f"scenario {scenario.name}: expect_fail names rows it does not check: {sorted(unknown)}")
    passed = all(r.passed != (r.name in expected) for r in rows)
    findings = scenario.findings(plant, runs) if scenario.findings else []
    report = scenario.report(plant, runs) if scenario.report else []
    for recorder, r in opened:  # now that the whole scenario is judged
        tail = [f"## scenario verdict: {'PASS' if passed else 'FAIL'}", ""] + [f"- {s}" for s in findings]
        recorder.summary(_verdict_markdown(r.rows, r.trace) + "\n\n" + "\n".join(tail))
    return Result(scenario, plant, runs, rows, passed, findings, report)


def _format_value(row: Row) -> str:
    if row.name.endswith("completed"):
        return "yes" if row.value == 1.0 else "no"
    if math.isnan(row.value):
        return "n/a"  # not measurable (a run too short for the figure)
    if math.isinf(row.value):
        return "never" if row.unit == "s" else f"{row.value}"
    return f"{row.value:.4g} {row.unit}".strip()


def _format_limit(row: Row) -> str:
    if row.limit is None:
        return ""
    if row.name.endswith("completed"):
        return "yes"
    return f"{'≥' if row.at_least else '≤'} {row.limit:g} {row.unit}".strip()


def _about_markdown(sc: Scenario, plant: Plant, limit: float, design: list[str], label: str = "") -> str:
    """What ran: the scenario, the plant file, the loop and the design."""
    title = f"{sc.name} — {label}" if label else sc.name
    lines = [f"# {title}", "", sc.summary, "",
             f"- plant: {plant.name}" + (f" (`{plant.path}`)" if plant.path else ""),
             f"- run: {sc.duration:g} s at {1 / sc.control_period:g} Hz, |u| ≤ {limit:g}, seed {sc.seed}"]
    if design:
        lines += ["", "## design", ""] + [f"- {line}" for line in design]
    return "\n".join(lines)


def _verdict_markdown(rows: list[Row], trace: Trace) -> str:
    """A run's rows as a markdown table, for its recording's summary."""
    lines = []
    if trace.stop_reason:
        lines += [f"**stopped early** at t = {trace.t[-1]:.3f} s: {trace.stop_reason}", ""]
    lines += ["## metrics", "", "| metric | value | limit | result |", "|---|---|---|---|"]
    for row in rows:
        verdict = "info" if row.limit is None else ("pass" if row.passed else "FAIL")
        lines.append(f"| {row.name} | {_format_value(row)} | {_format_limit(row)} | {verdict} |")
    return "\n".join(lines)


def print_result(result: Result, out=None) -> None:
    """The design, the verdict table and the findings, as the command line prints them."""
    out = sys.stdout if out is None else out
    sc = result.scenario
    first = result.runs[0]
    print(f"{sc.name}: {sc.summary}", file=out)
    print(f"plant: {result.plant.name}; {sc.duration:g} s at {1 / first.scenario.control_period:g} Hz, "
          f"|u| ≤ {first.trace.input_limit:g} {'V' if result.plant.motor else ''}".rstrip(), file=out)
    same_design = all(r.design == first.design for r in result.runs)
    for i, r in enumerate(result.runs):
        prefix = f"  [{r.label}] " if r.label and not same_design else "  "
        for line in r.design if (i == 0 or not same_design) else ():
            print(f"{prefix}{line}", file=out)
        prefix = f"  [{r.label}] " if r.label else "  "
        if r.trace.stop_reason:
            print(f"{prefix}stopped early at t = {r.trace.t[-1]:.3f} s: {r.trace.stop_reason}", file=out)
    for line in result.report:
        print(line, file=out)
    width = max(24, *(len(r.name) + 2 for r in result.rows))
    print(f"{'metric':<{width}}{'value':>12}  {'limit':>12}  result", file=out)
    for row in result.rows:
        verdict = "info" if row.limit is None else ("pass" if row.passed else "FAIL")
        if row.name in sc.expect_fail:
            verdict += " (expected)" if not row.passed else " (was expected to fail)"
        print(f"{row.name:<{width}}{_format_value(row):>12}  {_format_limit(row):>12}  {verdict}", file=out)
    if sc.expect_fail:
        print(f"this scenario reproduces a failure: {', '.join(sc.expect_fail)} must fail", file=out)
    for sentence in result.findings:
        print(f"finding: {sentence}", file=out)
    print(f"verdict: {'PASS' if result.passed else 'FAIL'}", file=out)


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """The options every scenario takes, from the command line or its script."""
    parser.add_argument("--plant", help="run on this plant (shipped name or path to a .toml)")
    parser.add_argument("--duration", type=positive_float,
                        help="simulated time [s], a whole number of control periods (for every variant)")
    parser.add_argument("--seed", type=nonneg_int, help="seed of the sensor noise (a whole number >= 0)")
    parser.add_argument("--json", metavar="PATH", type=output_path,
                        help="also write the verdict as JSON ('-' for stdout)")
    parser.add_argument("--rrd", metavar="PATH", type=output_path,
                        help="record the run to a Rerun .rrd file (one file per variant: PATH-LABEL.rrd)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --rrd file")
    parser.add_argument("--rrd-every", type=positive_int, default=1, metavar="N",
                        help="record every N-th sample (thinning)")


def _rrd_path(path: str, label: str, single: bool) -> Path:
    p = Path(path)
    if single or not label:
        return p
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
    return p.with_name(f"{p.stem}-{safe}{p.suffix or '.rrd'}")


def check_output(option: str, path: str | os.PathLike, *, overwrite: bool = True) -> Path:
    """Refuse an output file that cannot be written, before anything runs (one line naming option and path).

    A file that does not exist yet is created and removed again, the only
    test that holds whoever runs it (root writes into a 0o500 folder); an
    existing one is opened for appending, which changes nothing.
    """
    p = Path(path)
    where = f"{option} {path}"
    try:
        if p.is_dir():
            raise InvpendError(f"{where}: is a folder, not a file")
        if p.exists() and not overwrite:
            raise InvpendError(f"{where}: exists; refusing to overwrite it (use --force)")
        above = next((a for a in (p.parent, *p.parent.parents) if a.exists()), None)
        if above is not None and not above.is_dir():
            raise InvpendError(f"{where}: {above} is a file, not a folder")
        if not p.parent.is_dir():
            raise InvpendError(f"{where}: folder {p.parent} does not exist")
        existed = p.exists()
        with open(p, "ab"):
            pass
        if not existed:
            p.unlink()
    except OSError as exc:
        raise InvpendError(f"{where}: cannot be written ({exc.strerror or exc})") from None
    return p


def _interrupted(exc: BaseException, recorders: dict) -> Interrupted:
    """One line for a Ctrl-C: the simulated time reached and the recordings kept.

    The time is the run's (RunInterrupted) or, stopped outside the loop, the
    last one recorded; without either the line says only "interrupted".
    """
    created = [(label, r) for label, r in recorders.items() if r.created]
    where = "interrupted"
    if isinstance(exc, RunInterrupted) or created:
        label, t = (exc.label, exc.t) if isinstance(exc, RunInterrupted) else (created[-1][0], created[-1][1].t_end)
        where += f" at t = {t:.3f} s" + (f" of variant {label!r}" if label else "")
    for what, paths in (("kept", [str(r.path) for _, r in created if r.interrupted]),
                        ("complete", [str(r.path) for _, r in created if not r.interrupted])):
        if paths:  # kept: cut short, ending with an "interrupted" event; complete: closed before the Ctrl-C
            where += f"; recording{'s' if len(paths) > 1 else ''} {what}: {', '.join(paths)}"
    return Interrupted(where)


def run_from_args(scenario: Scenario, args) -> int:
    """Run with command-line overrides, print the verdict; 0 pass, 1 fail.

    Every option is checked before anything runs (a refusal loses nothing);
    Ctrl-C raises :class:`~invpend.errors.Interrupted` once the recordings
    are closed, naming them.
    """
    changes = {}
    if args.duration is not None:
        changes["duration"] = args.duration
    if args.seed is not None:
        changes["seed"] = args.seed
    scenario = replace(scenario, **changes)
    labels = [v.label for v in scenario.variants] or [""]
    if args.duration is not None:
        for v in scenario.variants or (Variant(""),):
            sc = replace(scenario, **dict(v.changes))
            try:
                check_length(sc.duration, sc.control_period)
            except InvpendError as exc:  # its messages begin with "duration"
                raise InvpendError(f"--{exc}" + (f" (variant {v.label!r})" if v.label else "")) from None
    if args.json and args.json != "-":
        check_output("--json", args.json)
    rrd_paths = {}
    if args.rrd:
        rrd_paths = {label: check_output("--rrd", _rrd_path(args.rrd, label, len(labels) == 1), overwrite=args.force)
                     for label in labels}
    plant = load_plant(args.plant) if args.plant else None
    made = {}
    try:
        with contextlib.ExitStack() as stack:
            recorders = None
            if args.rrd:
                from invpend.record import Recorder  # rerun is imported only when recording

                made = {label: Recorder(path, overwrite=args.force, every=args.rrd_every)
                        for label, path in rrd_paths.items()}

                def recorders(label):
                    return stack.enter_context(made[label])

            result = run(scenario=scenario, plant=plant, recorders=recorders)
        if args.json == "-":
            print(json.dumps(result.to_json(), indent=2))
        else:
            print_result(result)
            if args.json:
                try:
                    Path(args.json).write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")
                except OSError as exc:  # checked before the run; the disk may still be full
                    raise InvpendError(f"--json {args.json}: cannot be written ({exc.strerror or exc})") from None
    except (KeyboardInterrupt, Interrupted) as exc:
        raise _interrupted(exc, made) from None
    return 0 if result.passed else 1


def main(scenario: Scenario, argv: list[str] | None = None) -> None:
    """Entry point of a scenario script: ``python scenarios/NAME.py [options]``.

    Exits as ``invpend run`` does: 0 pass, 1 fail, 2 bad input (one line),
    130 interrupted (one line).
    """
    parser = Parser(prog=f"{scenario.name}.py", description=scenario.summary,
                    epilog="Exit codes: 0 pass, 1 fail, 2 bad input, 130 interrupted (Ctrl-C).")
    add_run_options(parser)
    args = parser.parse_args(argv)
    try:
        code = run_from_args(scenario, args)
    except InvpendError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        code = 2
    except Interrupted as exc:
        print(f"{parser.prog}: {exc}", file=sys.stderr)
        code = 130
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        code = 130
    sys.exit(code)
