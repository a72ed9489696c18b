"""The ``invpend`` command line.

Exit codes: 0 success (the models agree and the plant is controllable, the
spec holds, the fit converged), 1 a negative verdict, 2 bad input (one line
on stderr, no traceback), 130 interrupted (Ctrl-C; what was written is kept).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings

import numpy as np

from invpend.argtypes import Parser
from invpend.errors import Interrupted, InvpendError
from invpend.params import Plant, load_plant, parse_number, plant_names
from invpend.reports import poles_line, print_comparison, print_validation

__all__ = ["main"]


def _parse_set(items: list[str]) -> dict[str, float]:
    changes, given = {}, {}
    for item in items:
        field, sep, value = item.partition("=")
        field = field.strip()
        if field in given:
            raise InvpendError(f"--set {item!r}: {field} is already given by --set {given[field]!r}; give each field once")
        given[field] = item
        try:
            changes[field] = parse_number(value)
        except ValueError:
            raise InvpendError(f"--set {item!r}: expected FIELD=NUMBER, e.g. motor.inductance=0.00018") from None
        if not sep:
            raise InvpendError(f"--set {item!r}: expected FIELD=NUMBER")
    return changes


def _need_display(what: str, instead: str) -> None:
    """Refuse ``what`` (a viewer window) on a Linux machine with no display, before anything runs."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InvpendError(f"{what}: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set); {instead}")


PHYSICS_STEPS = (1e-6, 1e-2)
"""The shortest and longest physics step a --timestep may give [s] (and a recording's sample period, which is
identify plant's step without one)."""

SAMPLES = 100
"""A sweep's random samples when --samples is not given."""


def _uncertain_option(parser) -> None:
    parser.add_argument("--uncertain", action="append", default=[], metavar="FIELD=RANGE",
                        help="declare a field of the plant uncertain over a range, replacing the plant file's, e.g. "
                             "force.gain=0.2x..1.2x or cart.viscous_friction=0..5 (repeatable, each field once): "
                             "what the robust designs and campaigns take")


def _json_option(parser, *, force: bool = False) -> None:
    """``--json [PATH]``: the command's result as JSON, to PATH or (no PATH, or '-') to standard output;
    with ``force``, also the command's ``--force`` (overwrite an existing --json file)."""
    from invpend.argtypes import output_path

    parser.add_argument("--json", nargs="?", const="-", metavar="PATH", type=output_path,
                        help="write the result as JSON to PATH ('-' or no PATH: standard output, instead of the text)")
    if force:
        parser.add_argument("--force", action="store_true", help="overwrite an existing --json file")


def _finite_json(value):
    """``value`` with every non-finite float written as its text ("nan", "inf", "-inf") by
    :func:`invpend.metrics.json_number`: JSON has no number for them (Python wrote ``Infinity``)."""
    from invpend.metrics import json_number

    if isinstance(value, float):
        return json_number(value)
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_json(v) for v in value]
    return value


def _write_json(target: str, command: str, data: dict, *, verdict: str | None = None, files=()) -> None:
    """The command's JSON to standard output ('-') or to the file (then its path is printed).

    Every command's JSON has one top-level shape: an object with ``command``, ``version`` (invpend's),
    ``verdict`` ("pass", "fail" or null when the command judges nothing) and ``files`` (the paths it
    wrote, besides the JSON itself), then the command's own fields.
    """
    from pathlib import Path

    import invpend

    text = json.dumps(_finite_json({"command": command, "version": invpend.__version__, "verdict": verdict,
                                    "files": [str(f) for f in files], **data}), indent=2, allow_nan=False)
    if target == "-":
        print(text)
        return
    from invpend.paths import written_whole

    try:
        with written_whole(target) as part:
            Path(part).write_text(text + "\n", encoding="utf-8")
    except OSError as exc:  # checked before the work; the disk may still be full
        raise InvpendError(f"--json {target}: cannot be written ({exc.strerror or exc})") from None
    print(f"wrote {target}")


def _set_option(parser, what: str = "change a plant value, in SI units, e.g. pendulum.mass=0.25") -> None:
    """``--set FIELD=VALUE`` (repeatable), read by :func:`_parse_set`."""
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help=f"{what} (repeatable)")


def add_verbosity(parser: argparse.ArgumentParser, *, top: bool = False) -> None:
    """``-q``/``-v``, before or after the sub-command (``invpend -q run …`` or ``invpend run … -q``)."""
    group = parser.add_mutually_exclusive_group()
    default = False if top else argparse.SUPPRESS  # a sub-command's own flag does not reset the top level's
    group.add_argument("-q", "--quiet", action="store_true", default=default,
                       help="print only the verdict, the files written and a web viewer's address (no tables, no "
                           "progress bar)")
    group.add_argument("-v", "--verbose", action="store_true", default=default,
                       help="also say, on standard error, how each run went: which loop ran it (compiled or "
                            "Python, and why) and its wall time")


class _OnlyResults:
    """Standard output under ``-q``: only the lines that carry a result ("verdict: …", "wrote …", "serving …")."""

    KEPT = ("verdict:", "wrote ", "serving ")

    def __init__(self, out):
        self.out, self._partial = out, ""

    def write(self, text: str) -> int:
        self._partial += text
        *lines, self._partial = self._partial.split("\n")
        for line in lines:
            if line.startswith(self.KEPT):
                self.out.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.out.flush()


def _with_verbosity(args, command):
    """Run ``command()`` under the output level asked for: ``-q`` filters standard output (not a
    ``--json -`` document), ``-v`` shows invpend's log (logger "invpend", level INFO) on standard error."""
    import contextlib
    import logging

    log = logging.getLogger("invpend")
    with contextlib.ExitStack() as stack:
        if getattr(args, "verbose", False):
            handler = logging.StreamHandler(sys.stderr)
            handler.setFormatter(logging.Formatter("invpend: %(message)s"))
            log.addHandler(handler)
            log.setLevel(logging.INFO)
            stack.callback(log.removeHandler, handler)
        if getattr(args, "quiet", False) and getattr(args, "json", None) != "-":
            stack.enter_context(contextlib.redirect_stdout(_OnlyResults(sys.stdout)))
        return command()


def _verdict(ok: bool) -> str:
    return "pass" if ok else "fail"


def _check_json(args) -> None:
    """Refuse a --json PATH that cannot be written (or exists, unless --force), before the work."""
    if args.json and args.json != "-":
        check_output("--json", args.json, overwrite=args.force)


