"""Seed 000's final pole set on a 0.30 m cart step, with the full state.

Seed 000 (UERJ 2010) places the poles at {−2.5 ± 1.65j, −10, −9} and asks,
for a 0.30 m cart step with |u| ≤ 3.5 V and |x| ≤ 0.45 m: settling < 5 s
(cart and pendulum), cart rise time < 1 s, pendulum peak ≤ 0.35 rad,
steady-state error ≤ 2 %.
"""

from invpend.metrics import Spec
from invpend.recipes import PolePlacement, Step
from invpend.scenario import Scenario, main

SCENARIO = Scenario(
    name="pole_placement",
    summary="seed 000's final poles {-2.5±1.65j, -10, -9}: 0.30 m cart step, full state, |u| ≤ 3.5 V",
    plant="quanser_ip01",
    duration=10.0,
    controller=PolePlacement(poles=(-2.5 + 1.65j, -2.5 - 1.65j, -10, -9)),
    reference=Step(0.30),
    input_limit=3.5,
    spec=Spec.seed000(),
)

if __name__ == "__main__":
    main(SCENARIO)
