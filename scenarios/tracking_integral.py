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


def findings(plant, runs):
    rows = _stretch_errors(plant, runs[0])
    pushed = [r.value for r in _stretch_errors(plant, runs[1]) if float(r.name.split("t = ")[1].split(" s")[0]) > 22]
    if not rows or not pushed:
        return ["The run is too short to judge the tracking after the push (it begins at t = 21.5 s)."]
    worst = max(rows, key=lambda r: r.value)
    plain = max(pushed)
    without = runs[1].trace
    stopped = f", and stopped at t = {without.t[-1]:.1f} s ({without.stop_reason})" if without.stop_reason else ""
    return [
        f"With integral action the cart ends every stretch within {100 * worst.value:.2g} % of the step "
        f"({worst.name.split(':')[0]} is the worst), also after the constant 4 N push began at t = 21.5 s; "
        f"the same state feedback without the integrator is left {100 * plain:.0f} % of the step off by the "
        f"push{stopped}."
    ]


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
