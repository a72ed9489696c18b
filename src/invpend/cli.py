"""The ``invpend`` command line.

Exit codes: 0 success (models agree, spec holds), 1 a negative verdict,
2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from invpend.argtypes import Parser
from invpend.errors import Interrupted, InvpendError
from invpend.params import Plant, load_plant, plant_names

__all__ = ["main"]


def _parse_set(items: list[str]) -> dict[str, float]:
    changes = {}
    for item in items:
        field, sep, value = item.partition("=")
        try:
            changes[field.strip()] = float(value)
        except ValueError:
            raise InvpendError(f"--set {item!r}: expected FIELD=NUMBER, e.g. motor.inductance=0.00018") from None
        if not sep:
            raise InvpendError(f"--set {item!r}: expected FIELD=NUMBER")
    return changes


def _print_block(title: str, names, A: np.ndarray, B: np.ndarray, fmt: str) -> None:
    """One ``[A | B]`` block with the state names on rows and columns."""
    print(title)
    print(" " * 10 + "".join(f"{n:>13}" for n in names) + " |" + f"{'u':>12}")
    for name, row_a, row_b in zip(names, A, B):
        cells = "".join(f"{fmt.format(v + 0.0):>13}" for v in row_a)  # + 0.0: no "-0"
        print(f"{name:<10}{cells} |{fmt.format(row_b[0] + 0.0):>12}")


def _poles_text(poles: np.ndarray) -> str:
    def one(z):
        if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
            return f"{z.real:.6g}"
        return f"{z.real:.6g}{z.imag:+.6g}j"

    return ", ".join(one(z) for z in poles)


def _print_report(report) -> None:
    plant = report.plant
    where = f"  [{plant.path}]" if plant.path else ""
    print(f"{plant.name}{where}")
    print(f"about {report.about}; state [{', '.join(plant.state_names)}]; input {plant.input_name}")
    n = report.A_analytic.shape[0]
    names = plant.state_names
    _print_block("[A | B] analytic (closed form)", names, report.A_analytic, report.B_analytic, "{:.5g}")
    _print_block("[A | B] MuJoCo (central differences of mj_forward)", names, report.A_mujoco, report.B_mujoco, "{:.5g}")
    _print_block("relative error (|difference| / largest entry of the row)", names,
                 report.rel_error_A, report.rel_error_B, "{:.1e}")
    tol = report.tolerances
    print(f"open-loop poles, analytic: {_poles_text(report.poles_analytic)}")
    print(f"open-loop poles, MuJoCo:   {_poles_text(report.poles_mujoco)}")
    print(f"controllability rank: {report.ctrb_rank} of {n}")
    print()
    ok = report.checks
    mark = {True: "ok  ", False: "FAIL"}
    print(f"{mark[ok['continuous A, B']]} continuous A, B: max relative error {report.max_rel_error:.1e} (tolerance {tol.linear:.0e})")
    print(
        f"{mark[ok['discrete Ad, Bd']]} discrete Ad, Bd (mjd_transitionFD, h = {report.timestep:g} s, implicitfast): "
        f"max relative error {report.discrete_rel_error:.1e} (tolerance {tol.discrete:.0e})"
    )
    print(
        f"{mark[ok['nonlinear x'] and ok['nonlinear theta']]} nonlinear, {np.rad2deg(report.nonlinear_initial_angle):g}° "
        f"from {report.about}, no input, {report.nonlinear_duration:g} s at h = {report.nonlinear_timestep:g} s: "
        f"max |Δx| = {report.nonlinear_x:.2e} m, max |Δθ| = {report.nonlinear_theta:.2e} rad "
        f"(tolerance {tol.position:g} m, {tol.angle:g} rad)"
    )
    print(f"{mark[ok['controllable']]} controllable")
    verdict = "analytic model and MuJoCo agree" if report.agree else "analytic model and MuJoCo DISAGREE"
    print(f"verdict: {verdict}")


def _print_comparison(comparison) -> None:
    pub = comparison.published
    print(f"{pub.name}  [{pub.path}]")
    print(f"against {comparison.plant.name}; published state [{', '.join(pub.state)}], "
          f"theta_sign {pub.theta_sign:+d}, about {pub.about}; mapped to the tool's convention")
    print(f"{'entry':<24}{'published':>12}{'tool, its values':>18}{'tool, plant file':>18}  likely cause")
    for e in comparison.entries:
        print(f"{e.what:<24}{e.published:>12.4g}{e.own:>18.4g}{e.corrected:>18.4g}  {e.cause or 'agrees'}")
    bad = [e for e in comparison.entries if not e.agrees]
    total = len(comparison.entries)
    print(f"{total - len(bad)} of {total} entries agree within 5 % with the tool's model at the publication's own "
          f"parameter values ('its values'); 'plant file' uses the corrected values of {comparison.plant.path}")
    print("verdict: " + ("the publication agrees with the tool" if not bad
                         else f"the publication DISAGREES with the tool in {len(bad)} entries"))


def _cmd_validate(args) -> int:
    from invpend.validate import validate  # heavy imports only when needed

    if args.against:
        from invpend.published import compare, load_published

        if args.all:
            raise InvpendError("validate: --against compares one PLANT, not --all")
        published = load_published(args.against)
        plant = load_plant(args.plant or published.plant).with_values(_parse_set(args.set))
        comparison = compare(published, plant)
        if args.json:
            print(json.dumps(comparison.to_json(), indent=2))
        else:
            _print_comparison(comparison)
        return 0 if comparison.agree else 1
    if args.all == bool(args.plant):
        raise InvpendError("validate: give one PLANT or --all")
    names = plant_names() if args.all else [args.plant]
    changes = _parse_set(args.set)
    plants: list[Plant] = [load_plant(name).with_values(changes) for name in names]
    reports = []
    for i, plant in enumerate(plants):
        report = validate(plant, args.about, timestep=args.timestep, nonlinear_timestep=args.nonlinear_timestep)
        reports.append(report)
        if not args.json:
            if i:
                print("\n" + "-" * 72 + "\n")
            _print_report(report)
    if args.json:
        data = [r.to_json() for r in reports]
        print(json.dumps(data if args.all else data[0], indent=2))
    return 0 if all(r.agree for r in reports) else 1


def _cmd_identify_motor(args) -> int:
    from invpend.identify import fit_motor, read_bench_csv

    fit = fit_motor(read_bench_csv(args.data), spin_down_tau=args.spin_down_tau, spin_down_from=args.spin_down_from,
                    inductance=args.inductance)
    if args.json:
        def est(e):
            return {"value": e.value, "stderr": e.stderr, "ci95": [e.low, e.high], "unit": e.unit}

        print(json.dumps({"rows": fit.rows, "resistance": est(fit.resistance),
                          "back_emf_constant": est(fit.back_emf_constant), "coulomb_friction": est(fit.coulomb),
                          "viscous_friction": est(fit.viscous), "rotor_inertia": fit.inertia,
                          "inductance": fit.inductance, "condition": fit.condition, "correlation": fit.correlation,
                          "residual_rms": fit.residual_rms, "warnings": fit.warnings}, indent=2))
        return 0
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
    return 0


def _cmd_identify_plant(args) -> int:
    from pathlib import Path

    from invpend.fit_plant import fit_plant, read_recording, write_fitted_plant

    plant = load_plant(args.plant)
    fields, starts = [], {}
    for item in args.fit:
        field, sep, start = item.partition("=")
        fields.append(field.strip())
        if sep:
            try:
                starts[field.strip()] = float(start)
            except ValueError:
                raise InvpendError(f"--fit {item!r}: expected FIELD or FIELD=START, e.g. cart.viscous_friction=1.0") from None
    plant = plant.with_values(starts)
    out = Path(args.out) if args.out else Path(f"{Path(plant.path).stem if plant.path else 'plant'}-fitted.toml")
    if out.exists() and not args.force:
        raise InvpendError(f"{out}: exists; refusing to overwrite it (use --force)")
    recording = read_recording(args.recording)
    fit = fit_plant(recording, plant, fields)
    if plant.path is None:
        raise InvpendError("identify plant: --plant must name a plant file")
    write_fitted_plant(fit, Path(plant.path), out, args.recording)
    if args.json:
        print(json.dumps({"fields": {f: {"start": s0, "value": v, "ci95": [lo, hi]} for f, s0, v, lo, hi in
                                     zip(fit.fields, fit.start, fit.value, fit.low, fit.high)},
                          "residual_before": fit.residual_before, "residual_after": fit.residual_after,
                          "rms_x": fit.rms_x, "rms_theta": fit.rms_theta, "written": str(out)}, indent=2))
        return 0
    print(f"{args.recording}: {len(recording.t)} samples over {recording.t[-1]:g} s; fitting {', '.join(fields)} "
          f"of {plant.name} by MuJoCo rollouts")
    print(f"{'field':<28}{'start':>12}{'fitted':>12}   95 % interval")
    for f, s0, v, lo, hi in zip(fit.fields, fit.start, fit.value, fit.low, fit.high):
        print(f"{f:<28}{s0:>12.5g}{v:>12.5g}   {lo:.5g} … {hi:.5g}")
    print(f"residual (RMS, scaled): {fit.residual_before:.3g} before, {fit.residual_after:.3g} after "
          f"({fit.residual_before / fit.residual_after:.0f}× smaller); misfit x {fit.rms_x:.2g} m, θ {fit.rms_theta:.2g} rad")
    print(f"wrote {out}")
    return 0


def _cmd_sweep(args) -> int:
    from invpend.sweep import command

    return command(args)


def _cmd_run(args) -> int:
    from invpend.scenario import load_scenario, run_from_args

    return run_from_args(load_scenario(args.name), args)


def _cmd_list(args) -> int:
    from invpend.scenario import load_scenario, scenario_names

    for name in scenario_names():
        print(f"{name:<24} {load_scenario(name).summary}")
    return 0


def _cmd_plants(args) -> int:
    for name in plant_names():
        plant = load_plant(name)
        print(f"{name:<16} {plant.name}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = Parser(prog="invpend", description="invpend: a MuJoCo laboratory for the inverted pendulum on a DC-motor-driven cart.",
                    epilog="Exit codes: 0 success, 1 a negative verdict, 2 bad input, 130 interrupted (Ctrl-C).")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("validate", help="analytic model against MuJoCo (linear, discrete, nonlinear)")
    p.add_argument("plant", nargs="?", help="shipped plant name or path to a plant .toml")
    p.add_argument("--all", action="store_true", help="every shipped plant")
    p.add_argument("--about", choices=("upright", "hanging"), default="upright")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a plant value, e.g. motor.inductance=0.00018 (repeatable)")
    p.add_argument("--timestep", type=float, default=1e-3, help="physics step of the discrete check [s]")
    p.add_argument("--nonlinear-timestep", type=float, default=1e-4, help="physics step of the nonlinear run [s]")
    p.add_argument("--against", metavar="FILE.toml",
                   help="compare matrices someone published (A, B, eigenvalues, K) with the tool's, entry by entry")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("run", help="run a scenario and print its verdict")
    p.add_argument("name", help="scenario name (see `invpend list`)")
    from invpend.scenario import add_run_options

    add_run_options(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("list", help="list the scenarios")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("sweep", help="a scenario's controller on perturbed physics: how often its spec holds")
    p.add_argument("scenario", help="scenario name (see `invpend list`)")
    p.add_argument("--vary", action="append", default=[], metavar="FIELD=SPEC",
                   help="a varied plant field: 0.8x..1.2x, 0.1..0.3, ±10%%, ±0.02 or a,b,c (repeatable)")
    p.add_argument("--grid", action="append", default=[], metavar="FIELD=a..b:n", help="a grid axis (one or two)")
    p.add_argument("--samples", type=int, default=100, help="random samples (Latin hypercube)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples and of their noise")
    p.add_argument("--plant", help="the nominal plant the controller is designed on (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated time per sample [s]")
    p.add_argument("--workers", type=int, help="local processes (default: one per core)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://scheduler:8786")
    p.add_argument("--out", help="folder for results.csv, summary.txt, scatter.png, worst.rrd")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("identify", help="identify parameters from measurements")
    kinds = p.add_subparsers(dest="kind", required=True)
    m = kinds.add_parser("motor", help="DC motor from steady-state bench rows (CSV: voltage, current, speed)")
    m.add_argument("data", help="CSV file with columns voltage [V], current [A], speed [rad/s]")
    m.add_argument("--spin-down-tau", type=float, metavar="S", help="spin-down time to 36.8 %% of the speed [s]")
    m.add_argument("--spin-down-from", type=float, metavar="W", help="speed the spin-down starts at [rad/s]")
    m.add_argument("--inductance", type=float, metavar="H", help="measured inductance [H]")
    m.add_argument("--gear-ratio", type=float, default=1.0, help="for the [motor] block")
    m.add_argument("--pinion-radius", type=float, help="for the [motor] block [m]")
    m.add_argument("--voltage-limit", type=float, help="for the [motor] block [V]")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=_cmd_identify_motor)
    q = kinds.add_parser("plant", help="fit plant fields so MuJoCo reproduces a recorded trajectory")
    q.add_argument("recording", help="CSV (t, voltage, x, theta) or an .rrd written by invpend")
    q.add_argument("--plant", required=True, help="the starting plant (shipped name or .toml)")
    q.add_argument("--fit", action="append", required=True, metavar="FIELD[=START]",
                   help="a plant field to fit, optionally with its first guess (repeatable)")
    q.add_argument("--out", help="where to write the fitted plant file (default PLANT-fitted.toml)")
    q.add_argument("--force", action="store_true", help="overwrite --out")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_cmd_identify_plant)

    p = sub.add_parser("plants", help="list the shipped plant files")
    p.set_defaults(func=_cmd_plants)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except InvpendError as exc:
        print(f"invpend: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"invpend: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("invpend: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a reader that stopped early (e.g. head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
