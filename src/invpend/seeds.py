"""What the three seed documents specify for their experiments.

Not physical values (those are in the plant files): pole sets, weights,
specifications, sensor set-ups and the modelling mistakes to reproduce.
The scenarios in ``scenarios/`` are built from these.

References:
    Seed 000: UERJ 2010, Quanser IP01, pole placement and observer.
    Seed 001: IFAM 2025, LQR and motor identification.
    Seed 002: USP LASI 2017, robust control and filtering (slides).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from invpend.metrics import Spec
from invpend.params import Plant
from invpend.sensors import Sensors, adc

__all__ = [
    "POLES_FINAL",
    "POLES_FIRST",
    "POLES_RIG",
    "SEED000_DERIVATIVE_TAU",
    "SEED000_OBSERVER_POLES",
    "SEED000_STEP",
    "SEED000_VOLTAGE",
    "SEED001_Q",
    "SEED001_R",
    "SeedMistakes",
    "rig_potentiometers",
    "seed000_spec",
]

POLES_FIRST = (-0.8 + 0.6j, -0.8 - 0.6j, -10.0, -20.0)
"""Seed 000's first pole set [1/s]: σ = 0.8 from ts = 4/σ = 5 s, too slow."""

POLES_FINAL = (-2.5 + 1.65j, -2.5 - 1.65j, -10.0, -9.0)
"""Seed 000's final design pole set [1/s]."""

POLES_RIG = (-5.0 + 1.65j, -5.0 - 1.65j, -8.0, -7.0)
"""The pole set seed 000 ended up with on the real rig [1/s]."""

SEED000_STEP = 0.30
"""Seed 000's cart reference step [m]."""

SEED000_VOLTAGE = 3.5
"""Seed 000's voltage specification |u| ≤ 3.5 V (a spec, not the motor's limit)."""

SEED000_DERIVATIVE_TAU = 0.03
"""Time constant of seed 000's filtered derivative s/(τs + 1) [s]."""

SEED000_OBSERVER_POLES = (-20.0, -21.0, -22.0, -23.0)
"""Observer poles [1/s]. Seed 000 does not give its own; these are about
twice as fast as the fastest controller pole, the usual rule."""

SEED001_Q = (1.0, 1.0, 1.0, 1.0)
"""Seed 001's LQR state weights, Q = I."""

SEED001_R = 0.1
"""Seed 001's LQR input weight: 0.1 in its code (its text says 1)."""


def seed000_spec() -> Spec:
    """Seed 000's specification for the 0.30 m cart step.

    Settling < 5 s for cart and pendulum, cart rise time < 1 s, pendulum
    peak ≤ 0.35 rad, steady-state error ≤ 2 %, |u| ≤ 3.5 V, |x| ≤ 0.45 m.
    """
    return Spec(cart_settling_time=5.0, pendulum_settling_time=5.0, cart_rise_time=1.0,
                pendulum_peak=0.35, steady_state_error=0.02, u_peak_applied=SEED000_VOLTAGE, x_peak=0.45)


@dataclass(frozen=True)
class RigPotentiometers:
    """Seed 000's rig: potentiometers read by 12-bit ADCs, about one count of noise.

    The cart potentiometer spans the track, the pendulum's ±π. Called with
    the plant, so the range follows the plant's travel.
    """

    bits: int = 12
    noise_counts: float = 1.0

    def __call__(self, plant: Plant) -> Sensors:
        half = plant.cart.travel / 2
        q_x, q_th = 2 * half / 2**self.bits, 2 * math.pi / 2**self.bits
        return Sensors(
            position=adc(self.bits, -half, half, noise_std=self.noise_counts * q_x),
            angle=adc(self.bits, -math.pi, math.pi, noise_std=self.noise_counts * q_th),
        )


    def variances(self, plant: Plant) -> tuple[float, float]:
        """Measurement noise variances of x and θ [m², rad²]: noise plus quantisation (q²/12)."""
        sensors = self(plant)
        return tuple(ch.noise_std**2 + ch.quantum**2 / 12 for ch in (sensors.position, sensors.angle))


rig_potentiometers = RigPotentiometers()


@dataclass(frozen=True)
class SeedMistakes:
    """The plant seed 000 designed on, with its two modelling mistakes.

    Attributes:
        inertia_about_pivot: the pendulum inertia about the pivot, m·(2l)²/3
            for a uniform rod, used where the equations need it about the
            centre of mass (Appendix B): m·l² is counted twice.
        back_emf_kg: the back-EMF force written with Kg instead of Kg²
            (eq. 17), i.e. the motor constant in the back-EMF divided by Kg.
    """

    inertia_about_pivot: bool = False
    back_emf_kg: bool = False

    def __call__(self, plant: Plant) -> Plant:
        changes = {}
        if self.inertia_about_pivot:
            p = plant.pendulum
            changes["pendulum.inertia"] = p.inertia + p.mass * p.com_distance**2
        if self.back_emf_kg and plant.motor is not None:
            changes["motor.back_emf_constant"] = plant.motor.back_emf_constant / plant.motor.gear_ratio
        return plant.with_values(changes)
