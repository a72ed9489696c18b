"""The text reports the tool prints and writes: one place for every table and summary.

Each function returns lines (or prints to a stream); none computes anything
a report shows — the numbers come from the module that owns them.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

import numpy as np

from invpend.metrics import FIGURES, Row, apart
from invpend.params import field_spec
from invpend.trace import Trace

if TYPE_CHECKING:
    from invpend.params import Plant
    from invpend.runner import ScenarioResult
    from invpend.scenario import Scenario

__all__ = ["about_markdown", "run_markdown", "poles_line", "print_comparison", "print_matrix_block", "print_validation", "format_limit", "format_value", "print_result", "sweep_summary_lines", "verdict_markdown"]


def sweep_summary_lines(name: str, nominal, s: dict, stopped: bool, planned: int, variant: str = "",
                        expect_fail: tuple[str, ...] = ()) -> list[str]:
    """The lines of a sweep's summary.txt (and what it prints): rate, invalid samples, influence, spread, worst.

    ``variant``: the label of the scenario variant swept (a sweep runs a scenario's first variant), or "".
    ``expect_fail``: the rows of a scenario that reproduces a failure, which a sample passes by failing.
    """
    lo, hi = s["rate_ci95"]
    valid = "valid " if s["invalid"] else ""
    if s["samples"]:
        lines = [f"{name} on {nominal.name}: {s['passed']} of {s['samples']} {valid}samples pass "
                 f"({100 * s['rate']:.1f} %, 95 % interval {100 * lo:.1f}–{100 * hi:.1f} %)"]
    else:
        lines = [f"{name} on {nominal.name}: no valid samples"]
    if variant:
        lines.append(f"(its first variant, {variant!r}: a sweep runs one variant of a scenario)")
    if expect_fail:
        lines.append(f"({name} reproduces a failure: a sample passes when {', '.join(expect_fail)} fail, as in "
                     "`invpend run`, and every other row passes; the margin on those rows is how far beyond the limit)")
    if s["invalid"]:
        lines.append(f"invalid: {s['invalid']} sample{'s' if s['invalid'] > 1 else ''} outside the plant's physical "
                     "range, not run and not counted "
                     "in the pass rate (valid = False in results.csv, with the reason)")
    if stopped:
        lines.append(f"stopped: {s['samples'] + s['invalid']} of {planned} samples finished (written)")
    if s["samples"] and s["influence"]:
        lines.append("pass rate across each parameter's range (5 bins, low to high; fewer for a parameter with fewer "
                     "values), the most telling first: "
                     + "; ".join(f"{f} " + " ".join(f"{100 * r:.0f}%" for r in rates)
                                 + (f" ({len(rates)} bin{'s' if len(rates) > 1 else ''})" if len(rates) < 5 else "")
                                 for f, _, rates in s["influence"]))
    for key, (lo_v, med, hi_v) in s["spread"].items():
        unit = FIGURES[key][0] if key in FIGURES else ""
        unit = f" {nominal.input_unit if unit == 'V' else unit}".rstrip()  # a force drive's input has no unit
        lines.append(f"  {key:<20} min {lo_v:.4g}{unit}  median {med:.4g}{unit}  max {hi_v:.4g}{unit}")
    if s["worst"] is not None:
        w = s["worst"]
        params = ", ".join(f"{k} = {w[k]:.4g}" for k in s["fields"])
        why = w["stop_reason"] or (f"on {w['failed_on']}" if w.get("failed_on") else "")
        margin = w.get("margin")
        ties = s.get("worst_ties", 1)
        shared = f"{ties} samples share it, this is the first" if ties > 1 else ""
        if isinstance(margin, float) and math.isfinite(margin):
            on = f" on {w['margin_on']}" if w.get("margin_on") else ""
            closest = f" (smallest spec margin {100 * margin:+.0f} %{on}" + (f"; {shared}" if shared else "") + ")"
        else:
            closest = f" ({shared})" if shared else ""
        lines.append(f"worst sample #{w['index']}: {params}; "
                     f"{'passed' if w['passed'] else 'failed'}{': ' + why if why else ''}{closest}")
        if not stopped:  # a stopped sweep records no worst.rrd
            lines.append("  (its run is worst.rrd: each sample runs the design made for the nominal plant, where "
                         "`invpend run --set` would design on the changed plant)")
    return lines


def format_value(row: Row) -> str:
    if row.name.endswith("completed"):
        return "yes" if row.value == 1.0 else "no"
    if math.isnan(row.value):
        return "n/a"  # not measurable (a run too short for the figure)
    if math.isinf(row.value):  # a time never reached; any other quantity: not measured (e.g. after a catch that never came)
        return "never" if row.unit == "s" else "n/a"
    return f"{apart(row.value, row.limit)} {row.unit}".strip()


def format_limit(row: Row) -> str:
    if row.limit is None:
        return ""
    if row.name.endswith("completed"):
        return "yes"
    return f"{'≥' if row.at_least else '≤'} {row.limit:g} {row.unit}".strip()


def run_title(name: str, label: str = "") -> str:
    """A run's title, as its recording and its scope figure show it: "lqr_balance — 10°"."""
    return f"{name} — {label}" if label else name


def about_markdown(sc: Scenario, plant: Plant, limit: float, design: list[str], label: str = "") -> str:
    """What ran: the scenario, the plant file, the loop and the design."""
    return run_markdown(run_title(sc.name, label), plant, duration=sc.duration, control_period=sc.control_period,
                        timestep=sc.control_period if sc.timestep is None else sc.timestep, limit=limit, seed=sc.seed,
                        design=design, summary=sc.summary, delay=sc.delay)


def run_markdown(title: str, plant: Plant, *, duration: float, control_period: float, timestep: float, limit: float,
                 seed: int, design: list[str], summary: str = "", delay: float = 0.0) -> str:
    """A recording's description of what ran: its title, the plant file, the loop (the physics step named as
    ``identify plant`` reads it back) and the design's lines."""
    unit = f" {plant.input_unit}".rstrip()
    lines = [f"# {title}", ""] + ([summary, ""] if summary else []) + [
        f"- plant: {plant.name}" + (f" (`{plant.path}`)" if plant.path else ""),
        f"- run: {duration:g} s at {1 / control_period:g} Hz, |u| ≤ {limit:g}{unit}, seed {seed}, "
        f"physics step {timestep!r} s" + (f", delay {delay:g} s" if delay else "")]
    if design:
        lines += ["", "## design", ""] + [f"- {line}" for line in design]
    return "\n".join(lines)


def rows_markdown(rows: list[Row]) -> list[str]:
    """Verdict rows as the lines of a markdown table."""
    lines = ["| metric | value | limit | result |", "|---|---|---|---|"]
    for row in rows:
        verdict = "info" if row.limit is None else ("pass" if row.passed else "FAIL")
        cells = (row.name, format_value(row), format_limit(row), verdict)
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")  # |θ| is not a column
    return lines


INFORMATIVE = "## this variant is informative: its rows do not count for the verdict"
"""The line of an informative variant's recording summary (``invpend plot`` titles its figure so)."""


def verdict_markdown(rows: list[Row], trace: Trace) -> str:
    """A run's rows as a markdown table, for its recording's summary."""
    lines = []
    if trace.stop_reason:
        lines += [f"**stopped early** at t = {trace.t[-1]:.3f} s: {trace.stop_reason}", ""]
    return "\n".join(lines + ["## metrics", ""] + rows_markdown(rows))


SLOW_WINDING = 0.1
"""A winding whose L/R is above this fraction of the rig's fastest mechanical time constant is noted."""


def slow_winding_note(plant: Plant) -> str:
    """A sentence when the designs' four-state model (the winding's L neglected) is a poor one for this rig: its
    electrical time constant L/R is not small against the mechanics' fastest (the four-state model's largest
    eigenvalue); "" otherwise."""
    if not plant.has_current_state:
        return ""
    from invpend.recipes import design_model

    A, _ = design_model(plant)
    mechanical = 1 / float(np.abs(np.linalg.eigvals(A)).max())
    electrical = plant.motor.inductance / plant.motor.resistance
    if electrical <= SLOW_WINDING * mechanical:
        return ""
    return (f"the designs neglect the winding's L/R = {electrical * 1e3:.3g} ms, {100 * electrical / mechanical:.0f} % "
            f"of the rig's fastest mechanical time constant ({mechanical * 1e3:.3g} ms): the runs, on the five-state "
            "physics, may stray from what the designs predict")


def dry_friction_words(plant: Plant) -> str:
    """The rig's dry friction in words ("1.5 N on the cart and 0.002 N·m at the pivot"), "" without any."""
    cart, pivot = plant.coulomb_limits
    return " and ".join(text for value, text in ((cart, f"{cart:.3g} N on the cart"),
                                                 (pivot, f"{pivot:.3g} N·m at the pivot")) if value)


DRY_FRICTION = 0.02
"""Dry friction on the cart above this fraction of the drive's largest force is noted."""


def dry_friction_note(plant: Plant) -> str:
    """A sentence when the cart's dry friction (the track's and the motor shaft's), which every design leaves
    out, is more than :data:`DRY_FRICTION` of the drive's largest force; "" otherwise."""
    cart, pivot = plant.coulomb_limits
    if cart <= DRY_FRICTION * plant.largest_force:
        return ""
    at_pivot = f" and {pivot:.3g} N·m at the pivot" if pivot else ""
    return (f"the designs leave out the rig's dry friction, {cart:.3g} N on the cart ({100 * cart / plant.largest_force:.0f} % "
            f"of the drive's largest force, {plant.largest_force:.3g} N){at_pivot}: expect the cart to stop short of "
            "its reference and to cycle about it")


def plant_notes(plant: Plant) -> list[str]:
    """What a run on this plant should know of its models: a slow winding or dry friction the designs neglect,
    a Kt ≠ Ke that MuJoCo's one-constant motor cannot be."""
    from invpend.mjcf import motor_constant_note

    return [n for n in (slow_winding_note(plant), dry_friction_note(plant), motor_constant_note(plant)) if n]


def result_notes(result: ScenarioResult) -> list[str]:
    """Every note the run's text prints (:func:`plant_notes`, :func:`table_notes`), for its JSON."""
    return plant_notes(result.plant) + table_notes(result)


def table_notes(result: ScenarioResult) -> list[str]:
    """The notes printed under the table: a spec bound the rig cannot break, a reference beyond its track."""
    notes = unreachable_bounds(result.plant, result.scenario.spec, result.runs[0].trace.input_limit)
    half = result.plant.cart.travel / 2
    reach = max((_reference_reach(r) for r in result.runs), default=0.0)
    if reach >= half:
        notes.append(f"the reference reaches {reach:.3g} m, at or beyond this rig's end stops at ±{half:.3g} m: the "
                     "cart cannot follow it there")
    return notes + _after_the_end(result.runs) + (_nominal_outside(result.plant) if result.scenario.uses_uncertainty
                                                 else [])


def _nominal_outside(plant: Plant) -> list[str]:
    """Sentences for the uncertain ranges that leave out the plant's own value (an absolute range after ``--set``,
    or one copied with a file)."""
    out = []
    for r in plant.uncertainty:
        nominal = plant.value(r.field)
        if not r.low <= nominal <= r.high:
            unit = f" {r.unit}".rstrip()
            out.append(f"the nominal {r.field} = {nominal:g}{unit} lies outside its uncertain range {r.low:g}..{r.high:g}"
                       f"{unit}: the set leaves out the rig's own value (a relative range, 0.9x..1.1x, follows --set)")
    return out


def _after_the_end(runs) -> list[str]:
    """Sentences for what a run's scenario schedules at or after its end (a run shortened by ``--duration``):
    disturbances that never act, an input delay the plant never sees a command through."""
    found: dict[str, list[str]] = {}  # sentence -> the variants it holds for
    for run in runs:
        sc = run.scenario
        late = sorted({d.time for d in sc.disturbances if d.time >= sc.duration})
        if late:
            times = ", ".join(f"{t:g}" for t in late)
            found.setdefault(f"the disturbances at t = {times} s come at or after the run's end ({sc.duration:g} s)"
                             "{}: they never act", []).append(run.label)
        if sc.delay >= sc.duration:
            found.setdefault(f"the input delay of {sc.delay:g} s is as long as the run ({sc.duration:g} s){{}}: the "
                             "plant never receives a command", []).append(run.label)
    every = len(runs)
    return [text.format("" if len(labels) == every or not any(labels) else f" ({', '.join(labels)})")
            for text, labels in found.items()]


def _reference_reach(run) -> float:
    """The largest |r(t)| of a run's reference over its scenario's duration [m]: the trace holds it up to where
    the run ended; only the part after an early stop is evaluated."""
    sc, tr = run.scenario, run.trace
    reach = float(np.abs(tr.reference).max()) if len(tr) else 0.0
    if sc.reference is None or tr.completed:
        return reach
    t = np.arange(tr.t[-1] if len(tr) else 0.0, sc.duration + sc.control_period / 2, sc.control_period)
    return max(reach, float(np.abs([sc.reference(s) for s in t]).max()))


def unreachable_bounds(plant: Plant, spec, input_limit: float) -> list[str]:
    """The spec's bounds this rig cannot break, as sentences: a scenario's spec is its seed's, set for the seed's
    rig, and on another a bound past the track's end or the input's clamp always passes."""
    out, unit = [], f" {plant.input_unit}".rstrip()
    half = plant.cart.travel / 2
    if spec.x_peak is not None and spec.x_peak >= half:
        out.append(f"x_peak ≤ {spec.x_peak:g} m is not reached on this rig's ±{half:.3g} m track: the end stop "
                   "decides instead")
    if spec.u_peak_applied is not None and spec.u_peak_applied > input_limit:
        out.append(f"u_peak_applied ≤ {spec.u_peak_applied:g}{unit} always holds here: the clamp keeps the input "
                   f"within ±{input_limit:g}{unit}")
    return out


def print_result(result: ScenarioResult, out=None, set_changes: dict[str, float] | None = None) -> None:
    """The design, the verdict table and the findings, as the command line prints them (``set_changes``: the
    plant values the user's ``--set`` changed, named on the plant's line)."""
    out = sys.stdout if out is None else out
    sc = result.scenario
    first = result.runs[0]
    print(f"{sc.name}: {sc.summary}", file=out)
    where = f" [{result.plant.path}]" if result.plant.path else ""
    where += "".join(f", {field} = {value:g} {field_spec(field).unit} (--set)" for field, value in (set_changes or {}).items())
    where += "".join(f", {field} = {value:g} {field_spec(field).unit} (the scenario's)"
                     for field, value in first.scenario.plant_changes)
    unit = f" {result.plant.input_unit}".rstrip()
    limit = f"|u| ≤ {first.trace.input_limit:g}{unit}"
    if first.trace.input_limit < result.plant.input_limit:  # the scenario's own clamp (a seed's), below the rig's
        limit += f" (the scenario's limit; the plant allows {result.plant.input_limit:g}{unit})"
    print(f"plant: {result.plant.name}{where}; {sc.duration:g} s at {1 / first.scenario.control_period:g} Hz, {limit}",
          file=out)
    for note in plant_notes(result.plant):
        print(f"  note: {note}", file=out)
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
    value_width = max(12, *(len(format_value(r)) for r in result.rows))  # a long unit (rad/s) keeps the columns
    print(f"{'metric':<{width}}{'value':>{value_width}}  {'limit':>12}  result", file=out)
    for row in result.rows:
        verdict = "info" if row.limit is None else ("pass" if row.passed else "FAIL")
        if row.name in sc.expect_fail:
            verdict += (" (expected)" if not row.passed and row.value == row.value else
                        " (n/a: not a reproduction)" if not row.passed else " (was expected to fail)")
        print(f"{row.name:<{width}}{format_value(row):>{value_width}}  {format_limit(row):>12}  {verdict}", file=out)
    if sc.expect_fail:
        print(f"this scenario reproduces a failure: {', '.join(sc.expect_fail)} must fail", file=out)
    for note in table_notes(result):
        print(f"note: {note}", file=out)
    for sentence in result.findings:
        print(f"finding: {sentence}", file=out)
    print(f"verdict: {'PASS' if result.passed else 'FAIL'}", file=out)


def print_matrix_block(title: str, names, A: np.ndarray, B: np.ndarray, fmt: str) -> None:
    """One ``[A | B]`` block with the state names on rows and columns."""
    print(title)
    print(" " * 10 + "".join(f"{n:>13}" for n in names) + " |" + f"{'u':>12}")
    for name, row_a, row_b in zip(names, A, B):
        cells = "".join(f"{fmt.format(v + 0.0):>13}" for v in row_a)  # + 0.0: no "-0"
        print(f"{name:<10}{cells} |{fmt.format(row_b[0] + 0.0):>12}")


def poles_line(poles: np.ndarray) -> str:
    def one(z):
        if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
            return f"{z.real:.6g}"
        return f"{z.real:.6g}{z.imag:+.6g}j"

    return ", ".join(one(z) for z in poles)


def print_validation(report, named: bool = False) -> None:
    """The matrices, the models' agreement and the plant's controllability, each with its verdict (``named``:
    the verdict line names the plant, as ``validate --all`` prints several)."""
    plant = report.plant
    where = f"  [{plant.path}]" if plant.path else ""
    print(f"{plant.name}{where}")
    print(f"about {report.about}; state [{', '.join(plant.state_names)}]; input {plant.input_name}")
    names = plant.state_names
    print_matrix_block("[A | B] analytic (closed form)", names, report.A_analytic, report.B_analytic, "{:.5g}")
    print_matrix_block("[A | B] MuJoCo (central differences of mj_forward)", names, report.A_mujoco, report.B_mujoco, "{:.5g}")
    print_matrix_block(f"relative error (|difference| / the larger entry, at least {report.floor:g} of the row's largest)",
                 names, report.rel_error_A, report.rel_error_B, "{:.1e}")
    print(f"open-loop poles, analytic: {poles_line(report.poles_analytic)}")
    print(f"open-loop poles, MuJoCo:   {poles_line(report.poles_mujoco)}")
    if report.friction_note:
        print(f"note: {report.friction_note}")
    print()
    tol, ok = report.tolerances, report.checks
    mark = {True: "ok  ", False: "FAIL"}
    cause = f"; {report.cause}" if report.cause else ""
    print("the models (analytic against MuJoCo):")
    print(f"{mark[ok['continuous A, B']]} continuous A, B: max relative error {report.max_rel_error:.1e} at "
          f"{report.worst_entry} (tolerance {tol.linear:.0e}){cause}")
    print(
        f"{mark[ok['discrete Ad, Bd']]} discrete Ad, Bd (mjd_transitionFD, h = {report.timestep:g} s, implicitfast): "
        f"max relative error {report.discrete_rel_error:.1e} (tolerance {tol.discrete:.0e})"
    )
    print(
        f"{mark[ok['nonlinear x'] and ok['nonlinear theta']]} nonlinear, {np.rad2deg(report.nonlinear_initial_angle):g}° "
        f"from {report.about}, no input, {report.nonlinear_duration:g} s at h = {report.nonlinear_timestep:g} s"
        f"{' (until the cart reaches the end stop, which the analytic model does not have)' if report.nonlinear_end_stop else ''}: "
        f"max |Δx| = {report.nonlinear_x:.2e} m, max |Δθ| = {report.nonlinear_theta:.2e} rad "
        f"(tolerance {tol.position:g} m, {tol.angle:g} rad)"
        + ("" if ok["nonlinear x"] and ok["nonlinear theta"] else
           f"; a finer --nonlinear-timestep (e.g. {report.nonlinear_timestep / 5:g} s) tells the integrators' error "
           "from the models'")
    )
    c = report.controllability
    pole = poles_line(np.array([c.pole]))
    print("the plant (analytic pair):")
    if c.controllable:
        print(f"ok   controllable from u: PBH test at every pole, smallest margin {c.margin:.1e} at λ = {pole} "
              f"(tolerance {c.tolerance:.0e})")
    else:
        modes = ", ".join(f"λ = {poles_line(np.array([z]))} ({', '.join(states)})" for z, states in c.uncontrollable)
        print(f"FAIL not controllable from u: u cannot move the mode{'s' if len(c.uncontrollable) > 1 else ''} "
              f"at {modes}: PBH margin {c.margin:.1e} (tolerance {c.tolerance:.0e})")
    failed = [name for name, good in ok.items() if not good]
    models = "analytic model and MuJoCo agree" if report.agree else \
        f"analytic model and MuJoCo DISAGREE ({', '.join(failed)})"
    who = f"{plant.path.stem if plant.path else plant.name}: " if named else ""
    print(f"verdict: {who}{models}; the plant is {'controllable' if c.controllable else 'NOT controllable'}")


def print_comparison(comparison) -> None:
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
