"""The MuJoCo model of a plant: ``models/cartpole.xml`` with the plant's numbers.

The XML holds the structure (bodies, joints, the actuator, names); every
physical value in it is a placeholder that :func:`build_spec` overwrites
through :class:`mujoco.MjSpec`, element by name:

==================  ==========================================  =========
element             set from                                    unit
==================  ==========================================  =========
option.gravity      ``gravity``                                 m/s²
joint ``slider``    range ±``cart.travel``/2, damping           m, N·s/m,
                    ``cart.viscous_friction`` + the motor's     N
                    reflected, frictionloss the dry friction
                    (:attr:`Plant.coulomb_limits`)
joint ``hinge``     damping ``pendulum.viscous_friction``,      N·m·s/rad,
                    frictionloss ``pendulum.coulomb_friction``  N·m
body ``cart``       mass ``cart.mass``                          kg
body ``pendulum``   mass, centre at ``com_distance``,           kg, m,
                    inertia about the centre                    kg·m²
actuator ``drive``  motor: ``<dcmotor>``, gear Kg/r,            rad/m,
                    armature Jm, motorconst Kt Ke,              kg·m²,
                    resistance, inductance, ctrlrange ±limit    Ω, H, V
                    force: ``<motor>``, gain, ctrlrange         N/unit
==================  ==========================================  =========

MuJoCo's dcmotor uses one motor constant K = sqrt(Kt·Ke) for torque and
back-EMF; the analytic model uses Kt and Ke as given, so the two agree
only when Kt = Ke (as for an ideal motor in SI units). The friction-loss
constraints' softness (``solreffriction``, ``solimpfriction``) is the one
:func:`invpend.model.friction_force` models.
"""

from __future__ import annotations

import functools
import math
import warnings

import mujoco

from invpend.errors import MujocoWarning
from invpend.model import FRICTION_IMPEDANCE, FRICTION_TIME_CONSTANT
from invpend.paths import models_dir
from invpend.params import Plant

__all__ = ["build_model", "build_spec", "motor_constant_note"]

ROD_MIN_LENGTH = 0.05
"""Shortest rod drawn [m], for a pendulum balanced on its pivot (visual only)."""


def _mujoco_warning(text: str) -> None:
    warnings.warn(f"MuJoCo: {text.strip()}", MujocoWarning, stacklevel=2)


# MuJoCo's own handler appends its warnings to MUJOCO_LOG.TXT in whatever folder
# the tool runs from; this one makes them Python warnings (the CLI prints one line each).
mujoco.set_mju_user_warning(_mujoco_warning)


@functools.lru_cache(maxsize=1)
def _template() -> mujoco.MjSpec:
    """``models/cartpole.xml`` parsed once per process; each build edits a copy (parsing costs 0.5 ms, a copy 0.02 ms)."""
    return mujoco.MjSpec.from_file(str(models_dir() / "cartpole.xml"))


def build_spec(plant: Plant, timestep: float | None = None) -> mujoco.MjSpec:
    """The cart-pole MjSpec with every physical value taken from ``plant``.

    Args:
        plant: the rig.
        timestep: physics timestep [s]; None keeps the XML's 1 ms.
    """
    spec = _template().copy()
    half = plant.cart.travel / 2
    l = plant.pendulum.com_distance

    spec.option.gravity = [0.0, 0.0, -plant.gravity]
    if timestep is not None:
        spec.option.timestep = timestep

    slider = spec.joint("slider")
    slider.range = [-half, half]
    slider.damping = [plant.cart_viscous_total, 0.0, 0.0]
    hinge = spec.joint("hinge")
    hinge.damping = [plant.pendulum.viscous_friction, 0.0, 0.0]
    for joint, limit in zip((slider, hinge), plant.coulomb_limits):
        joint.frictionloss = limit
        joint.solref_friction = [FRICTION_TIME_CONSTANT, 1.0]
        joint.solimp_friction = [FRICTION_IMPEDANCE, FRICTION_IMPEDANCE, *joint.solimp_friction[2:]]

    spec.body("cart").mass = plant.cart.mass
    pend = spec.body("pendulum")
    pend.mass = plant.pendulum.mass
    pend.ipos = [0.0, 0.0, l]
    # About the rod's own axis: no effect on a hinge about y; kept below I for MuJoCo's A + B >= C check.
    axial = min(pend.inertia[2], plant.pendulum.inertia)
    pend.inertia = [plant.pendulum.inertia, plant.pendulum.inertia, axial]

    # Visual geometry follows the plant: a rod of length 2·l, stops at the travel ends.
    rod = max(2 * l, ROD_MIN_LENGTH)
    spec.geom("rod").fromto = [0.0, 0.0, 0.0, 0.0, 0.0, rod]
    spec.site("tip").pos = [0.0, 0.0, rod]
    cart_half = spec.geom("cart_box").size[0]
    track = spec.geom("track")
    track.size = [half + 2 * cart_half, track.size[1], track.size[2]]
    for name, side in (("stop_left", -1.0), ("stop_right", 1.0)):
        stop = spec.geom(name)
        stop.pos = [side * (half + cart_half + stop.size[0]), stop.pos[1], stop.pos[2]]

    drive = spec.actuator("drive")
    if plant.motor is not None:
        mot = plant.motor
        drive.set_to_dcmotor(
            motorconst=[mot.torque_constant, mot.back_emf_constant],
            resistance=mot.resistance,
            inductance=[mot.inductance, 0.0],
        )
        drive.gear[0] = mot.transmission
        drive.armature = mot.rotor_inertia
    else:
        drive.set_to_motor()
        drive.gear[0] = 1.0
        drive.gainprm[0] = plant.force.gain
        drive.armature = 0.0
    drive.ctrllimited = True
    drive.ctrlrange = [-plant.input_limit, plant.input_limit]
    return spec


def motor_constant_note(plant: Plant) -> str | None:
    """Why MuJoCo's motor differs from the analytic one when Kt ≠ Ke, or None."""
    mot = plant.motor
    if mot is None or mot.torque_constant == mot.back_emf_constant:
        return None
    K = math.sqrt(mot.torque_constant * mot.back_emf_constant)
    return (f"MuJoCo's dcmotor uses one constant K = √(Kt·Ke) = {K:.4g} for torque and back-EMF; "
            f"Kt = {mot.torque_constant:.4g} N·m/A, Ke = {mot.back_emf_constant:.4g} V·s/rad "
            f"(MuJoCo's torque per ampere is K/Kt = {K / mot.torque_constant:.4g} times the analytic model's, "
            f"its back-EMF K/Ke = {K / mot.back_emf_constant:.4g} times)")


def build_model(plant: Plant, timestep: float | None = None) -> mujoco.MjModel:
    """Compile the plant's MuJoCo model (see :func:`build_spec`)."""
    return build_spec(plant, timestep).compile()
