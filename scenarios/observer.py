"""Seed 000's observer-based controller: the final poles, the state from measured x and θ only.

Seed 000 replaced the filtered derivative by a full-order observer; its
observer poles are not given, so these are about twice as fast as the
fastest controller pole. The observer sees only the 12-bit potentiometer
readings and the applied voltage. The table adds the RMS estimation error
of every state after the first 0.5 s.
"""

from invpend.checks import EstimationError
from invpend.recipes import Observer, PolePlacement, Step
from invpend.scenario import Scenario, main
from invpend.seeds import (POLES_FINAL, SEED000_OBSERVER_POLES, SEED000_STEP, SEED000_VOLTAGE, rig_potentiometers,
                           seed000_spec)

SCENARIO = Scenario(
    name="observer",
    summary="seed 000's final poles with a full-order observer from measured x and θ (12-bit potentiometers), 0.30 m step",
    plant="quanser_ip01",
    duration=10.0,
    controller=PolePlacement(POLES_FINAL),
    estimator=Observer(SEED000_OBSERVER_POLES),
    sensors=rig_potentiometers,
    reference=Step(SEED000_STEP),
    input_limit=SEED000_VOLTAGE,
    spec=seed000_spec(),
    pendulum_band_floor=0.005,
    checks=EstimationError(after=0.5),
)

if __name__ == "__main__":
    main(SCENARIO)
