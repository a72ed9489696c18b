"""Taps on the pendulum and pushes on the cart while it balances.

Seed 000's final pole set balances the IP01 (full state, |u| ≤ 3.5 V)
while, at t = 1 and 4 s, the pendulum gets a 10 ms tap of ±1 N·m, at 7 s a 20 ms one, and,
at t = 10 s, the cart a 50 ms push of 10 N. For each: the peak deflection,
and how long until |θ| is back within 0.01 rad (at most 2 s).
"""

import numpy as np

from invpend.checks import Recovery
from invpend.metrics import Spec
from invpend.recipes import PolePlacement
from invpend.reports import dry_friction_words
from invpend.scenario import Scenario, main
from invpend.seeds import POLES_FINAL, SEED000_VOLTAGE
from invpend.sim import Disturbance

CHECK = Recovery(band=0.01, within=2.0)


def _sizes(plant, disturbances, clamp: float, peaks) -> list[str]:
    """The disturbances set for seed 000's rig, measured against this one: a tap against the pendulum's own gravity
    torque m·g·l, a push against the largest force the drive holds at the run's ``clamp`` [V or command], and a
    tap too small to leave the band."""
    p = plant.pendulum
    gravity = p.mass * plant.gravity * p.com_distance
    out = []
    taps = max((abs(d.torque) for d in disturbances), default=0.0)
    pushes = max((abs(d.force) for d in disturbances), default=0.0)
    if taps and gravity and not 0.05 <= taps / gravity <= 5:
        out.append(f"a {taps:g} N·m tap is {taps / gravity:.2g}× this pendulum's own gravity torque m·g·l = "
                   f"{gravity:.3g} N·m")
    most = plant.largest_force * clamp / plant.input_limit  # the drive's force is linear in its input
    if pushes and pushes > most:
        unit = f" {plant.input_unit}".rstrip()
        out.append(f"the {pushes:g} N push is {pushes / most:.2g}× the largest force this drive holds at the run's "
                   f"±{clamp:g}{unit} clamp ({most:.3g} N)")
    if peaks and max(peaks) < CHECK.band:
        out.append(f"no tap took the pendulum out of the {CHECK.band:g} rad band (at most {max(peaks):.3g} rad), so "
                   "the recovery times judge nothing")
    if not out:
        return []
    return ["The taps and the push are seed 000's; on this rig " + "; ".join(out) + "."]


def findings(plant, runs):
    sc = runs[0].scenario
    scale = _sizes(plant, [d for d in sc.disturbances if d.time < sc.duration], runs[0].trace.input_limit,
                   [r.value for r in CHECK(plant, runs) if r.name.endswith("peak |θ|") and r.value == r.value])
    return _absorbed(plant, runs) + scale


def _absorbed(plant, runs):
    rows = CHECK(plant, runs)
    peaks = [r.value for r in rows if r.name.endswith("peak |θ|") and r.value == r.value]  # NaN: never acted
    recoveries = [r for r in rows if "back within" in r.name and r.limit is not None]  # not those after the end
    trace = runs[0].trace
    if not recoveries:
        return ["No disturbance acts within the run: see the note."]
    if all(r.passed for r in recoveries):
        acting = len(recoveries)
        which = ("Each tap or push is" if acting == len(runs[0].scenario.disturbances) else
                 "The one tap or push that acts within the run is" if acting == 1 else
                 f"The {acting} taps or pushes that act within the run are")
        return [f"{which} absorbed: the pendulum swings out at most {max(peaks):.3f} rad and is back "
                f"within 0.01 rad after at most {max(r.value for r in recoveries):.2f} s."]
    first = next(k for k, r in enumerate(recoveries) if not r.passed)
    missed = recoveries[first].name.split(":")[0]
    acting = sorted((d for d in runs[0].scenario.disturbances if d.time < runs[0].scenario.duration),
                    key=lambda d: d.time)
    start = acting[first].time  # the recovery rows are the acting disturbances', in time order
    after = (trace.t >= start) & (trace.t < start + CHECK.within)
    clamped = float(np.count_nonzero(trace.saturated[after])) * trace.control_period  # [s] in its recovery window
    stop = f"; the run stopped at t = {trace.t[-1]:.2f} s: {trace.stop_reason}" if trace.stop_reason else ""
    unit = f" {plant.input_unit}".rstrip()
    why = ""
    if clamped > 0.1:
        why = (f" The input was held at its ±{trace.input_limit:g}{unit} clamp for {clamped:.2f} s of the "
               f"{CHECK.within:g} s after it: the clamp, not the gains, limits the recovery.")
    elif dry := dry_friction_words(plant):
        why = (f" The input {'never reached' if clamped == 0 else 'hardly touched'} its ±{trace.input_limit:g}{unit} "
               f"clamp in the {CHECK.within:g} s after it; the rig's dry friction ({dry}), which the linear design "
               "leaves out, holds the pendulum off upright.")
    return [f"Not every disturbance is absorbed: after the {missed} the pendulum is not back within 0.01 rad in "
            f"{CHECK.within:g} s{stop}.{why}"]


SCENARIO = Scenario(
    name="disturbance",
    summary="taps on the pendulum (±1 N·m, 10-20 ms) and a 10 N push on the cart while balancing: peak and recovery",
    plant="quanser_ip01",
    duration=13.0,
    controller=PolePlacement(POLES_FINAL),
    input_limit=SEED000_VOLTAGE,
    disturbances=(
        Disturbance(1.0, 0.01, torque=1.0),
        Disturbance(4.0, 0.01, torque=-1.0),
        Disturbance(7.0, 0.02, torque=1.0),
        Disturbance(10.0, 0.05, force=10.0),
    ),
    spec=Spec(final_theta=0.01, info=("u_peak_commanded", "saturation_time")),
    checks=CHECK,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