def _cmd_validate(args) -> int:
    """Exit 0 when the models agree and the plant is controllable, 1 when either fails, 2 on bad input."""
    from invpend.sim import steps_in
    from invpend.validate import validate  # heavy imports only when needed

    if args.against:
        from invpend.published import compare, load_published

        if args.all:
            raise InvpendError("validate: --against compares one PLANT, not --all")
        for option, value, why in (("--about", args.about, "the published file declares its operating point"),
                                   ("--timestep", args.timestep, "it compares matrices, it runs no physics step"),
                                   ("--nonlinear-timestep", args.nonlinear_timestep, "it runs no nonlinear model")):
            if value is not None:
                raise InvpendError(f"{option}: not used with --against ({why})")
        published = load_published(args.against)
        if args.plant:
            plant = load_plant(args.plant)
        else:
            try:
                plant = load_plant(published.plant)
            except InvpendError as exc:
                raise InvpendError(f"{args.against}: plant: {exc}") from None
        plant = plant.with_values(_parse_set(args.set))
        _distinct_outputs(_json_output(args), [("the published-matrices file", args.against),
                                               ("the plant file", plant.path)])
        _check_json(args)
        if args.plant:
            try:
                same = os.path.samefile(load_plant(published.plant).path, plant.path)
            except (InvpendError, OSError):  # the file's plant is none the tool can load
                same = False
            if not same:
                warnings.warn(f"{args.against}: published for plant {published.plant!r}; compared here with "
                              f"{args.plant} (PLANT), as asked")
        comparison = compare(published, plant)
        if args.json != "-":
            print_comparison(comparison)
        if args.json:
            _write_json(args.json, "validate", comparison.to_json(), verdict=_verdict(comparison.agree))
        return 0 if comparison.agree else 1
    if args.all == bool(args.plant):
        raise InvpendError("validate: give one PLANT or --all")
    about = args.about or "upright"
    timestep = 1e-3 if args.timestep is None else args.timestep
    nonlinear_timestep = 1e-4 if args.nonlinear_timestep is None else args.nonlinear_timestep
    duration = 1.0  # of the nonlinear run [s]
    try:
        steps_in(duration, nonlinear_timestep)
    except InvpendError:
        raise InvpendError(f"--nonlinear-timestep: {nonlinear_timestep:g} s does not divide the {duration:g} s run "
                           "into whole steps (e.g. 0.0001, 0.0002, 0.0005, 0.001)") from None
    names = plant_names() if args.all else [args.plant]
    changes = _parse_set(args.set)
    plants: list[Plant] = [load_plant(name).with_values(changes) for name in names]
    _distinct_outputs(_json_output(args), [("the plant file", p.path) for p in plants])
    _check_json(args)
    reports = []
    for i, plant in enumerate(plants):
        report = validate(plant, about, timestep=timestep, duration=duration, nonlinear_timestep=nonlinear_timestep)
        reports.append(report)
        if args.json != "-":
            if i:
                print("\n" + "-" * 72 + "\n")
            print_validation(report, named=args.all)
    ok = all(r.ok for r in reports)
    if args.json:
        data = {"plants": [r.to_json() for r in reports]} if args.all else reports[0].to_json()
        _write_json(args.json, "validate", data, verdict=_verdict(ok))
    return 0 if ok else 1


def _cmd_identify_motor(args) -> int:
    from invpend.identify import fit_motor, read_bench_csv
    from invpend.params import _check_number, field_spec

    for field in ("inductance", "gear_ratio", "pinion_radius", "voltage_limit"):  # the [motor] block's, as a plant file
        if getattr(args, field) is not None:  # holds them
            _check_number("--" + field.replace("_", "-"), f"motor.{field}", getattr(args, field), field_spec(f"motor.{field}"))
    _distinct_outputs(_json_output(args), [("the bench data", args.data)])
    _check_json(args)
    fit = fit_motor(read_bench_csv(args.data), spin_down_tau=args.spin_down_tau, spin_down_from=args.spin_down_from,
                    inductance=args.inductance)
    if args.json:
        def est(e):
            return {"value": e.value, "stderr": e.stderr, "ci95": [e.low, e.high], "unit": e.unit}

        _write_json(args.json, "identify motor", {
            "rows": fit.rows, "resistance": est(fit.resistance), "back_emf_constant": est(fit.back_emf_constant),
            "coulomb_friction": est(fit.coulomb), "viscous_friction": est(fit.viscous), "rotor_inertia": fit.inertia,
            "inductance": fit.inductance, "condition": fit.condition, "correlation": fit.correlation,
            "residual_rms": fit.residual_rms, "physical": fit.physical, "warnings": fit.warnings,
            "toml": fit.toml(gear_ratio=args.gear_ratio, pinion_radius=args.pinion_radius,
                             voltage_limit=args.voltage_limit)}, verdict=_verdict(fit.physical))
        if args.json == "-":
            return 0 if fit.physical else 1
    print(f"{args.data}: {fit.rows} rows; V = R·i + Ke·ω, residual RMS {fit.residual_rms:.3g} V, "
          f"condition {fit.condition:.3g}, corr(i, ω) = {fit.correlation:.2f}")
    print(f"  R  (resistance)        {fit.resistance.text()}")
    print(f"  Ke (= Kt)              {fit.back_emf_constant.text()}")
    print(f"  F  (Coulomb friction)  {fit.coulomb.text()}")
    print(f"  B  (viscous friction)  {fit.viscous.text()}")
    if fit.inertia is not None:
        print(f"  J  (rotor inertia)     {fit.inertia:.4g} kg·m² (from the spin-down)")
    for warning in fit.warnings:
        print(f"warning: {warning}")
    print()
    print(fit.toml(gear_ratio=args.gear_ratio, pinion_radius=args.pinion_radius, voltage_limit=args.voltage_limit), end="")
    print("verdict: " + ("a physical motor" if fit.physical else f"not a physical motor ({fit.refusal})")
          + (f", {len(fit.warnings)} warning{'s' if len(fit.warnings) > 1 else ''}" if fit.warnings else ""))
    return 0 if fit.physical else 1  # a negative R or Ke: a negative verdict on the data


def _cmd_identify_plant(args) -> int:
    """Fit, then write the fitted plant file; 1 (nothing written) when the fit has not converged, unless --force."""
    import tempfile
    from pathlib import Path

    from invpend.fit_plant import INTERVALS, fit_plant, read_recording, write_fitted_plant
    from invpend.params import PlantError

    plant = load_plant(args.plant)
    if plant.path is None:
        raise InvpendError("identify plant: --plant must name a plant file")
    fields, starts, given = [], {}, {}
    for item in args.fit:
        field, sep, start = item.partition("=")
        field = field.strip()
        if field in given:
            raise InvpendError(f"--fit {item!r}: {field} is already given by --fit {given[field]!r}; give each field once")
        given[field] = item
        try:
            plant.value(field)
        except PlantError:
            raise InvpendError(f"--fit {item!r}: no plant field {field!r} in {plant.path}") from None
        fields.append(field)
        if sep:
            try:
                starts[field] = parse_number(start)
                plant.with_values({field: starts[field]})
            except ValueError:
                raise InvpendError(f"--fit {item!r}: expected FIELD or FIELD=START, e.g. cart.viscous_friction=1.0") from None
            except PlantError as exc:
                why = str(exc).rpartition(f"{field}: ")[2] or str(exc)
                raise InvpendError(f"--fit {item!r}: the starting value {why}") from None
    plant = plant.with_values(starts)
    if args.out == "-":  # as --csv - and --rrd - are: standard output carries the report (or --json -)
        raise InvpendError("--out -: the fitted plant is written to a file, not to standard output; give its path, "
                           "e.g. --out fitted.toml")
    out = Path(args.out) if args.out else Path(f"{Path(plant.path).stem}-fitted.toml")
    _distinct_outputs([(f"--out {out}", out)] + _json_output(args), [("the input recording", args.recording),
                                                                     ("the starting plant file", plant.path)])
    _check_json(args)
    if out.is_dir():
        raise InvpendError(f"--out {out}: is a folder; give the path of the plant file to write")
    if out.exists() and not args.force:
        raise InvpendError(f"--out {out}: exists; refusing to overwrite it (use --force)")
    folder = out.parent
    if not folder.is_dir():
        why = "is a file" if folder.exists() else "does not exist"
        raise InvpendError(f"--out {out}: folder {folder} {why}")
    try:  # can the file be written there? (checked before the fit, which takes a while)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise InvpendError(f"--out {out}: cannot write in {folder}: {exc.strerror}") from None
    recording = read_recording(args.recording)
    shortest, longest = PHYSICS_STEPS
    if recording.period < shortest:
        raise InvpendError(f"{args.recording}: the sample period, {recording.period:g} s, is shorter than the shortest "
                           f"physics step, {shortest:g} s; check that column t is in seconds")
    own = recording.timestep  # the physics step the file names (an invpend trace or recording), or None
    if recording.period > longest and args.timestep is None and own is None:
        raise InvpendError(f"{args.recording}: the sample period, {recording.period:g} s, is longer than the longest "
                           f"physics step, {longest:g} s; give --timestep S, a step that divides it (e.g. 0.001)")
    h = args.timestep or own or recording.period
    if abs(recording.period / h - round(recording.period / h)) > 1e-6:
        raise InvpendError(f"--timestep {h:g}: must divide the recording's sample period, {recording.period:g} s")
    fit = fit_plant(recording, plant, fields, timestep=h, max_evaluations=args.max_evaluations)
    write = fit.converged or args.force
    if write:
        write_fitted_plant(fit, Path(plant.path), out, args.recording)
    if args.json:
        _write_json(args.json, "identify plant", {
            "fields": {f: {"start": s0, "value": v, "ci95": [lo, hi]} for f, s0, v, lo, hi in
                       zip(fit.fields, fit.start, fit.value, fit.low, fit.high)},
            "residual_before": fit.residual_before, "residual_after": fit.residual_after, "rms_x": fit.rms_x,
            "rms_theta": fit.rms_theta, "converged": fit.converged, "problems": list(fit.problems),
            "intervals": INTERVALS, "written": str(out) if write else None},
            verdict=_verdict(fit.converged), files=[out] if write else [])
        if args.json == "-":
            return 0 if write else 1
    print(f"{args.recording}: {len(recording.t)} samples over {recording.t[-1]:g} s; fitting {', '.join(fields)} "
          f"of {plant.name} by MuJoCo rollouts at a {h:g} s physics step"
          + ("" if args.timestep is not None else " (the recording's own)" if own is not None else
             " (the sample period; --timestep S for a finer one, e.g. the one the run that wrote a trace used)"))
    print(f"{'field':<28}{'start':>12}{'fitted':>12}   95 % interval")
    for f, s0, v, lo, hi in zip(fit.fields, fit.start, fit.value, fit.low, fit.high):
        print(f"{f:<28}{s0:>12.5g}{v:>12.5g}   {lo:.5g} … {hi:.5g}")
    print(f"(95 % intervals: {INTERVALS})")
    ratio = f"{fit.residual_before / fit.residual_after:.0f}× smaller" if fit.residual_after > 0 else "exact"
    print(f"residual (RMS, scaled): {fit.residual_before:.3g} before, {fit.residual_after:.3g} after "
          f"({ratio}); misfit x {fit.rms_x:.2g} m, θ {fit.rms_theta:.2g} rad")
    if not fit.converged:
        print(f"warning: the fit is not one to trust: {'; '.join(fit.problems)}. Try other starting values "
              "(FIELD=START), fewer fields or a longer, richer recording.")
    print("verdict: " + ("fitted" if fit.converged else f"not converged ({'; '.join(fit.problems)})"))
    if not write:
        print(f"not written: {out} (use --force to write it anyway)")
        return 1
    print(f"wrote {out}")
    return 0


