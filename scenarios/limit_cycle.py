"""Seed 000's observation: the filtered-derivative balance "balanced but kept oscillating" — a limit cycle.

The rig's balance of ``pole_placement_rig`` (poles {−5 ± 1.65j, −8, −7},
velocities from s/(0.03 s + 1) of 12-bit potentiometers, the 3.5 V clamp),
holding x = 0 for 40 s, on seed 000's rig with a stated dry friction on the
track of 0.5 N (seed 000 does not measure one; about 5 % of the drive's
stall force at 6 V). The cart's cycle is measured after 10 s and predicted
by the describing function of the friction (:mod:`invpend.limit_cycle`).
Two informative variants say which effect makes the cycle: the friction on
ideal sensors, and the quantised sensors without dry friction (the track's
and the pivot's set to zero, also on a rig whose file states its own).
"""

from invpend.limit_cycle import LimitCycleCheck
from invpend.metrics import Spec
from invpend.recipes import DirtyDerivativeRecipe, PolePlacement
from invpend.scenario import Scenario, Variant, main
from invpend.sensors import Sensors
from invpend.seeds import POLES_RIG, SEED000_DERIVATIVE_TAU, SEED000_VOLTAGE, rig_potentiometers

CHECK = LimitCycleCheck(after=10.0, tolerance=0.3)
NO_DRY_FRICTION = (("cart.coulomb_friction", 0.0), ("pendulum.coulomb_friction", 0.0))

SCENARIO = Scenario(
    name="limit_cycle",
    summary="seed 000's balance keeps oscillating: 0.5 N of dry friction, measured and by describing function",
    plant="quanser_ip01",
    duration=40.0,
    x0=(0.0, 0.02, 0.0, 0.0),
    controller=PolePlacement(POLES_RIG),
    estimator=DirtyDerivativeRecipe(SEED000_DERIVATIVE_TAU),
    sensors=rig_potentiometers,
    input_limit=SEED000_VOLTAGE,
    plant_changes=(("cart.coulomb_friction", 0.5),),
    spec=Spec(final_theta=0.05, info=("u_peak_applied",)),
    variants=(
        Variant("rig"),
        Variant("friction, ideal sensors", {"sensors": Sensors()}, informative=True),
        Variant("quantisation, no dry friction", {"plant_changes": NO_DRY_FRICTION}, informative=True),
    ),
    checks=CHECK,
    findings=CHECK.findings,
)

if __name__ == "__main__":
    main(SCENARIO)
