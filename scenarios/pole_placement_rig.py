"""Seed 000 on its rig: the rig's pole set, the filtered derivative, potentiometers at 1 kHz.

On the real IP01 seed 000 had to move to {−5 ± 1.65j, −8, −7}, took the
velocities from s/(0.03 s + 1) of the potentiometer signals, and ran at
1 ms. This scenario does the same in MuJoCo — 12-bit ADCs with a count
of noise, the 3.5 V clamp — on the 0.30 m step, judged by seed 000's spec.
The pendulum's settling band has a floor of 5 mrad: on quantised, noisy
sensors the loop never settles tighter than that.
"""

from invpend.recipes import DirtyDerivativeRecipe, PolePlacement, Step
from invpend.scenario import Scenario, main
from invpend.seeds import POLES_RIG, SEED000_DERIVATIVE_TAU, SEED000_STEP, SEED000_VOLTAGE, rig_potentiometers, seed000_spec

SCENARIO = Scenario(
    name="pole_placement_rig",
    summary="seed 000's rig poles {-5±1.65j, -8, -7} with s/(0.03s+1) on 12-bit potentiometers at 1 kHz, 0.30 m step",
    plant="quanser_ip01",
    duration=10.0,
    controller=PolePlacement(POLES_RIG),
    estimator=DirtyDerivativeRecipe(SEED000_DERIVATIVE_TAU),
    sensors=rig_potentiometers,
    reference=Step(SEED000_STEP),
    input_limit=SEED000_VOLTAGE,
    spec=seed000_spec(),
    pendulum_band_floor=0.005,
)

if __name__ == "__main__":
    main(SCENARIO)
