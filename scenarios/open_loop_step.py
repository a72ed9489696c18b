"""Seed 000, Fig. 7 (first case): a 1 V step from rest, no feedback.

Seed 000 expected, and its linear model showed, the pendulum falling to
the left (α decreasing) while the cart moves right. This scenario checks
those directions on the MuJoCo physics and holds the nonlinear and the
linear analytic models against it over the first 0.5 s.
"""

from invpend.checks import OpenLoopChecks
from invpend.metrics import Spec
from invpend.recipes import Hold
from invpend.scenario import Scenario, main
from invpend.sim import StopRules

CHECKS = OpenLoopChecks(window=0.5, theta_sign=-1, x_sign=+1)


SCENARIO = Scenario(
    name="open_loop_step",
    summary="seed 000 Fig. 7: 1 V step from rest — pendulum falls left, cart moves right; models vs MuJoCo",
    plant="quanser_ip01",
    duration=0.5,
    controller=Hold(1.0),
    timestep=1e-4,
    stop=StopRules(fall_angle=None),
    spec=Spec(info=()),
    checks=CHECKS,
    findings=CHECKS.findings,
)

if __name__ == "__main__":
    main(SCENARIO)
