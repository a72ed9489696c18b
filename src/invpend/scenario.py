"""Scenarios: one experiment as typed data, and the one runner for all of them.

A scenario names a plant and says how to design its controller and
estimator *from the plant's analytic model at run time* (so ``--plant``
works for every scenario), what the sensors, reference, disturbances and
limits are, and the :class:`~invpend.metrics.Spec` that judges the run.

Scenario scripts live in ``scenarios/NAME.py``; each defines ``SCENARIO``
and ends with ``main(SCENARIO)``, so it runs as ``python scenarios/NAME.py``
and as ``invpend run NAME``, with the same options.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from invpend.errors import InvpendError
from invpend.metrics import Row, Spec, figures
from invpend.params import Plant, load_plant
from invpend.paths import scenarios_dir
from invpend.sensors import Sensors
from invpend.sim import Disturbance, StopRules, Trace, run as run_loop

__all__ = ["Result", "Scenario", "load_scenario", "main", "run", "scenario_names"]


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
        sensors: how x and θ are measured.
        reference: cart position reference r(t) [m], or None for 0.
        step_time: when the reference step starts [s] (for the step figures).
        control_period: Ts [s].
        timestep: physics step [s]; None: Ts.
        input_limit: clamp on |u| [V]; None: the plant's limit (never above it).
        delay: pure input delay [s].
        disturbances: pushes on the cart, taps on the pendulum.
        stop: early-stop rules.
        seed: seed of all randomness in the run.
        spec: what the run is judged by.
        expect_fail: figures this scenario exists to show failing (the
            verdict passes when exactly these fail).
        pendulum_band_floor: smallest pendulum settling band [rad].
    """

    name: str
    summary: str
    plant: str
    duration: float
    controller: Callable[[Plant, float, float], object]
    estimator: Callable[[Plant, float], object] | None = None
    x0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    sensors: Sensors = Sensors()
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


@dataclass
class Result:
    """What a scenario run produced.

    Attributes:
        scenario: the scenario as run (with overrides applied).
        plant: the plant it ran on.
        trace: the closed-loop trace.
        values: every figure (see :data:`invpend.metrics.FIGURES`).
        rows: the verdict table.
        passed: the verdict.
        design: lines describing the controller and estimator designs.
    """

    scenario: Scenario
    plant: Plant
    trace: Trace
    values: dict[str, float]
    rows: list[Row]
    passed: bool
    design: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario.name,
            "plant": self.plant.name,
            "plant_file": str(self.plant.path) if self.plant.path else None,
            "duration": self.scenario.duration,
            "seed": self.scenario.seed,
            "stop_reason": self.trace.stop_reason,
            "expect_fail": list(self.scenario.expect_fail),
            "verdict": "pass" if self.passed else "fail",
            "metrics": [row.to_json() for row in self.rows],
            "design": self.design,
        }


def _poles_s(poles, dt) -> str:
    p = np.asarray(poles, complex)
    if dt:
        p = np.log(p) / dt
    return ", ".join(f"{z.real:.4g}" if abs(z.imag) < 1e-9 else f"{z.real:.4g}{z.imag:+.4g}j" for z in np.sort_complex(p))


def _describe(controller, estimator) -> list[str]:
    lines = []
    gain = getattr(controller, "gain", None)
    if gain is not None:
        lines.append("K = [" + ", ".join(f"{k:.5g}" for k in np.ravel(gain.K)) + "]  (" + gain.convention + ")")
        if getattr(gain, "ki", None) is not None:
            lines.append(f"ki = {np.ravel(gain.ki)[0]:.5g}")
        lines.append(f"closed-loop poles (s-plane): {_poles_s(gain.poles, gain.dt)}")
    design = getattr(estimator, "design", None)
    if design is not None:
        lines.append(f"estimator poles (s-plane): {_poles_s(design.poles, design.dt)}")
    if estimator is not None and hasattr(estimator, "tau"):
        lines.append(f"velocities by s/({estimator.tau:g}·s + 1)")
    return lines


