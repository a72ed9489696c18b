"""Seed 000's final pole set on a 0.30 m cart step, with the full state.

Seed 000 (UERJ 2010) places the poles at {−2.5 ± 1.65j, −10, −9} and asks,
for a 0.30 m cart step with |u| ≤ 3.5 V and |x| ≤ 0.45 m: settling < 5 s
(cart and pendulum), cart rise time < 1 s, pendulum peak ≤ 0.35 rad,
steady-state error ≤ 2 %.
"""

from invpend.recipes import PolePlacement, Step
from invpend.scenario import Scenario, main
from invpend.seeds import POLES_FINAL, SEED000_STEP, SEED000_VOLTAGE, seed000_spec

SCENARIO = Scenario(
    name="pole_placement",
    summary="seed 000's final poles {-2.5±1.65j, -10, -9}: 0.30 m cart step, full state, |u| ≤ 3.5 V",
    plant="quanser_ip01",
    duration=10.0,
    controller=PolePlacement(POLES_FINAL),
    reference=Step(SEED000_STEP),
    input_limit=SEED000_VOLTAGE,
    spec=seed000_spec(),
)

if __name__ == "__main__":
    main(SCENARIO)
