"""Seed 002's subject: robust state feedback against the nominal LQR, across the plant's uncertainty set.

Four designs, each made once on the nominal model (the discrete model at
1 kHz, the same LQ weights): the nominal LQR, the robust regulator of
Terra, Cerri and Ishihara (2014), a guaranteed-cost gain certified by LMIs
on every vertex of the uncertainty box, and H∞ state feedback on the
norm-bounded model covering it. Each balances the rig from 0.1 rad on
12-bit measurements of x and θ with one count of noise (velocities by a
filtered derivative), on 200 plants drawn from the plant's ``[uncertainty]``
table (``invpend show PLANT`` lists it; ``--uncertain FIELD=RANGE`` changes
it) with a noise seed each. The scenario's own run is the guaranteed-cost
design on the nominal plant. ``--plant quanser_ip01`` runs the same on
seed 000's rig.
"""

from invpend.metrics import Spec
from invpend.recipes import DirtyDerivativeRecipe, Robust
from invpend.robust_campaign import RobustCampaign
from invpend.scenario import Scenario, main
from invpend.seeds import rig_potentiometers

CAMPAIGN = RobustCampaign(stressed="worn_drive")
"""The plant's own set, then its stressed set ``worn_drive`` when its file has one (usp_lasi's: seed 002's set
with the drive's force per unit of input anywhere from 0.15 to 1.2 of the printed k)."""


SCENARIO = Scenario(
    name="robust_balance",
    summary="seed 002: nominal LQR, robust LQR, guaranteed cost, H∞, each on 200 plants of the uncertainty set",
    plant="usp_lasi",
    duration=5.0,
    x0=(0.0, 0.1, 0.0, 0.0),
    controller=Robust("guaranteed_cost", CAMPAIGN.q, CAMPAIGN.r, fallback="lqr"),  # an infeasible set: a finding
    estimator=DirtyDerivativeRecipe(0.01),
    sensors=rig_potentiometers,
    spec=Spec(final_theta=0.05, info=("u_peak_applied", "pendulum_settling_time")),
    checks=CAMPAIGN,
    findings=CAMPAIGN.findings,
    uses_uncertainty=True,
)

if __name__ == "__main__":
    main(SCENARIO)
