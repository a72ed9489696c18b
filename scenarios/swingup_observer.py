"""Swing-up and catch from measured x and θ only, on quantised, noisy sensors.

As ``swingup``, but the controller sees only a 12-bit potentiometer on the
cart and a 4096-count encoder on the pendulum (an encoder: the angle runs
through many turns while swinging), each with noise, through one
estimator for both modes: an observer on the nonlinear model with a
constant correction gain (error poles −40…−43 1/s at upright), its angle
innovation wrapped, started at hanging at rest. Same verdict, including
48 of 50 random hanging starts caught.
"""

import math

from invpend.checks import SwingUpChecks
from invpend.metrics import Spec
from invpend.params import Plant
from invpend.recipes import SwingUp, SwingUpObserver
from invpend.scenario import Scenario, main
from invpend.sensors import Sensors, adc, encoder
from invpend.sim import StopRules

CHECK = SwingUpChecks()


def sensors(plant: Plant) -> Sensors:
    """12-bit potentiometer over the track (a count of noise), 4096-count encoder (1 mrad of noise)."""
    half = plant.cart.travel / 2
    return Sensors(position=adc(12, -half, half, noise_std=2 * half / 4096),
                   angle=encoder(4096 / (2 * math.pi), noise_std=1e-3))


def findings(plant, runs):
    run = runs[0]
    if CHECK.caught(plant, run.trace):
        return [f"From the sensors alone the pendulum is caught at t = {CHECK.catch_time(run.trace):.2f} s and balanced "
                "within the margins; one nonlinear observer serves swing-up and balance."]
    return [f"{plant.name} is not swung up within its limits: {CHECK.diagnosis(plant, run)}."]


SCENARIO = Scenario(
    name="swingup_observer",
    summary="swing-up and catch from measured x and θ (noisy potentiometer + encoder) via a nonlinear observer",
    plant="quanser_ip01",
    duration=15.0,
    x0=(0.0, math.pi, 0.0, 0.0),
    controller=SwingUp(),
    estimator=SwingUpObserver(),
    sensors=sensors,
    stop=StopRules(fall_angle=None),
    spec=Spec(info=("u_peak_commanded", "saturation_time")),
    checks=CHECK,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