def sweep_json(name: str, nominal: Plant, s: dict) -> dict:
    """A sweep's summary as JSON (its non-finite numbers written as text by :func:`_write_json`, as a run's are)."""
    worst = s["worst"]
    return {"scenario": name, "plant": nominal.name, "samples": s["samples"], "passed": s["passed"],
            "rate": s["rate"], "rate_ci95": list(s["rate_ci95"]), "invalid": s["invalid"],
            "influence": [{"field": f, "pass_rate_spread": spread, "pass_rates": [float(r) for r in rates]}
                          for f, spread, rates in s["influence"]],
            "spread": {k: {"min": a, "median": b, "max": c} for k, (a, b, c) in s["spread"].items()},
            "worst": None if worst is None else dict(worst)}


def _cmd_sweep(args) -> int:
    """``invpend sweep``: run, write ``results.csv``, ``summary.txt``, ``scatter.png``, ``worst.rrd``.

    Returns 0 when every sample is valid and passes, 1 otherwise. Every input and the output folder are
    checked before any sample runs; the samples finished are written also when a later one fails
    (one line, exit 2) or Ctrl-C stops the sweep (exit 130).
    """
    import functools
    from pathlib import Path

    from tqdm import tqdm

    from invpend.batch import batched_sweep
    from invpend.catalogue import load_scenario, scenario_path
    from invpend.plots import scatter_png
    from invpend.reports import sweep_summary_lines
    from invpend.sampling import (
        grid_samples,
        parse_grid,
        parse_vary,
        refuse_repeated_fields,
        samples_for,
    )
    from invpend.sweep import (
        OUTPUTS,
        SampleFailed,
        check_out_folder,
        dask_executor,
        judged_on,
        local_executor,
        make_out_folder,
        record_worst,
        run_sweep,
        scenario_for_samples,
        write_rows,
    )
    from invpend import sweep as sweep_module
    from invpend.metrics import FIGURES
    from invpend.sim import check_length
    from invpend.sweep_stats import is_valid, summarise

    scenario = load_scenario(args.scenario)
    # workers load it by ref: a name, or the absolute path of a user's script; it is shown by its name
    name, ref = scenario.name, str(scenario_path(args.scenario)) if args.scenario.endswith(".py") else args.scenario
    plant_ref = args.plant or scenario.plant
    nominal = load_plant(plant_ref)
    if args.set:  # the changed plant itself goes to the workers: its file no longer says what it is
        plant_ref = nominal = nominal.with_values(_parse_set(args.set))
    elif nominal.path:
        plant_ref = str(nominal.path)
    if args.dask and args.workers is not None:
        raise InvpendError(f"--workers {args.workers}: with --dask the scheduler's workers run the samples (as many as "
                           "were started); give --workers without --dask")
    if args.dask_timeout is not None and not args.dask:
        raise InvpendError(f"--dask-timeout {args.dask_timeout:g}: waits for a Dask scheduler; give --dask ADDRESS with it")
    refuse_repeated_fields(args.vary, args.grid)
    if args.vary and args.grid:
        raise InvpendError("sweep: --vary (random samples) and --grid (a grid) do not mix; give one or the other")
    if not (args.vary or args.grid):
        raise InvpendError("sweep: give --vary FIELD=SPEC ... (random samples) or --grid FIELD=a..b:n (a grid)")
    if args.grid and args.samples is not None:
        raise InvpendError(f"--samples {args.samples}: a --grid makes its own samples (the product of its counts); "
                           "give --samples with --vary")
    axes = [parse_grid(g, nominal) for g in args.grid]
    dims = [parse_vary(v, nominal) for v in args.vary]
    varied = {f for f, _ in axes} | {d.field for d in dims}
    if nominal.motor is not None and varied & {"motor.torque_constant", "motor.back_emf_constant"}:
        warnings.warn("sweep: MuJoCo's dcmotor uses one motor constant K = √(Kt·Ke) for torque and back-EMF: a "
                      "sample whose Kt and Ke differ runs with K for both (invpend validate --set shows how far that "
                      "is from the analytic model)", stacklevel=1)
    out = Path(args.out or f"sweep-{name}")
    check_out_folder(out, args.force)
    if args.json and args.json != "-":
        from invpend.sweep import OUTPUTS

        _distinct_outputs([(f"the sweep's {out / name}", out / name) for name in OUTPUTS]
                          + [(f"--json {args.json}", args.json)], _inputs(args, args.scenario))
    _check_json(args)
    if args.grid:
        samples, fields = grid_samples(axes, args.seed), [f for f, _ in axes]
    else:  # drawn after the checks: the Latin hypercube loads scipy.stats (0.6 s)
        samples, fields = samples_for(dims, args.samples or SAMPLES, args.seed), [d.field for d in dims]
        combinations = math.prod(len(d.values) for d in dims) if all(d.kind == "choice" for d in dims) else 0
        if 0 < combinations < len(samples):
            warnings.warn(f"sweep: every --vary is a list of values, {combinations} combination"
                          f"{'s' if combinations > 1 else ''} in all: the {len(samples)} samples repeat them, and the "
                          "pass rate's interval counts each repeat as another plant (they differ only in their "
                          "noise seed); --samples N runs fewer")
    as_run = scenario_for_samples(ref, args.duration)  # bad scenario input fails here, before any worker
    if args.duration is not None:
        try:
            check_length(as_run.duration, as_run.control_period)
        except InvpendError as exc:  # its messages begin with "duration"
            raise InvpendError(f"--{exc}") from None
    if as_run.sample_checks is None and not judged_on(as_run):
        warnings.warn(f"sweep: {name} bounds none of a run's figures and has no per-sample checks (its verdict "
                      "needs whole campaigns): a sample passes when its run completes", stacklevel=1)

    # Batched in this process (rollout threads, compiled callback) when the scenario is linear; else a pool or Dask.
    batched = "--dask given" if args.dask else "--no-batch given" if args.no_batch else \
        batched_sweep(ref, plant_ref, args.duration, args.workers)
    if not isinstance(batched, str):
        threads = f"{batched.threads} thread{'s' if batched.threads != 1 else ''}"
        desc, close = f"sweep {name} (batched, {threads})", lambda: None
    elif args.dask:
        desc, (executor, close) = f"sweep {name}", dask_executor(args.dask, args.dask_timeout or 5.0)
    else:
        desc, executor = f"sweep {name}", local_executor(args.workers)
        close = functools.partial(executor.shutdown, cancel_futures=True)
    with sweep_module.later_interrupts_ignored():  # a second Ctrl-C (or a terminal's repeat) keeps what finished
        rows, interrupted, failure = [], False, None
        created = not out.exists()
        try:
            make_out_folder(out)
            with tqdm(total=len(samples), desc=desc, unit="sample", disable=args.quiet) as bar:
                if isinstance(batched, str):
                    rows, interrupted = run_sweep(ref, plant_ref, samples, executor, duration=args.duration,
                                                  progress=bar)
                else:
                    rows, interrupted = batched.run(samples, progress=bar)
        except SampleFailed as exc:
            rows, failure = exc.rows, exc
        finally:
            try:
                close()
            except KeyboardInterrupt:  # a second Ctrl-C while the running samples finish: keep what we have
                interrupted = True
        if not rows and (interrupted or failure is not None):  # nothing to keep: an earlier sweep's results stay
            if created:
                out.rmdir()
            left = "" if created else f"; {out} is as it was"
            if failure is not None:
                raise InvpendError(f"{failure}; the sweep stopped before any sample finished: nothing written{left}")
            raise Interrupted(f"interrupted before any sample finished: nothing written{left}")
        write_rows(rows, out / "results.csv", fields)
        summary = summarise(rows, fields)
        lines = sweep_summary_lines(name, nominal, summary, interrupted or failure is not None, len(samples),
                                    variant=scenario.variants[0].label if scenario.variants else "",
                                    expect_fail=scenario.expect_fail)
        valid = [r for r in rows if is_valid(r)]
        record = valid and not interrupted and failure is None
        written = [out / "results.csv", out / "summary.txt"] + ([out / "scatter.png"] if rows else []) \
            + ([out / "worst.rrd"] if record else [])
        lines.append("files: " + ", ".join(str(f) for f in written))
        (out / "summary.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
        for stale in set(out / f for f in OUTPUTS) - set(written):  # left by an earlier sweep (--force)
            stale.unlink(missing_ok=True)
        stopped = interrupted or failure is not None
        passed = bool(rows) and summary["passed"] == len(rows) and not stopped
        if args.json != "-":
            print("\n".join(lines[:-1]))  # the files are said as they are written, below
            verdict = "INCOMPLETE" if stopped else "PASS" if passed else "FAIL"
            invalid = f"{summary['invalid']} invalid, not counted" if summary["invalid"] else ""
            print(f"verdict: {verdict} ({summary['passed']} of {summary['samples']} {'valid ' if invalid else ''}"
                  "samples pass" + "".join(f"; {s}" for s in (invalid, f"{len(rows)} of {len(samples)} ran" if stopped
                                                             else "") if s) + ")")
        if args.json:
            _write_json(args.json, "sweep", sweep_json(name, nominal, summary), files=written,
                        verdict=_verdict(passed))
        if rows:
            top = [item[0] for item in summary["influence"][:2]] or fields[:2]
            bounded = {row.name: (row.limit, row.at_least) for row in scenario.spec.check(dict.fromkeys(FIGURES, 0.0))
                       if row.limit is not None}
            scatter_png(rows, top[0], top[1] if len(top) > 1 else None, out / "scatter.png",
                        nominal={f: nominal.value(f) for f in fields}, limits=bounded, title=lines[0])
    if failure is not None:
        raise InvpendError(f"{failure}; the sweep stopped, {len(rows)} finished sample{'s' if len(rows) != 1 else ''} "
                           f"written to {out / 'results.csv'}")
    if interrupted:
        raise Interrupted(f"interrupted: {len(rows)} of {len(samples)} samples finished, written to {out / 'results.csv'} "
                          "(the same command with --force starts the sweep again)")
    if record:
        record_worst(ref, args.duration, plant_ref, summary["worst"], fields, out / "worst.rrd")
    if args.json != "-":
        for path in written:
            print(f"wrote {path}")
    return 0 if passed else 1


def _cmd_run(args) -> int:
    from invpend.catalogue import load_scenario

    return run_from_args(load_scenario(args.name), args)


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """The options every scenario takes, from the command line or its script."""
    from invpend.argtypes import nonneg_int, output_path, positive_float, positive_int

    parser.add_argument("--plant", help="run on this plant (shipped name or path to a .toml)")
    _set_option(parser, "change a plant value for this run, in SI units, e.g. pendulum.mass=0.25")
    _uncertain_option(parser)
    parser.add_argument("--duration", type=positive_float,
                        help="simulated time [s], a whole number of control periods (for every variant; default: the "
                             "scenario's)")
    parser.add_argument("--seed", type=nonneg_int,
                        help="seed of the sensor noise (a whole number >= 0; default: the scenario's)")
    _json_option(parser)
    parser.add_argument("--rrd", metavar="PATH", type=output_path,
                        help="record the run to a Rerun .rrd file (one file per variant: PATH-LABEL.rrd)")
    parser.add_argument("--plot", metavar="PATH", type=output_path,
                        help="draw the run as a scope figure, x, θ and u over time (.png, .svg or .pdf; one per "
                             "variant: PATH-LABEL.png)")
    parser.add_argument("--csv", metavar="PATH", type=output_path,
                        help="write the trace as CSV with a header of names and units (one per variant)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --rrd, --json, --plot or --csv file")
    parser.add_argument("--rrd-every", type=positive_int, metavar="N",
                        help="record every N-th sample (thinning; with --rrd or a live viewer)")
    live = parser.add_mutually_exclusive_group()
    live.add_argument("--spawn", action="store_true",
                      help="start a Rerun viewer and stream the run to it as it runs (with or without --rrd)")
    live.add_argument("--connect", metavar="URL",
                      help="stream the run to a Rerun viewer or server already running, e.g. "
                           "rerun+http://127.0.0.1:9876/proxy")
    live.add_argument("--serve", action="store_true",
                      help="host a web viewer (gRPC on port 9876, the page on 9090; Rerun's servers listen on "
                           "every interface of this machine), print its localhost address, stream the run to it "
                           "and keep serving until Ctrl-C")
    parser.add_argument("--realtime", action="store_true",
                        help="pace the simulation to the wall clock, to watch it at the rig's speed (the trace "
                             "is the same)")


def _variant_path(path: str, label: str, single: bool):
    """PATH itself for a single run, else PATH-LABEL.SUFFIX with the label's :func:`slug`."""
    from pathlib import Path

    p = Path(path)
    if single or not label:
        return p
    return p.with_name(f"{p.stem}-{slug(label)}{p.suffix or '.rrd'}")


def slug(label: str) -> str:
    """A variant label as a file-name part: "10°" → "10deg", "friction, ideal sensors" → "friction-ideal-sensors"."""
    import re

    return re.sub(r"[^0-9A-Za-z_.]+", "-", label.replace("°", "deg")).strip("-") or "variant"


def _variant_outputs(option: str, path, labels: list[str], overwrite: bool, suffixes: tuple[str, ...] = ()) -> dict:
    """One checked output path per variant label for ``option`` (empty without the option); with ``suffixes``,
    the file must end in one of them."""
    if not path:
        return {}
    from pathlib import Path

    if suffixes and Path(path).suffix.lower() not in suffixes:
        raise InvpendError(f"{option} {path}: the file must end in {' or '.join(suffixes)}")
    return {label: check_output(option, _variant_path(path, label, len(labels) == 1), overwrite=overwrite)
            for label in labels}


def _distinct_outputs(outputs: list[tuple[str, object]], inputs: list[tuple[str, object]] = ()) -> None:
    """Refuse two outputs that name one file (``(what, path)`` pairs, ``what`` as "--rrd a.rrd"): the second
    written would destroy the first; and an output that names one of the command's ``inputs`` (``(what,
    path)``, ``what`` as "the input recording"), even with --force: writing it would destroy what was read."""
    import os

    read = {os.path.realpath(path): what for what, path in inputs if path is not None}
    seen: dict[str, str] = {}
    for what, path in outputs:
        key = os.path.realpath(path)
        if key in read:
            raise InvpendError(f"{what}: is {read[key]}; give the output its own file")
        if key in seen:
            raise InvpendError(f"{what}: is also the file of {seen[key]}; give each output its own file")
        seen[key] = what


def _inputs(args, scenario=None) -> list[tuple[str, object]]:
    """The files a run or sweep reads that an output must not overwrite: its plant file and scenario script."""
    files = [(f"the plant file (--plant {args.plant})", load_plant(args.plant).path)] if getattr(args, "plant", None) \
        else []
    if scenario is not None and scenario.endswith(".py"):
        files.append((f"the scenario script {scenario}", scenario))
    return files


def _json_output(args) -> list[tuple[str, object]]:
    """The --json file as an output for :func:`_distinct_outputs` (none for standard output)."""
    return [(f"--json {args.json}", args.json)] if args.json and args.json != "-" else []


class _OutputsInterrupted(Interrupted):
    """Ctrl-C while the outputs were written, after the runs had finished."""


def _write_pictures(result, figures: dict, tables: dict, *, say: bool) -> None:
    """The scope figure and the CSV of each variant, where asked for, each written whole or not at all ("wrote
    PATH" once it is, with ``say``). Ctrl-C meanwhile: :class:`_OutputsInterrupted` naming what was written."""
    from invpend.paths import written_whole

    traces = {run.label: run.trace for run in result.runs}
    jobs = [(path, label, "figure") for label, path in figures.items()] + [(path, label, "csv") for label, path
                                                                        in tables.items()]
    written = []
    try:
        if figures:
            from invpend.scope import run_figures

            pictures = run_figures(result)
        for path, label, kind in jobs:
            if kind == "figure":
                with written_whole(path) as part:
                    pictures[label].savefig(part)
            else:
                traces[label].to_csv(path)
            written.append(path)
            if say:
                print(f"wrote {path}")
    except KeyboardInterrupt:
        left = [str(path) for path, _, _ in jobs[len(written):]]
        raise _OutputsInterrupted("interrupted while writing the outputs, after the run had finished"
                                  + (f"; written: {', '.join(map(str, written))}" if written else "")
                                  + f"; not written: {', '.join(left)}") from None


def check_output(option: str, path, *, overwrite: bool = True):
    """Refuse an output file that cannot be written, before anything runs (one line naming option and path).

    A file that does not exist yet is created and removed again, the only
    test that holds whoever runs it (root writes into a 0o500 folder); an
    existing one is opened for appending, which changes nothing.
    """
    from pathlib import Path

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


def _write_partial(exc: BaseException, figures: dict, tables: dict, name: str) -> list[str]:
    """The interrupted run's figure and CSV, of the samples taken up to the Ctrl-C, where they were asked for
    (a run watched live and stopped when seen enough); the paths written. A second Ctrl-C skips the rest."""
    from invpend.paths import written_whole
    from invpend.sim import RunInterrupted

    if not isinstance(exc, RunInterrupted) or not len(exc.trace):
        return []
    written = []
    try:
        if exc.label in tables:
            written.append(str(exc.trace.to_csv(tables[exc.label])))
        if exc.label in figures:
            with written_whole(figures[exc.label]) as part:
                exc.trace.plot(title=f"{name} {exc.label}".strip()).savefig(part)  # the stop line says Ctrl-C
            written.append(str(figures[exc.label]))
    except KeyboardInterrupt:
        pass
    return written


def _interrupted(exc: BaseException, recorders: dict, partial: list[str] = ()) -> Interrupted:
    """One line for a Ctrl-C: the simulated time reached, the recordings kept and the ``partial`` outputs
    written of the interrupted run.

    The time is the run's (RunInterrupted) or, stopped outside the loop, the
    last one recorded; without either the line says only "interrupted".
    """
    from invpend.sim import RunInterrupted

    created = [(label, r) for label, r in recorders.items() if r.created]
    where = "interrupted"
    if isinstance(exc, RunInterrupted) or created:
        label, t = (exc.label, exc.t) if isinstance(exc, RunInterrupted) else (created[-1][0], created[-1][1].t_end)
        where += f" at t = {t:.3f} s" + (f" of variant {label!r}" if label else "")
    created = [(label, r) for label, r in created if r.path is not None]  # a stream-only recorder keeps no file
    for what, paths in (("kept", [str(r.path) for _, r in created if r.interrupted]),
                        ("complete", [str(r.path) for _, r in created if not r.interrupted])):
        if paths:  # kept: cut short, ending with an "interrupted" event; complete: closed before the Ctrl-C
            where += f"; recording{'s' if len(paths) > 1 else ''} {what}: {', '.join(paths)}"
    if partial:
        where += f"; the samples taken, to the Ctrl-C: {', '.join(partial)}"
    return Interrupted(where)


def _draws_at_random(scenario, plant) -> bool:
    """Whether a seed matters to the scenario: a variant's sensors add noise, or its checks run a campaign."""
    from dataclasses import replace

    for sc in (scenario, *(replace(scenario, **dict(v.changes)) for v in scenario.variants)):
        sensors = sc.sensors(plant) if callable(sc.sensors) else sc.sensors
        if sensors.position.noise_std or sensors.angle.noise_std:
            return True
    return scenario.checks is not None


def _scenario_uses_uncertainty(name: str) -> bool:
    from invpend.catalogue import load_scenario

    try:
        return load_scenario(name).uses_uncertainty
    except InvpendError:
        return False


def run_from_args(scenario, args) -> int:
    """Run with command-line overrides, print the verdict; 0 pass, 1 fail.

    Every option is checked before anything runs (a refusal loses nothing);
    Ctrl-C raises :class:`~invpend.errors.Interrupted` once the recordings
    are closed, naming them.
    """
    from contextlib import ExitStack
    from dataclasses import replace

    from invpend.reports import print_result
    from invpend.runner import run_scenario
    from invpend.scenario import Variant
    from invpend.sim import check_length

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
    _check_json(args)
    if args.spawn:
        _need_display("--spawn", "stream to a web viewer with --serve, or record with --rrd")
    if args.rrd_every is not None and not (args.rrd or args.spawn or args.connect or args.serve):
        raise InvpendError(f"--rrd-every {args.rrd_every}: thins a recording; give --rrd PATH (or a live viewer) with it")
    rrd_paths = _variant_outputs("--rrd", args.rrd, labels, args.force, (".rrd",))
    figures = _variant_outputs("--plot", args.plot, labels, args.force, (".png", ".svg", ".pdf"))
    tables = _variant_outputs("--csv", args.csv, labels, args.force, (".csv",))
    _distinct_outputs([(f"{option} {p}", p) for option, paths in (("--rrd", rrd_paths), ("--plot", figures),
                                                                  ("--csv", tables)) for p in paths.values()]
                      + ([(f"--json {args.json}", args.json)] if args.json and args.json != "-" else []),
                      _inputs(args, getattr(args, "name", None)))
    plant = load_plant(args.plant) if args.plant else None
    user = _parse_set(args.set)
    if user:
        plant = (plant or load_plant(scenario.plant)).with_values(user)
        # the user's value wins over the scenario's own change of the same field (not over a variant's)
        scenario = replace(scenario, plant_changes=tuple((f, v) for f, v in scenario.plant_changes if f not in user))
    if args.seed is not None and not _draws_at_random(scenario, plant or load_plant(scenario.plant)):
        warnings.warn(f"--seed {args.seed}: {scenario.name} draws nothing at random (ideal sensors, no campaign): "
                      "the seed changes no run", stacklevel=1)
    if args.uncertain:
        if not scenario.uses_uncertainty:
            from invpend.catalogue import scenario_names

            users = [n for n in scenario_names() if _scenario_uses_uncertainty(n)]
            raise InvpendError(f"--uncertain: {scenario.name} does not use the plant's uncertainty (its runs would "
                               f"be the same); the scenarios that do: {', '.join(users)}")
        from invpend.params import with_uncertainty

        plant = with_uncertainty(plant or load_plant(scenario.plant), args.uncertain)
    made, server = {}, None
    try:
        with ExitStack() as stack:
            recorders = None
            stream, server = _live_target(args)
            if args.rrd or stream:
                from invpend.record import (
                    Recorder,  # rerun is imported only when recording or streaming
                )

                made = {label: Recorder(rrd_paths.get(label), overwrite=args.force, every=args.rrd_every or 1,
                                        stream_to=stream, chunk_seconds=0.1 if stream else 5.0)
                        for label in labels}

                def recorders(label):
                    return stack.enter_context(made[label])

            result = run_scenario(scenario=scenario, plant=plant, recorders=recorders, realtime=args.realtime)
        files = [*rrd_paths.values(), *figures.values(), *tables.values()]
        if args.json != "-":
            print_result(result, set_changes=user)
            for path in rrd_paths.values():
                print(f"wrote {path}")
        _write_pictures(result, figures, tables, say=args.json != "-")
        if args.json:
            from invpend.reports import result_notes

            _write_json(args.json, "run", {**result.to_json(), "set": user, "notes": result_notes(result)},
                        verdict=_verdict(result.passed), files=files)
    except _OutputsInterrupted:
        raise
    except (KeyboardInterrupt, Interrupted) as exc:
        raise _interrupted(exc, made, _write_partial(exc, figures, tables, scenario.name)) from None
    if server is not None:
        _serve_until_interrupted(server)
    return 0 if result.passed else 1


def _live_target(args):
    """``(URL to stream to, the web server hosting it)`` for --connect, --spawn or --serve; (None, None) without."""
    if not (args.connect or args.spawn or args.serve):
        return None, None
    from invpend.record import WebViewerServer, check_listening, spawn_viewer

    if args.connect:
        return check_listening(args.connect), None
    if args.spawn:
        return spawn_viewer(), None
    server = WebViewerServer()
    print(f"serving a web viewer at {server.address}", flush=True)
    return server.url, server


def _serve_until_interrupted(server) -> None:
    """Keep the web viewer's server up (the run is in it) until Ctrl-C, which then ends the command normally."""
    import time

    print("serving the run in the web viewer until Ctrl-C", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        server.close()


def scenario_script(scenario, argv: list[str] | None = None) -> int:
    """A scenario script's command line (``python scenarios/NAME.py [options]``): the options of ``invpend run``.

    Returns the exit code: 0 pass, 1 fail, 2 bad input (one line), 130 interrupted (one line).
    """
    parser = Parser(prog=f"{scenario.name}.py", description=scenario.summary,
                    epilog="Exit codes: 0 pass, 1 fail, 2 bad input, 130 interrupted (Ctrl-C).")
    add_run_options(parser)
    add_verbosity(parser, top=True)
    args = parser.parse_args(argv)
    return _exit_code(parser.prog, lambda: _with_verbosity(args, lambda: run_from_args(scenario, args)))


def _cmd_plot(args) -> int:
    """``invpend plot RECORDING.rrd --out PATH``: the scope figure of a recording, as ``run --plot`` draws it."""
    from invpend.scope import read_scope_data, scope_figure

    out = _variant_outputs("--out", args.out, [""], args.force, (".png", ".svg", ".pdf"))[""]
    _check_json(args)
    data, title, verdict = read_scope_data(args.recording)
    scope_figure(data, title=title, verdict=verdict).savefig(out)
    if args.json != "-":
        print(f"wrote {out}")
    if args.json:
        _write_json(args.json, "plot", {"recording": args.recording, "title": title, "recorded_verdict": verdict,
                                        "stop_reason": data.stop_reason}, files=[out])  # the run's, not plot's
    return 0


def _cmd_view(args) -> int:
    """``invpend view PLANT [--scenario NAME]``: MuJoCo's viewer with the controller in the loop, in real time."""
    from contextlib import ExitStack

    plant = load_plant(args.plant).with_values(_parse_set(args.set))
    _need_display("view", "MuJoCo's viewer needs a screen: run the scenario with --rrd, or --serve for a web viewer")
    scenario = None
    if args.scenario:
        from invpend.catalogue import load_scenario

        scenario = load_scenario(args.scenario)
    path = _variant_outputs("--rrd", args.rrd, [""], args.force, (".rrd",)).get("")
    from invpend.viewer import view

    with ExitStack() as stack:
        recorder = None
        if path is not None:
            from invpend.record import Recorder

            recorder = stack.enter_context(Recorder(path, overwrite=args.force))
        what = f"{args.scenario}'s controller" if scenario else "no controller (a free fall from 0.05 rad)"
        print(f"viewing {plant.name} with {what}; double-click a body, then Ctrl + right-drag to push it; "
              "close the window to stop", flush=True)
        trace = view(plant, scenario, duration=args.duration, recorder=recorder)
    t_end = float(trace.t[-1]) if len(trace) else 0.0
    print(f"ran {t_end:.2f} s" + (f"; stopped: {trace.stop_reason}" if trace.stop_reason else ""))
    if path is not None:
        print(f"wrote {path}")
    return 0


def _cmd_list(args) -> int:
    from invpend.catalogue import (
        summaries,  # read from the scripts' text: none of them runs
    )

    _check_json(args)
    scenarios = summaries()
    if args.json != "-":
        for name, summary in scenarios.items():
            print(f"{name:<24} {summary}")
    if args.json:
        _write_json(args.json, "list", {"scenarios": [{"name": n, "summary": s} for n, s in scenarios.items()]})
    return 0


def _cmd_plants(args) -> int:
    _check_json(args)
    plants = {name: load_plant(name) for name in plant_names()}
    if args.json != "-":
        for name, plant in plants.items():
            print(f"{name:<16} {plant.name}")
    if args.json:
        _write_json(args.json, "plants", {"plants": [{"name": n, "title": p.name, "path": str(p.path)}
                                                     for n, p in plants.items()]})
    return 0


def _cmd_show(args) -> int:
    """Every field with its unit and range, what follows from them, and the MuJoCo model compiled."""
    import mujoco

    from invpend.mjcf import build_model
    from invpend.model import linearize
    from invpend.params import field_names, field_spec, with_uncertainty

    plant = with_uncertainty(load_plant(args.plant).with_values(_parse_set(args.set)), args.uncertain)
    _check_json(args)
    say = print if args.json != "-" else (lambda *_a, **_k: None)
    data: dict = {"plant": plant.name, "plant_file": str(plant.path) if plant.path else None, "source": plant.source,
                  "fields": {}, "uncertainty": [], "derived": {}}
    say(f"{plant.name}" + (f"  [{plant.path}]" if plant.path else ""))
    say(f"source: {plant.source}")
    say(f"{'field':<28}{'value':>12}  {'unit':<16}plausible range")
    for dotted in field_names():
        section = dotted.rpartition(".")[0]
        if section and getattr(plant, section) is None:
            continue
        spec = field_spec(dotted)
        rod = dotted == "pendulum.inertia" and not plant.pendulum.inertia_given
        data["fields"][dotted] = {"value": plant.value(dotted), "unit": spec.unit, "low": spec.low, "high": spec.high,
                                  **({"default": "uniform rod, m·(2l)²/12"} if rod else {})}
        say(f"{dotted:<28}{plant.value(dotted):>12.6g}  {spec.unit:<16}{spec.text()}"
            + ("  (not in the file: a uniform rod's m·(2l)²/12, following mass and com_distance)" if rod else ""))
    if plant.uncertainty:
        from invpend.uncertainty import covers, norm_bounded, polytope

        say("uncertainty ([uncertainty] table and --uncertain; the true value lies in [low, high])")
        say(f"{'field':<28}{'nominal':>12}{'low':>12}{'high':>12}  unit")
        for r in plant.uncertainty:
            nominal = plant.value(r.field)
            inside = r.low <= nominal <= r.high  # outside: a stressed set, or a range left from a copied file's values
            data["uncertainty"].append({"field": r.field, "nominal": nominal, "low": r.low, "high": r.high,
                                        "unit": r.unit, "nominal_inside": inside})
            say(f"{r.field:<28}{nominal:>12.6g}{r.low:>12.6g}{r.high:>12.6g}  {r.unit}"
                + ("" if inside else "  <- the nominal is outside (a range for other values? 0.9x..1.1x follows it)"))
        poly = polytope(plant, 1e-3)
        model = norm_bounded(poly)
        cover = covers(model, poly)
        data["norm_bounded"] = {"vertices": len(poly.vertices), "covered": cover.covered,
                                "largest_delta": cover.largest_delta}
        say(f"  {len(poly.vertices)} vertices; norm-bounded model at h = 1 ms, upright: H {model.H.shape[0]}×"
            f"{model.H.shape[1]}, E {model.E.shape[0]}×{model.E.shape[1]}, "
            f"{'covers' if cover.covered else 'does NOT cover'} every vertex "
            f"(largest ‖Δ‖ = {cover.largest_delta:.6g}, residual {cover.largest_residual:.1e})")
    else:
        say("uncertainty: none declared (no [uncertainty] table, no --uncertain)")
    data["uncertainty_sets"] = {}
    for name, ranges in plant.uncertainty_sets:
        data["uncertainty_sets"][name] = [{"field": r.field, "low": r.low, "high": r.high, "unit": r.unit}
                                          for r in ranges]
        say(f"uncertainty set {name} ([uncertainty_sets.{name}]): the above with "
            + ", ".join(f"{r.field} {r.low:.6g}..{r.high:.6g} {r.unit}" for r in ranges))
    derived = data["derived"]
    if plant.motor is not None:
        mot = plant.motor
        derived.update({
            ("transmission Kg/r", "rad/m"): mot.transmission,
            ("reflected rotor inertia", "kg"): mot.reflected_mass,
            ("stall force at the limit", "N"): plant.largest_force,
            ("back-EMF damping", "N·s/m"): mot.torque_constant * mot.back_emf_constant * mot.transmission**2
            / mot.resistance,
            ("no-load speed at the limit", "m/s"): mot.voltage_limit / (mot.back_emf_constant * mot.transmission)})
    else:
        derived[("largest force", "N")] = plant.largest_force
    derived[("cart mass with rotor" if plant.motor is not None else "cart mass", "kg")] = plant.cart_mass_total
    derived[("input limit", plant.input_unit or "(force command)")] = plant.input_limit
    say("derived")
    for (name, unit), value in derived.items():
        say(f"  {name:<27}{value:.6g} {unit}")
    data["derived"] = {name: {"value": value, "unit": unit} for (name, unit), value in derived.items()}
    poles = np.sort_complex(np.linalg.eigvals(linearize(plant, "upright")[0]))
    data["state"], data["open_loop_poles_upright"] = list(plant.state_names), [[p.real, p.imag] for p in poles]
    say(f"  {'state':<27}[{', '.join(plant.state_names)}]")
    say(f"  {'open-loop poles, upright':<27}{poles_line(poles)}")
    try:
        model = build_model(plant)
    except ValueError as exc:  # MuJoCo's compiler refuses the model
        why = " ".join(str(exc).split())
        raise InvpendError(f"{plant.path or plant.name}: MuJoCo cannot compile this plant: {why}") from None
    data["mujoco"] = {"positions": model.nq, "actuator_states": model.na, "timestep": model.opt.timestep,
                      "version": mujoco.__version__}
    say(f"  {'MuJoCo model':<27}compiled: {model.nq} positions, {model.na} actuator states, "
        f"timestep {model.opt.timestep:g} s, MuJoCo {mujoco.__version__}")
    if args.json:
        _write_json(args.json, "show", data)
    return 0


class _Subcommand(Parser):
    """A sub-command's parser that may add its options on first use (``options(parser)``).

    Building the whole command line then imports only what the chosen
    sub-command needs: ``invpend --help`` and ``invpend list`` do not import
    the scenario runner (and the loop behind it) for ``run``'s options.
    """

    def __init__(self, *args, options=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._options = options
        add_verbosity(self)  # every sub-command takes -q/-v after it too

    def _add_options(self) -> None:
        if self._options is not None:
            options, self._options = self._options, None
            options(self)

    def parse_known_args(self, args=None, namespace=None):
        self._add_options()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self._add_options()
        return super().format_usage()

    def format_help(self) -> str:
        self._add_options()
        return super().format_help()


def _parser() -> argparse.ArgumentParser:
    parser = Parser(prog="invpend", description="invpend: a MuJoCo laboratory for the inverted pendulum on a DC-motor-driven cart.",
                    epilog="Exit codes: 0 success, 1 a negative verdict, 2 bad input, 130 interrupted (Ctrl-C).")
    import invpend

    parser.add_argument("--version", action="version", version=f"invpend {invpend.__version__}")
    add_verbosity(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Subcommand)

    from invpend.argtypes import positive_float

    def physics_step(text: str) -> float:
        """A physics timestep [s] from 1e-6 to 0.01 s."""
        value = positive_float(text)
        if not PHYSICS_STEPS[0] <= value <= PHYSICS_STEPS[1]:
            raise argparse.ArgumentTypeError(f"must be a physics step from {PHYSICS_STEPS[0]:g} to "
                                             f"{PHYSICS_STEPS[1]:g} s, got {text!r}")
        return value

    p = sub.add_parser("validate", help="analytic model against MuJoCo (linear, discrete, nonlinear); controllability",
                       epilog="Exit codes: 0 the models agree and the plant is controllable, 1 either fails "
                              "(the verdict line says which), 2 bad input.")
    p.add_argument("plant", nargs="?", help="shipped plant name or path to a plant .toml")
    p.add_argument("--all", action="store_true", help="every shipped plant")
    p.add_argument("--about", choices=("upright", "hanging"), help="operating point (default upright)")
    _json_option(p, force=True)
    _set_option(p, "override a plant value, e.g. motor.inductance=0.00018")
    p.add_argument("--timestep", type=physics_step, metavar="S",
                   help="physics step of the discrete check [s], 1e-6 to 0.01 (default 0.001)")
    p.add_argument("--nonlinear-timestep", type=physics_step, metavar="S",
                   help="physics step of the 1 s nonlinear run [s], 1e-6 to 0.01, dividing 1 s (default 0.0001)")
    p.add_argument("--against", metavar="FILE.toml",
                   help="compare matrices someone published (A, B, eigenvalues, K) with the tool's, entry by entry")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("run", help="run a scenario and print its verdict", options=add_run_options,
                       epilog="Exit codes: 0 the scenario's verdict is PASS, 1 FAIL, 2 bad input (one line; nothing "
                              "runs), 130 interrupted (Ctrl-C; the recordings are kept, complete up to the stop).")
    p.add_argument("name", help="scenario name (see `invpend list`)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("list", help="list the scenarios", epilog="Exit codes: 0 listed, 2 bad input.")
    _json_option(p, force=True)
    p.set_defaults(func=_cmd_list)

    from invpend.argtypes import output_path as _output_path

    p = sub.add_parser("plot", help="draw a recording (.rrd) as a scope figure, as `run --plot` does",
                       epilog="Exit codes: 0 written, 2 bad input (one line).")
    p.add_argument("recording", help="an .rrd file written by `invpend run --rrd`")
    p.add_argument("--out", required=True, metavar="PATH", type=_output_path, help="the figure (.png, .svg or .pdf)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out or --json file")
    _json_option(p)
    p.set_defaults(func=_cmd_plot)

    from invpend.argtypes import nonneg_float, nonneg_int, output_path, positive_int

    p = sub.add_parser("sweep", help="a scenario's controller on perturbed physics: how often its spec holds",
                       epilog="A sample outside the plant's physical range (a normal spread can reach any value) is "
                              "not run: it is written as invalid (valid = False, with the reason) and left out of "
                              "the pass rate. How the samples run: batched in this process, a few dozen at a time on "
                              "--workers threads (mujoco.rollout with the compiled control callback), when the "
                              "scenario's controller and estimator are linear (they have a program) and neither "
                              "--dask nor --no-batch is given; otherwise, and with INVPEND_PYTHON_LOOP=1, one by one "
                              "on a local process pool or on Dask. Both give the same rows. Exit codes: 0 every sample "
                              "is valid and passes, 1 otherwise, 2 on bad input, 130 on Ctrl-C (the finished samples "
                              "are written).")
    p.add_argument("scenario", help="scenario name (see `invpend list`)")
    p.add_argument("--vary", action="append", default=[], metavar="FIELD=SPEC",
                   help="a varied plant field: 0.8x..1.2x, 0.1..0.3, ±10%%, ±0.02 or a,b,c (repeatable, each "
                        "field once)")
    p.add_argument("--grid", action="append", default=[], metavar="FIELD=a..b:n",
                   help="a grid axis (one or two, each field once)")
    p.add_argument("--samples", type=positive_int, help=f"random samples of --vary (Latin hypercube; default {SAMPLES})")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed (>= 0) of the samples and of their noise (default 0)")
    p.add_argument("--plant", help="the nominal plant the controller is designed on (default: the scenario's)")
    _set_option(p, "change a value of the nominal plant (designed on and perturbed), in SI units, e.g. "
                   "pendulum.mass=0.25")
    p.add_argument("--duration", type=positive_float, help="simulated time per sample [s] (default: the scenario's)")
    p.add_argument("--workers", type=positive_int,
                   help="threads of a batched sweep, or local processes (default: one per core)")
    p.add_argument("--no-batch", action="store_true",
                   help="run the samples on the local process pool even when they could run batched")
    p.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://scheduler:8786")
    p.add_argument("--dask-timeout", type=positive_float, metavar="SECONDS",
                   help="how long to try reaching the --dask scheduler [s] (default 5)")
    p.add_argument("--out", type=output_path, metavar="FOLDER",
                   help="folder for results.csv, summary.txt, scatter.png, worst.rrd (default sweep-SCENARIO); "
                        "a folder holding an earlier sweep's results is refused unless --force")
    p.add_argument("--force", action="store_true", help="overwrite an earlier sweep's results in the --out folder")
    _json_option(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("identify", help="identify parameters from measurements",
                       epilog="Kinds: motor (bench rows), plant (a recorded trajectory); see `invpend identify KIND "
                              "--help`.")
    kinds = p.add_subparsers(dest="kind", required=True)
    m = kinds.add_parser("motor", help="DC motor from steady-state bench rows (CSV: voltage, current, speed)",
                         epilog="Exit codes: 0 a physical fit (R, Ke and J in a plant file's ranges), 1 not physical (the data's verdict), "
                                "2 bad input.")
    m.add_argument("data", help="CSV file with columns voltage [V], current [A], speed [rad/s]")
    m.add_argument("--spin-down-tau", type=positive_float, metavar="S",
                   help="spin-down time to 36.8 %% of the speed [s], > 0")
    m.add_argument("--spin-down-from", type=positive_float, metavar="W",
                   help="speed the spin-down starts at [rad/s], > 0 (default: the fastest row; needs --spin-down-tau)")
    m.add_argument("--inductance", type=nonneg_float, metavar="H", help="measured inductance [H], >= 0")
    m.add_argument("--gear-ratio", type=positive_float, default=1.0, help="for the [motor] block, > 0")
    m.add_argument("--pinion-radius", type=positive_float, help="for the [motor] block [m], > 0")
    m.add_argument("--voltage-limit", type=positive_float, help="for the [motor] block [V], > 0")
    _json_option(m, force=True)
    m.set_defaults(func=_cmd_identify_motor)
    q = kinds.add_parser("plant", help="fit plant fields so MuJoCo reproduces a recorded trajectory",
                         epilog="The fit has not converged when scipy's least_squares stops without meeting its "
                                "tolerances (evaluation budget spent, status 0) or a fitted value ends on its bound "
                                "(a factor 1000 from its start either way): the tool then says so, writes nothing "
                                "and exits 1, unless --force (write anyway, exit 0). Exit codes: 0 fitted and written, "
                                "1 not converged, 2 bad input, 130 interrupted.")
    q.add_argument("recording", help="CSV (t, voltage, x, theta) or an .rrd written by invpend")
    q.add_argument("--plant", required=True, help="the starting plant (shipped name or .toml)")
    q.add_argument("--fit", action="append", required=True, metavar="FIELD[=START]",
                   help="a plant field to fit, optionally with its first guess (repeatable, each field once)")
    q.add_argument("--out", type=output_path, help="where to write the fitted plant file (default PLANT-fitted.toml)")
    q.add_argument("--max-evaluations", type=positive_int, metavar="N",
                   help="budget of misfit evaluations of least_squares (max_nfev; default 100 per fitted field)")
    q.add_argument("--timestep", type=physics_step, metavar="S",
                   help="physics step of the rollouts [s], dividing the sample period (default the sample period); "
                        "a run's own trace replays exactly at the step it ran with (e.g. open_loop_step's 0.0001)")
    q.add_argument("--force", action="store_true",
                   help="overwrite --out, and write the fitted file even when the fit has not converged")
    _json_option(q)
    q.set_defaults(func=_cmd_identify_plant)

    p = sub.add_parser("view", help="MuJoCo's interactive viewer on a plant, a scenario's controller in the loop",
                       epilog="The model is built from the plant file; the controller runs at its control rate, "
                              "paced to the wall clock, and answers a push made with the mouse (double-click the "
                              "pendulum, then Ctrl + right-drag). Closing the window ends the run. Exit codes: 0 "
                              "viewed, 2 bad input.")
    p.add_argument("plant", help="shipped plant name or path to a plant .toml")
    p.add_argument("--scenario", metavar="NAME", help="whose controller runs (default: none, a free fall)")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="simulated time [s] (default: the scenario's; 60 s for a free fall)")
    _set_option(p)
    p.add_argument("--rrd", metavar="PATH", type=output_path, help="record the run to a Rerun .rrd file as well")
    p.add_argument("--force", action="store_true", help="overwrite an existing --rrd file")
    p.set_defaults(func=_cmd_view)

    p = sub.add_parser("plants", help="list the shipped plant files", epilog="Exit codes: 0 listed, 2 bad input.")
    _json_option(p, force=True)
    p.set_defaults(func=_cmd_plants)

    p = sub.add_parser("show", help="a plant's values with units and ranges, what follows from them, its MuJoCo model",
                       epilog="Exit codes: 0 shown, 2 bad input (a bad plant file or value, or a model MuJoCo "
                              "cannot compile).")
    p.add_argument("plant", help="shipped plant name or path to a plant .toml")
    _set_option(p, "override a plant value, e.g. motor.inductance=0.00018")
    _uncertain_option(p)
    _json_option(p, force=True)
    p.set_defaults(func=_cmd_show)
    return parser


def _one_line_warning(message, category, *_args, **_kwargs) -> str:
    return f"invpend: warning: {' '.join(str(message).split())}\n"  # a library's message over lines: one line


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _one_line_warning  # e.g. MuJoCo's (invpend.errors.MujocoWarning), as one line
    args = _parser().parse_args(argv)
    return _exit_code("invpend", lambda: _with_verbosity(args, lambda: args.func(args)))


def _exit_code(prog: str, command) -> int:
    """Run ``command()``; its code, or the user's failures as one line and their code (2 bad input, 130 Ctrl-C)."""
    try:
        return command()
    except InvpendError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a reader that stopped early (e.g. head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
