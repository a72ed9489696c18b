"""The ``invpend`` command line.

Exit codes: 0 success (models agree, spec holds), 1 a negative verdict,
2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from invpend.errors import InvpendError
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


def _matrix_lines(M: np.ndarray, fmt: str = "{:>12.5g}") -> list[str]:
    return ["  ".join(fmt.format(v) for v in row) for row in M]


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
    blocks = (
        ("A analytic", _matrix_lines(report.A_analytic)),
        ("A MuJoCo", _matrix_lines(report.A_mujoco)),
        ("relative error", _matrix_lines(report.rel_error_A, "{:>9.1e}")),
    )
    widths = [max(len(title), *(len(s) for s in lines)) for title, lines in blocks]
    print("   ".join(title.ljust(w) for (title, _), w in zip(blocks, widths)))
    for i in range(n):
        print("   ".join(lines[i].ljust(w) for (_, lines), w in zip(blocks, widths)))
    print("   ".join(t.ljust(w) for t, w in zip(("B analytic", "B MuJoCo", "relative error"), widths)))
    for i in range(n):
        row = (
            f"{report.B_analytic[i, 0]:>12.5g}",
            f"{report.B_mujoco[i, 0]:>12.5g}",
            f"{report.rel_error_B[i, 0]:>9.1e}",
        )
        print("   ".join(s.ljust(w) for s, w in zip(row, widths)))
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


def _cmd_validate(args) -> int:
    from invpend.validate import validate  # heavy imports only when needed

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


def _cmd_plants(args) -> int:
    for name in plant_names():
        plant = load_plant(name)
        print(f"{name:<16} {plant.name}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="invpend", description=__doc__.splitlines()[0])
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
    p.set_defaults(func=_cmd_validate)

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


if __name__ == "__main__":
    sys.exit(main())
