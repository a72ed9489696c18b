"""Swing-up and catch within the rig's voltage and track limits (seed 002's first control problem).

From hanging at rest, energy shaping (Åström & Furuta) pumps the pendulum
up while a track guard keeps the cart within 70 % of the half-travel; when
the state enters the catch region of the balancing LQR (a level set of its
Riccati solution, twice the largest on which its command stays within the
voltage limit) the controller switches to balance, and back if the
pendulum falls again. Full state. Judged: caught by 10 s; from 5 s after
the catch |θ| < 0.05 rad and |x| within 10 % of the half-travel (0.046 m on
quanser_ip01's 0.914 m track); the cart within 90 % of the half-travel; |u|
within the plant's own limit; and 48 of 50 random hanging starts (the cart
within ±0.1 m, or a quarter of the half-travel if less) passing the same
margins. On a plant that cannot do it within
its limits, the finding says so: infeasible when even ideal pumping within
the swing-up's acceleration bound needs more than half the 10 s (rows
"ideal pumping time within a_max", "feasible by the rule"), else
which budget ran out or, when none did, what the run shows (a command kept
small, the energy still rising at the end, or levelled off against the
losses it names); caught in time, which margin failed after; the campaign's finding
says how many starts passed every margin (naming them) and, for the others,
whether they were caught and which margin they failed by how much. ``--seed``
moves the campaign's starts and noise.
"""

import math

from invpend.checks import SwingUpChecks
from invpend.metrics import Spec
from invpend.recipes import SwingUp
from invpend.scenario import Scenario, main
from invpend.sim import StopRules

CHECK = SwingUpChecks()


def findings(plant, runs):
    run = runs[0]
    t_catch = CHECK.catch_time(run.trace)
    ended = float(run.trace.t[-1])
    if t_catch == math.inf and run.trace.completed and ended < CHECK.deadline:
        return [f"The {ended:g} s run is too short to judge the swing-up: it is allowed {CHECK.deadline:g} s "
                "(give a longer --duration); the random starts, run as long, fail for the same reason."]
    campaign = [CHECK.campaign_finding(plant, run)] if CHECK.campaign else []  # after: the starts run as long
    if CHECK.passed(plant, run.trace):
        turns = len([e for e in run.trace.events if e[1] == "mode"])
        how = "from the sensors alone, through one nonlinear observer for both modes" if run.estimator else "full state"
        _, needed, feasible = CHECK.feasibility(run.controller)
        rule = [] if feasible else [
            f"The feasibility rule called this rig infeasible (ideal pumping needs {needed:.3g} s, more than half the "
            f"{CHECK.deadline:g} s allowed), yet it was caught in time: the rule, which leaves room for a catch that "
            "takes up to twice the ideal, is conservative here."]
        return [f"From hanging at rest ({how}) the pendulum is caught at t = {t_catch:.2f} s "
                f"({turns} mode switch{'es' if turns != 1 else ''}) and balanced within the margins."] + rule + campaign
    swung = "is swung up and caught in time but fails a margin after" if t_catch <= CHECK.deadline else \
        "is not swung up within its limits"
    why = CHECK.infeasible(plant, run) or f"{plant.name} {swung}: {CHECK.diagnosis(plant, run)}"
    return [why + "."] + campaign


SCENARIO = Scenario(
    name="swingup",
    summary="energy swing-up from hanging and LQR catch within the voltage and track limits; 50 random starts",
    plant="quanser_ip01",
    duration=15.0,
    x0=(0.0, math.pi, 0.0, 0.0),
    controller=SwingUp(),
    stop=StopRules(fall_angle=None),
    spec=Spec(info=("u_peak_commanded", "saturation_time")),
    checks=CHECK,
    sample_checks=CHECK.margins,  # a sweep's sample: the catch, the balance after it, the track, the input
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
