"""LQG: LQR with a steady-state Kalman filter on noisy, quantised potentiometers.

The same balance (LQR, Q = I, R = 0.1, from 0.05 rad) runs twice on the
same sensor noise (same seed): once with the Kalman filter, once with seed
000's filtered derivative s/(0.03 s + 1). The filter's measurement noise is
the sensors' own (one count of noise plus quantisation, q²/12); its
process noise, unmodelled accelerations of 1 m/s² and 1 rad/s². The
verdict needs the Kalman filter's RMS velocity errors below the filtered
derivative's.
"""

from invpend.checks import EstimatorComparison
from invpend.metrics import Spec
from invpend.recipes import LQR, DirtyDerivativeRecipe, Kalman
from invpend.scenario import Scenario, Variant, main
from invpend.seeds import SEED000_DERIVATIVE_TAU, rig_potentiometers

CHECK = EstimatorComparison(better="Kalman", worse="derivative", after=0.5)


def findings(plant, runs):
    rows = {r.name: r.value for r in CHECK(plant, runs)}

    def compared(ratio: float) -> str:  # ratio: the Kalman filter's RMS error over the derivative's
        return f"{1 / ratio:.1f}× closer to the truth" if ratio <= 1 else f"{ratio:.1f}× further from the truth"

    out = ["On the same noise, against s/(0.03 s + 1) of the readings (RMS), the Kalman filter's cart velocity "
           f"estimate is {compared(rows['RMS dx/dt error, Kalman / derivative'])} and its pendulum velocity estimate "
           f"{compared(rows['RMS dθ/dt error, Kalman / derivative'])}."]
    stopped = [r for r in runs if r.trace.stop_reason]
    if stopped:
        out.append("The RMS errors cover different stretches: " + "; ".join(
            f"the {r.label} run stopped at t = {r.trace.t[-1]:.3f} s ({r.trace.stop_reason})" for r in stopped) + ".")
    return out


SCENARIO = Scenario(
    name="kalman_balance",
    summary="LQG (LQR + steady-state Kalman filter) on 12-bit noisy potentiometers vs the filtered derivative, same noise",
    plant="quanser_ip01",
    duration=10.0,
    x0=(0.0, 0.05, 0.0, 0.0),
    controller=LQR(r=0.1),
    sensors=rig_potentiometers,
    seed=1,
    spec=Spec(final_theta=0.02, info=()),
    variants=(
        Variant("Kalman", {"estimator": Kalman(rig_potentiometers.variances, acceleration_noise=(1.0, 1.0))}),
        Variant("derivative", {"estimator": DirtyDerivativeRecipe(SEED000_DERIVATIVE_TAU)}),
    ),
    checks=CHECK,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
