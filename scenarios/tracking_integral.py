"""Seed 002's tracking with integral action on the LASI cart-pole: steps, a square wave, a push.

The cart follows a reference — a 0.2 m step and back, then a ±0.25 m
square wave — while from t = 21.5 s a constant 4 N force pushes the cart
(friction the model does not know, a tilted track). The integral of the
cart position error, ξ̇ = r − x (seed 002, Ci = [0 −1 0 0] in its state
order), removes the steady-state error the push would leave under plain
state feedback. Designed by LQR on the plant augmented with ξ.
The verdict: |x − r| at the end of every constant stretch within 2 % of
the step, and the cart inside the track.
"""

from invpend.checks import TrackingSteps
from invpend.metrics import Spec
from invpend.recipes import LQR, Integral, Piecewise
from invpend.scenario import Scenario, Variant, main
from invpend.sim import Disturbance

SQUARE = tuple((11.0 + 5.0 * k, 0.25 if k % 2 == 0 else -0.25) for k in range(6))
REFERENCE = Piecewise(((1.0, 0.2), (6.0, 0.0)) + SQUARE)
CHECK = TrackingSteps(tail=0.5, tolerance=0.02)


def _stretch_errors(plant, run):
    return [r for r in CHECK(plant, [run]) if r.name.startswith("r = ")]


def _end(row) -> float:
    """When a stretch's row ends [s] (its name: "r = +0.20 m until t = 6.0 s: ...")."""
    return float(row.name.split("t = ")[1].split(" s")[0])


def _stopped(trace) -> str:
    return f", and stopped at t = {trace.t[-1]:.1f} s ({trace.stop_reason})" if trace.stop_reason else ""


def findings(plant, runs):
    push = runs[0].scenario.disturbances[0]
    out = []
    if push.time < runs[0].scenario.duration and abs(push.force) >= plant.largest_force:
        out.append(f"The {abs(push.force):g} N push from t = {push.time:g} s is more than this drive's largest force "
                   f"({plant.largest_force:.3g} N): no controller can hold the cart against it.")
    rows = _stretch_errors(plant, runs[0])
    pushed = [r.value for r in _stretch_errors(plant, runs[1]) if _end(r) > push.time]
    if not rows:
        ended = runs[0].trace
        why = f"it stopped at t = {ended.t[-1]:.1f} s ({ended.stop_reason})" if ended.stop_reason else "the run is too short"
        return out + [f"The tracking with integral action is not judged: {why}."]
    worst = max(rows, key=lambda r: r.value)
    every = "every stretch it finished" if runs[0].trace.stop_reason else "every stretch"
    after = any(_end(r) > push.time for r in rows)
    within = (f"ends {every} within {100 * worst.value:.2g} % of the step ({worst.name.split(':')[0]} is the worst)"
              + (f", also after the constant {push.force:g} N push began at t = {push.time:g} s" if after else "")
              if worst.passed else
              f"misses the {100 * CHECK.tolerance:g} % tolerance: {100 * worst.value:.2g} % of the step at "
              f"{worst.name.split(':')[0]}")
    acts = push.time < runs[0].scenario.duration
    plain = (f"is left {100 * max(pushed):.0f} % of the step off by the push{_stopped(runs[1].trace)}" if pushed else
             f"is not judged after the push{_stopped(runs[1].trace) or ' (the run ends before a stretch does)'}"
             if acts else f"meets no push in this run{_stopped(runs[1].trace)}")
    return out + [f"With integral action the cart {within}{_stopped(runs[0].trace)}; the same state feedback without "
                  f"the integrator {plain}."]


SCENARIO = Scenario(
    name="tracking_integral",
    summary="seed 002's integral action on usp_lasi: steps and a ±0.25 m square wave, a constant 4 N push removed",
    plant="usp_lasi",
    duration=41.0,
    controller=Integral(q=(10.0, 10.0, 1.0, 1.0, 20.0), r=0.1),
    variants=(
        Variant("integral"),
        Variant("no integral", {"controller": LQR(q=(10.0, 10.0, 1.0, 1.0), r=0.1)}, informative=True),
    ),
    reference=REFERENCE,
    disturbances=(Disturbance(21.5, 19.5, force=4.0),),
    spec=Spec(info=("u_peak_commanded", "x_peak")),
    checks=CHECK,
    sample_checks=CHECK.rows,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