def run(*, scenario: Scenario, plant: Plant | None = None, recorder=None) -> Result:
    """Design, simulate and judge one scenario.

    Args:
        scenario: the experiment.
        plant: run on this plant instead of ``scenario.plant``.
        recorder: an open :class:`invpend.record.Recorder`, or None; the
            caller closes it (also when the run raises).
    """
    plant = load_plant(scenario.plant) if plant is None else plant
    n = len(plant.state_names)
    x0 = np.zeros(n)
    x0[: len(scenario.x0)] = scenario.x0[:n]
    dt = scenario.control_period
    limit = plant.input_limit if scenario.input_limit is None else min(scenario.input_limit, plant.input_limit)
    controller = scenario.controller(plant, dt, limit)
    estimator = None if scenario.estimator is None else scenario.estimator(plant, dt)
    design = _describe(controller, estimator)
    if recorder is not None:
        recorder.begin(plant, title=scenario.name, input_limit=limit, estimated=estimator is not None,
                       about=_about_markdown(scenario, plant, limit, design))
    trace = run_loop(
        plant, controller, x0=x0, duration=scenario.duration, estimator=estimator, sensors=scenario.sensors,
        reference=scenario.reference, control_period=dt, timestep=scenario.timestep, input_limit=limit,
        delay=scenario.delay, disturbances=scenario.disturbances, stop=scenario.stop, seed=scenario.seed,
        recorder=recorder,
    )
    values = figures(trace, step_time=scenario.step_time, pendulum_band_floor=scenario.pendulum_band_floor)
    rows = scenario.spec.check(values)
    expected = set(scenario.expect_fail)
    unknown = expected - {r.name for r in rows}
    if unknown:
        raise InvpendError(f"scenario {scenario.name}: expect_fail names figures its spec does not check: {sorted(unknown)}")
    passed = all(r.passed != (r.name in expected) for r in rows)
    result = Result(scenario, plant, trace, values, rows, passed, design)
    if recorder is not None:
        recorder.summary(_verdict_markdown(result))
    return result


def _format_value(row: Row) -> str:
    if row.name == "completed":
        return "yes" if row.value == 1.0 else "no"
    if not math.isfinite(row.value):
        return "never" if row.unit == "s" else "n/a"
    return f"{row.value:.4g} {row.unit}".strip()


def _about_markdown(sc: Scenario, plant: Plant, limit: float, design: list[str]) -> str:
    """What ran: the scenario, the plant file, the loop and the design."""
    lines = [f"# {sc.name}", "", sc.summary, "",
             f"- plant: {plant.name}" + (f" (`{plant.path}`)" if plant.path else ""),
             f"- run: {sc.duration:g} s at {1 / sc.control_period:g} Hz, |u| ≤ {limit:g}, seed {sc.seed}"]
    if design:
        lines += ["", "## design", ""] + [f"- {line}" for line in design]
    return "\n".join(lines)


def _verdict_markdown(result: Result) -> str:
    """The verdict table, for the recording's summary."""
    sc, trace = result.scenario, result.trace
    lines = []
    if trace.stop_reason:
        lines += [f"**stopped early** at t = {trace.t[-1]:.3f} s: {trace.stop_reason}", ""]
    lines += ["## verdict: " + ("PASS" if result.passed else "FAIL"), "", "| metric | value | limit | result |", "|---|---|---|---|"]
    for row in result.rows:
        limit = "" if row.limit is None else ("yes" if row.name == "completed" else f"≤ {row.limit:g} {row.unit}")
        verdict = "info" if row.limit is None else ("pass" if row.passed else "FAIL")
        lines.append(f"| {row.name} | {_format_value(row)} | {limit} | {verdict} |")
    if sc.expect_fail:
        lines += ["", f"This scenario reproduces a failure: {', '.join(sc.expect_fail)} must fail."]
    return "\n".join(lines)


