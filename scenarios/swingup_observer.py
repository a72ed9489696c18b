"""Swing-up and catch from measured x and θ only, on quantised, noisy sensors.

As ``swingup``, but the controller sees only a 12-bit potentiometer on the
cart and a 4096-count encoder on the pendulum (an encoder: the angle runs
through many turns while swinging), each with noise, through one
estimator for both modes: an observer on the nonlinear model with a
constant correction gain (error poles −40…−43 1/s at upright), its angle
innovation wrapped, started at hanging at rest. Same verdict, including
48 of 50 random hanging starts passing every margin.
"""

import math
from dataclasses import replace

from invpend.params import Plant
from invpend.recipes import SwingUpObserver
from invpend.catalogue import load_scenario
from invpend.scenario import main
from invpend.sensors import Sensors, adc, encoder


def sensors(plant: Plant) -> Sensors:
    """12-bit potentiometer over the track (a count of noise), 4096-count encoder (1 mrad of noise)."""
    half = plant.cart.travel / 2
    return Sensors(position=adc(12, -half, half, noise_std=2 * half / 4096),
                   angle=encoder(4096 / (2 * math.pi), noise_std=1e-3))


SCENARIO = replace(
    load_scenario("swingup"),
    name="swingup_observer",
    summary="swing-up and catch from measured x and θ (noisy potentiometer + encoder) via a nonlinear observer",
    estimator=SwingUpObserver(),
    sensors=sensors,
)

if __name__ == "__main__":
    main(SCENARIO)
