"""Seed 002's tracking problem with integral action, designed robustly, across the plant's uncertainty set.

The cart follows a 0.2 m step of its reference at 1 s and back at 6 s, with
the integral of the position error, ξ[k+1] = ξ + Ts·(r − x), as in
``tracking_integral`` (the same weights: q = 10, 10, 1, 1 and 20 on ξ,
r = 0.1). The four designs of ``robust_balance`` are made on the plant
augmented with that integrator, each once on the nominal model, and run on
200 plants drawn from the plant's ``[uncertainty]`` table and on a
stressed set (the plant file's ``worn_drive``), from upright on
12-bit noisy measurements with velocities from a filtered derivative. A
plant is tracked when the run completes, the pendulum ends within
0.05 rad and |x − r| over the last 0.5 s of each stretch is within 5 % of
the step. The scenario's own run is the guaranteed-cost design on the
nominal plant.
"""

from invpend.checks import TrackingSteps
from invpend.metrics import Spec
from invpend.recipes import DirtyDerivativeRecipe, Piecewise, Robust
from invpend.robust_campaign import RobustCampaign
from invpend.scenario import Scenario, main
from invpend.seeds import rig_potentiometers

CAMPAIGN = RobustCampaign(q=(10.0, 10.0, 1.0, 1.0, 20.0), r=0.1, integral=True,
                          tracking=TrackingSteps(tail=0.5, tolerance=0.05), stressed="worn_drive")


SCENARIO = Scenario(
    name="robust_tracking",
    summary="seed 002: integral tracking by nominal LQR, robust LQR, guaranteed cost, H∞ on 200 plants of the set",
    plant="usp_lasi",
    duration=11.0,
    controller=Robust("guaranteed_cost", CAMPAIGN.q, CAMPAIGN.r, integral=True, fallback="lqr"),
    estimator=DirtyDerivativeRecipe(0.01),
    sensors=rig_potentiometers,
    reference=Piecewise(((1.0, 0.2), (6.0, 0.0))),
    step_time=1.0,
    spec=Spec(info=("u_peak_applied", "x_peak")),
    checks=CAMPAIGN,
    findings=CAMPAIGN.findings,
    uses_uncertainty=True,
)

if __name__ == "__main__":
    main(SCENARIO)
