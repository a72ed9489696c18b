"""A square-wave cart reference close to the track ends, by model-predictive control.

On the IP01's ±0.457 m track the reference steps every 5 s through
+0.35 m, 0, −0.35 m, 0: each plateau at an end is 0.107 m from its stop,
inside the MPC's soft cart limit (85 % of half the travel, 0.388 m). The MPC
of ``mpc_step`` (input hard at 3.5 V, |θ| ≤ 0.3 rad soft) plans every move
inside those limits. The checks give the peak voltage, the closest approach
to the end stops, the steady-state error before each change and the solve
times. A full ±0.35 m square wave (0.70 m moves) is beyond this MPC: on the
first move down its plans need slack (0.3 m beyond the soft limit) and the
cart reaches the end stop, and so it does at ±0.30 m; 0.55 m from rest is
the largest move shown (``mpc_step``).
"""

from invpend.checks import TrackingSteps
from invpend.mpc import MPC, MPCChecks
from invpend.recipes import Piecewise
from invpend.scenario import Scenario, main
from invpend.seeds import SEED000_VOLTAGE

LEVEL, HOLD = 0.35, 5.0  # [m], [s]
CHECKS = MPCChecks()
STEADY = TrackingSteps(tail=0.5, tolerance=0.02)


def checks(plant, runs):
    return CHECKS(plant, runs) + STEADY(plant, runs)


SCENARIO = Scenario(
    name="mpc_tracking",
    summary="MPC (OSQP): steps through +0.35, 0, −0.35, 0 m on the ±0.457 m track within 3.5 V, how close to the stops",
    plant="quanser_ip01",
    duration=20.0,
    controller=MPC(),
    reference=Piecewise(((0.0, LEVEL), (HOLD, 0.0), (2 * HOLD, -LEVEL), (3 * HOLD, 0.0))),
    input_limit=SEED000_VOLTAGE,
    checks=checks,
)

if __name__ == "__main__":
    main(SCENARIO)
