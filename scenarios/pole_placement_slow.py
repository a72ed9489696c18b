"""Seed 000's first pole set, {−0.8 ± 0.6j, −10, −20}: too slow.

The seed chose σ = 0.8 from ts = 4/σ = 5 s and found the response too
slow and the voltage too small to move the real cart. This scenario
reproduces that: it passes when the cart misses the 1 s rise time and
the pendulum the 5 s settling time, while the pendulum peak stays within
its bound (as the seed reports).
"""

from invpend.recipes import PolePlacement, Step
from invpend.scenario import Scenario, main
from invpend.seeds import POLES_FIRST, SEED000_STEP, SEED000_VOLTAGE, seed000_spec

SCENARIO = Scenario(
    name="pole_placement_slow",
    summary="seed 000's first poles {-0.8±0.6j, -10, -20}: shown too slow (misses the rise time, as the seed found)",
    plant="quanser_ip01",
    duration=10.0,
    controller=PolePlacement(POLES_FIRST),
    reference=Step(SEED000_STEP),
    input_limit=SEED000_VOLTAGE,
    spec=seed000_spec(),
    expect_fail=("cart_rise_time", "pendulum_settling_time"),
)

if __name__ == "__main__":
    main(SCENARIO)