def print_result(result: Result, out=None) -> None:
    """The verdict table and the design, as the command line prints them."""
    out = sys.stdout if out is None else out
    sc, trace = result.scenario, result.trace
    print(f"{sc.name}: {sc.summary}", file=out)
    print(f"plant: {result.plant.name}; {sc.duration:g} s at {1 / sc.control_period:g} Hz, "
          f"|u| ≤ {trace.input_limit:g} {'V' if result.plant.motor else ''}".rstrip(), file=out)
    for line in result.design:
        print(f"  {line}", file=out)
    if trace.stop_reason:
        print(f"stopped early at t = {trace.t[-1]:.3f} s: {trace.stop_reason}", file=out)
    print(f"{'metric':<24}{'value':>12}  {'limit':>10}  result", file=out)
    for row in result.rows:
        if row.limit is None:
            limit, verdict = "", "info"
        else:
            limit = ("yes" if row.name == "completed" else f"≤ {row.limit:g} {row.unit}".strip())
            verdict = "pass" if row.passed else "FAIL"
            if row.name in sc.expect_fail:
                verdict += " (expected)" if not row.passed else " (was expected to fail)"
        print(f"{row.name:<24}{_format_value(row):>12}  {limit:>10}  {verdict}", file=out)
    if sc.expect_fail:
        print(f"this scenario reproduces a failure: {', '.join(sc.expect_fail)} must fail", file=out)
    print(f"verdict: {'PASS' if result.passed else 'FAIL'}", file=out)


def scenario_names() -> list[str]:
    """Names of the scenario scripts in ``scenarios/``."""
    return sorted(p.stem for p in scenarios_dir().glob("*.py") if not p.stem.startswith("_"))


def load_scenario(name: str) -> Scenario:
    """The ``SCENARIO`` of ``scenarios/<name>.py``."""
    path = scenarios_dir() / f"{name}.py"
    if not path.exists():
        raise InvpendError(f"no scenario named {name!r}; see `invpend list` ({', '.join(scenario_names())})")
    spec = importlib.util.spec_from_file_location(f"invpend_scenario_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    scenario = getattr(module, "SCENARIO", None)
    if not isinstance(scenario, Scenario):
        raise InvpendError(f"{path}: defines no SCENARIO")
    return scenario


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """The options every scenario takes, from the command line or its script."""
    parser.add_argument("--plant", help="run on this plant (shipped name or path to a .toml)")
    parser.add_argument("--duration", type=float, help="simulated time [s]")
    parser.add_argument("--seed", type=int, help="seed of the sensor noise")
    parser.add_argument("--json", metavar="PATH", help="also write the verdict as JSON ('-' for stdout)")
    parser.add_argument("--rrd", metavar="PATH", help="record the run to a Rerun .rrd file")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --rrd file")
    parser.add_argument("--rrd-every", type=int, default=1, metavar="N", help="record every N-th sample (thinning)")


def run_from_args(scenario: Scenario, args) -> int:
    """Run with command-line overrides, print the verdict; 0 pass, 1 fail."""
    changes = {}
    if args.duration is not None:
        if not args.duration > 0:
            raise InvpendError(f"--duration must be > 0, got {args.duration:g}")
        changes["duration"] = args.duration
    if args.seed is not None:
        changes["seed"] = args.seed
    scenario = replace(scenario, **changes)
    plant = load_plant(args.plant) if args.plant else None
    if args.rrd:
        from invpend.record import Recorder  # rerun is imported only when recording

        with Recorder(args.rrd, overwrite=args.force, every=args.rrd_every) as recorder:
            result = run(scenario=scenario, plant=plant, recorder=recorder)
    else:
        result = run(scenario=scenario, plant=plant)
    if args.json == "-":
        print(json.dumps(result.to_json(), indent=2))
    else:
        print_result(result)
        if args.json:
            Path(args.json).write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")
    return 0 if result.passed else 1


def main(scenario: Scenario, argv: list[str] | None = None) -> None:
    """Entry point of a scenario script: ``python scenarios/NAME.py [options]``."""
    parser = argparse.ArgumentParser(prog=f"{scenario.name}.py", description=scenario.summary)
    add_run_options(parser)
    args = parser.parse_args(argv)
    try:
        code = run_from_args(scenario, args)
    except InvpendError as exc:
        print(f"{scenario.name}: error: {exc}", file=sys.stderr)
        code = 2
    sys.exit(code)
