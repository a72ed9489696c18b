"""Seed 000's step inside its limits by model-predictive control, and a larger step only MPC completes.

Seed 000's specification is a set of constraints as much as a set of times:
|u| ≤ 3.5 V and |x| ≤ 0.45 m. Pole placement and the LQR meet them on the
0.30 m step only by tuning (seed 000's final poles ask 3.7 V at the step and
are clamped). The MPC (:mod:`invpend.mpc`) plans within them: the input limit
hard, the track (85 % of half the travel) and |θ| ≤ 0.3 rad soft, over a
0.9 s horizon, a QP every 90 ms solved by OSQP.

Variants: the 0.30 m step with the full state and with the observer on the
12-bit potentiometers; then a 0.55 m step (from −0.275 m to +0.275 m) by the
MPC, by seed 000's final poles and by the LQR with the MPC's own weights,
both clamped. The clamped designs are informative: by hand (``x0`` and the
step changed) seed 000's poles manage up to a 0.50 m step and the LQR up to
0.45 m; at 0.55 m both leave the track or drop the pendulum.
"""

from invpend.mpc import MPC, MPCChecks
from invpend.recipes import LQR, Observer, PolePlacement, Step
from invpend.reports import format_limit, format_value
from invpend.scenario import Scenario, Variant, main
from invpend.seeds import POLES_FINAL, SEED000_OBSERVER_POLES, SEED000_STEP, SEED000_VOLTAGE, rig_potentiometers, \
    seed000_spec

LARGE = 0.55  # [m], from −LARGE/2 to +LARGE/2
CONTROLLER = MPC()
CHECKS = MPCChecks()


def findings(plant, runs):
    by = {r.label: r for r in runs}
    out = []
    volts = f" {plant.input_unit}" if plant.input_unit else ""  # a force drive's command has no unit
    big = [r for r in runs if r.label.startswith(f"{LARGE:g} m")]
    for r in big:
        verdict = "completes it within the spec" if all(row.passed for row in r.scenario.spec.check(r.values)) \
            else f"does not ({r.trace.stop_reason or 'misses the spec'})"
        out.append(f"On the {LARGE:g} m step, {r.label.split(', ', 1)[1]} {verdict}; largest |x| "
                   f"{abs(r.trace.state[:, 0]).max():.3f} m of ±{plant.cart.travel / 2:.3f} m, peak |u| "
                   f"{abs(r.trace.u_applied).max():.2f}{volts}.")
    half = plant.cart.travel / 2
    soft = CONTROLLER.track_fraction * half
    beyond = [f"the {what}'s target {x:.3g} m" for what, x in (("0.30 m step", SEED000_STEP), (f"{LARGE:g} m step", LARGE / 2))
              if x > soft]
    if beyond:
        out.append(f"On this rig's ±{half:.3g} m track the MPC keeps |x| ≤ {soft:.3g} m (soft, "
                   f"{100 * CONTROLLER.track_fraction:.0f} % of half the travel): {' and '.join(beyond)} "
                   f"{'lie' if len(beyond) > 1 else 'lies'} beyond it, so the cart stops short.")
    mpc = by.get("0.3 m, full state")
    if mpc is not None:
        poles = PolePlacement(POLES_FINAL)(plant, mpc.scenario.control_period, SEED000_VOLTAGE)
        asked = abs(float(poles.gain.K.ravel()[0]) * SEED000_STEP)  # u at the step, from rest: K_x · r
        needs, limit = abs(mpc.trace.u_commanded).max(), mpc.trace.input_limit
        poles_said = f"more than the {limit:g}{volts} limit" if asked > limit else f"within the {limit:g}{volts} limit"
        used = (f"the MPC needs at most {needs:.2f}{volts}" if mpc.trace.completed else
                f"the MPC's run stopped at t = {mpc.trace.t[-1]:.3f} s ({mpc.trace.stop_reason}), commanding up to "
                f"{needs:.2f}{volts} before it")
        out.insert(0, f"On seed 000's 0.30 m step {used}; seed 000's poles ask "
                      f"{asked:.2f}{volts} at the step's first sample (K_x·r), {poles_said} (what they ask later, "
                      "pole_placement shows).")
    for r in runs:  # a judged variant that fails says on what: its table row alone left the verdict unexplained
        failed = [row for row in r.scenario.spec.check(r.values) if not row.passed]
        if failed and not r.informative and not r.label.startswith(f"{LARGE:g} m"):
            what = f"On seed 000's 0.30 m step, {r.label.split(', ', 1)[1]}" if ", " in r.label else "The run"
            out.append(f"{what} misses the spec: "
                       + "; ".join(f"{row.name} {format_value(row)}, {format_limit(row)}" for row in failed) + ".")
    return out


SCENARIO = Scenario(
    name="mpc_step",
    summary="MPC (OSQP) within 3.5 V and the track: seed 000's 0.30 m step, and a 0.55 m step the clamped designs lose",
    plant="quanser_ip01",
    duration=10.0,
    controller=CONTROLLER,
    reference=Step(SEED000_STEP),
    input_limit=SEED000_VOLTAGE,
    spec=seed000_spec(),
    variants=(
        Variant("0.3 m, full state"),
        Variant("0.3 m, observer", {"estimator": Observer(SEED000_OBSERVER_POLES), "sensors": rig_potentiometers,
                                    "pendulum_band_floor": 0.005}),
        Variant(f"{LARGE:g} m, MPC", {"x0": (-LARGE / 2, 0.0, 0.0, 0.0), "reference": Step(LARGE / 2)}),
        Variant(f"{LARGE:g} m, seed 000's poles clamped", {"x0": (-LARGE / 2, 0.0, 0.0, 0.0),
                                                         "reference": Step(LARGE / 2),
                                                         "controller": PolePlacement(POLES_FINAL)}, informative=True),
        Variant(f"{LARGE:g} m, LQR with the MPC's weights clamped",
                {"x0": (-LARGE / 2, 0.0, 0.0, 0.0), "reference": Step(LARGE / 2),
                 "controller": LQR(q=CONTROLLER.q, r=CONTROLLER.r)}, informative=True),
    ),
    checks=CHECKS,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
