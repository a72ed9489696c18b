"""Random but plausible cart-pole rigs, to try the tool on rigs it was not tuned on.

:func:`random_rig` draws every physical value of a DC-motor rig (or a
force-driven one) uniformly, or log-uniformly where a value spans decades,
within the ranges of :data:`RANGES` — from a desk-top kit to a 1.5 m lab
track — and returns a :class:`~invpend.params.Plant` like a plant file would.
The pendulum's inertia about its centre is a uniform rod's ``m·(2l)²/12``
times a factor (a mass at the tip lowers the ratio, a heavy pivot raises it).
"""
from __future__ import annotations

import math

import numpy as np

from invpend.errors import InvpendError
from invpend.params import Cart, ForceDrive, Motor, Pendulum, Plant

__all__ = ["RANGES", "random_rig"]

RANGES: dict[str, tuple[float, float, str]] = {
    "cart.mass": (0.3, 2.0, "uniform"),                       # kg
    "cart.viscous_friction": (0.0, 8.0, "uniform"),           # N·s/m
    "cart.travel": (0.6, 1.5, "uniform"),                     # m
    "pendulum.mass": (0.05, 0.4, "uniform"),                  # kg
    "pendulum.com_distance": (0.1, 0.4, "uniform"),           # m
    "pendulum.rod_factor": (0.6, 1.4, "uniform"),             # - (inertia / the uniform rod's)
    "pendulum.viscous_friction": (0.0, 0.004, "uniform"),     # N·m·s/rad
    "motor.torque_constant": (0.005, 0.05, "log"),            # N·m/A (= back_emf_constant, V·s/rad)
    "motor.resistance": (1.0, 10.0, "log"),                   # Ω
    "motor.rotor_inertia": (1e-7, 1e-5, "log"),               # kg·m²
    "motor.gear_ratio": (1.0, 10.0, "log"),                   # -
    "motor.pinion_radius": (0.005, 0.02, "uniform"),          # m
    "motor.voltage_limit": (6.0, 24.0, "uniform"),            # V
    "force.command_limit": (10.0, 60.0, "uniform"),           # units of u (N: the gain is 1)
}
"""Each field's range ``(low, high, how it is drawn)``."""


def random_rig(rng: np.random.Generator | int, *, drive: str = "motor", name: str | None = None) -> Plant:
    """A rig drawn from :data:`RANGES` (seeded: the same seed gives the same rig).

    Args:
        rng: a numpy Generator, or a seed for one.
        drive: "motor" (a DC motor through gear and pinion, u in volts) or "force" (F = u, limited).
        name: the plant's name; default "random rig <n>" with a number drawn from rng.
    """
    if not isinstance(rng, (np.random.Generator, int, np.integer)) or isinstance(rng, bool) or \
            (not isinstance(rng, np.random.Generator) and rng < 0):
        raise InvpendError(f"random_rig: the seed must be a whole number >= 0 or a numpy Generator, got {rng!r:.40}")
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng

    def draw(field: str) -> float:
        low, high, how = RANGES[field]
        return float(math.exp(rng.uniform(math.log(low), math.log(high))) if how == "log" else rng.uniform(low, high))

    cart = Cart(mass=draw("cart.mass"), viscous_friction=draw("cart.viscous_friction"), travel=draw("cart.travel"))
    m, l = draw("pendulum.mass"), draw("pendulum.com_distance")
    pendulum = Pendulum(mass=m, com_distance=l, inertia=m * (2 * l) ** 2 / 12 * draw("pendulum.rod_factor"),
                        viscous_friction=draw("pendulum.viscous_friction"))
    motor = force = None
    if drive == "motor":
        k = draw("motor.torque_constant")
        motor = Motor(torque_constant=k, back_emf_constant=k, resistance=draw("motor.resistance"), inductance=0.0,
                      rotor_inertia=draw("motor.rotor_inertia"), gear_ratio=draw("motor.gear_ratio"),
                      pinion_radius=draw("motor.pinion_radius"), voltage_limit=draw("motor.voltage_limit"))
    elif drive == "force":
        force = ForceDrive(gain=1.0, command_limit=draw("force.command_limit"))
    else:
        raise InvpendError(f"drive must be 'motor' or 'force', got {drive!r}")
    label = name or f"random rig {int(rng.integers(1_000_000))}"
    return Plant(name=label, source="invpend.rigs.random_rig", gravity=9.81, cart=cart, pendulum=pendulum,
                 motor=motor, force=force)
