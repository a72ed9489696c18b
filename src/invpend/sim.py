"""Stepping MuJoCo: the only module that calls ``mj_step``.

:func:`rollout` runs the plant open loop (a constant input) and returns the
state at every physics step. The closed loop lives here too.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from invpend.errors import InvpendError
from invpend.mjcf import build_model
from invpend.params import Plant
from invpend.state import StateMap

__all__ = ["rollout", "steps_in"]


def steps_in(duration: float, timestep: float) -> int:
    """Whole number of ``timestep`` in ``duration``, or an error if it is not one."""
    n = round(duration / timestep)
    if n < 1 or not math.isclose(n * timestep, duration, rel_tol=1e-9, abs_tol=1e-12):
        raise InvpendError(f"duration {duration:g} s is not a whole number of {timestep:g} s steps")
    return n


def rollout(plant: Plant, x0, duration: float, *, timestep: float = 1e-3, u: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Simulate the plant in MuJoCo with a constant input.

    Args:
        plant: the rig.
        x0: initial state ``[x, θ, ẋ, θ̇(, i)]`` [m, rad, m/s, rad/s, A].
        duration: simulated time [s], a whole number of timesteps.
        timestep: physics timestep [s].
        u: input held throughout [V or force command].

    Returns:
        ``t`` (N+1,) [s] and the states ``X`` (N+1, n).
    """
    model = build_model(plant, timestep=timestep)
    data = mujoco.MjData(model)
    smap = StateMap.of(model)
    smap.write(data, x0)
    data.ctrl[smap.drive] = u
    n = steps_in(duration, timestep)
    X = np.empty((n + 1, smap.size))
    smap.read(data, X[0])
    for k in range(n):
        mujoco.mj_step(model, data)
        smap.read(data, X[k + 1])
    return np.arange(n + 1) * timestep, X
