"""Seed 000, Fig. 7 (second case): released at 10° with no input.

Seed 000 expected the pendulum to keep falling (to the right, the side it
was tilted to) while the cart moves left. This scenario checks those
directions on the MuJoCo physics and holds the nonlinear and the linear
analytic models against it over the first 0.5 s.
"""

import math

from invpend.checks import OpenLoopChecks
from invpend.metrics import Spec
from invpend.recipes import Hold
from invpend.scenario import Scenario, main
from invpend.sim import StopRules

CHECKS = OpenLoopChecks(window=0.5, theta_sign=+1, x_sign=-1)


SCENARIO = Scenario(
    name="open_loop_tilt",
    summary="seed 000 Fig. 7: released at 10°, no input — pendulum keeps falling, cart moves left; models vs MuJoCo",
    plant="quanser_ip01",
    duration=0.5,
    x0=(0.0, math.radians(10.0), 0.0, 0.0),
    controller=Hold(0.0),
    timestep=1e-4,
    stop=StopRules(fall_angle=None),
    spec=Spec(info=()),
    checks=CHECKS,
    findings=CHECKS.findings,
)

if __name__ == "__main__":
    main(SCENARIO)
