"""Seed 002's filtering half: the standard Kalman filter against Sayed's robust filter when the physics differs.

The LQG balance of ``kalman_balance`` (LQR, Q = I, R = 0.1, from 0.05 rad,
12-bit potentiometers with one count of noise), its estimator either the
steady-state Kalman filter or the robust filter of Sayed (2001) for the
plant's ``[uncertainty]`` table (the same noise model; the model's
uncertainty as the norm-bounded δF covering the vertices). Each is designed
once on the nominal plant and run on 100 plants drawn from the set and, with
20 noise seeds, on the nominal plant: RMS velocity estimation errors and
success rates, on the same noise.
"""

from dataclasses import replace

from invpend.catalogue import load_scenario
from invpend.filter_campaign import EstimatorCampaign
from invpend.recipes import Kalman, RobustKalman
from invpend.scenario import Variant, main
from invpend.seeds import rig_potentiometers

CAMPAIGN = EstimatorCampaign(standard="Kalman", robust="robust Kalman")

SCENARIO = replace(
    load_scenario("kalman_balance"),
    name="robust_filtering",
    summary="seed 002: Kalman filter vs Sayed's robust filter on 100 plants of the uncertainty set, same noise",
    duration=5.0,
    variants=(
        Variant("Kalman", {"estimator": Kalman(rig_potentiometers.variances)}),
        Variant("robust Kalman", {"estimator": RobustKalman(rig_potentiometers.variances)}),
    ),
    checks=CAMPAIGN,
    findings=CAMPAIGN.findings,
    uses_uncertainty=True,
)

if __name__ == "__main__":
    main(SCENARIO)
