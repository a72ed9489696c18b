"""MuJoCo's own linearisation of a plant, continuous and discrete time, kept apart.

- :func:`linearize_mujoco`: **continuous time**, ``(A, B)`` of
  ``ṡ = f(s, u)`` by central differences of what ``mj_forward`` computes
  (``qvel``, ``qacc`` and, with inductance, ``act_dot``) around an
  equilibrium. Comparable with :func:`invpend.model.linearize`.
- :func:`transition_mujoco`: **discrete time**, ``(Ad, Bd)`` of the map
  ``s[k+1] = F(s[k], u[k])`` of one physics step, from
  ``mujoco.mjd_transitionFD``. Comparable with
  :func:`invpend.model.linearize_discrete`, never with a continuous pair.

State order in both: ``[x, θ, ẋ, θ̇]`` (+ motor current), addressed by
joint and actuator name.

MuJoCo's dcmotor always computes its force from the current predicted at
the end of the step (``actearly``, which it does not allow to be turned
off). The continuous-time derivative is the limit of a vanishing step, so
:func:`linearize_mujoco` evaluates the model with a timestep of
:data:`CONTINUOUS_TIMESTEP`, where that prediction equals the present
current to about 1e-8 relative.

Both leave dry friction (joint ``frictionloss``) out, as
:func:`invpend.model.linearize` does: at rest it sticks, and a derivative
taken there describes a cart held by its friction, not the plant a
controller moves (the friction-loss flag is disabled on the model
differenced).
"""

from __future__ import annotations

import mujoco
import numpy as np

from invpend.errors import InvpendError
from invpend.mjcf import build_model
from invpend.model import operating_point
from invpend.params import Plant
from invpend.state import StateMap

__all__ = ["CONTINUOUS_TIMESTEP", "linearize_mujoco", "transition_mujoco"]

CONTINUOUS_TIMESTEP = 1e-12
"""Timestep [s] used to read continuous-time derivatives out of ``mj_forward``."""

_EPS = 1e-5


def _linearised_model(plant: Plant, timestep: float) -> mujoco.MjModel:
    model = build_model(plant, timestep=timestep)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    return model


def _derivative(model, data, smap: StateMap, s, u) -> np.ndarray:
    smap.write(data, s)
    data.ctrl[smap.drive] = u
    mujoco.mj_forward(model, data)
    return smap.derivative(data)


def linearize_mujoco(plant: Plant, about: str = "upright") -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time ``(A, B)`` of the MuJoCo model, by central differences.

    Args:
        plant: the rig.
        about: "upright" or "hanging".

    Returns:
        ``A`` (n×n), ``B`` (n×1) in the state order of
        :func:`invpend.model.linearize`.
    """
    model = _linearised_model(plant, CONTINUOUS_TIMESTEP)
    data = mujoco.MjData(model)
    smap = StateMap.of(model)
    s0 = operating_point(plant, about)
    n = len(s0)
    A = np.zeros((n, n))
    for j in range(n):
        ds = np.zeros(n)
        ds[j] = _EPS
        A[:, j] = (_derivative(model, data, smap, s0 + ds, 0.0) - _derivative(model, data, smap, s0 - ds, 0.0)) / (2 * _EPS)
    B = ((_derivative(model, data, smap, s0, _EPS) - _derivative(model, data, smap, s0, -_EPS)) / (2 * _EPS))[:, None]
    return A, B


def transition_mujoco(plant: Plant, timestep: float, about: str = "upright") -> tuple[np.ndarray, np.ndarray]:
    """Discrete-time ``(Ad, Bd)`` of one MuJoCo step of ``timestep`` [s] (``mjd_transitionFD``).

    The model's integrator (implicitfast, see ``models/cartpole.xml``) is
    what this map describes; no control callback may be installed while
    it runs, since MuJoCo would call it inside the differencing.
    """
    if mujoco.get_mjcb_control() is not None:
        raise InvpendError("a MuJoCo control callback is installed; remove it before linearising")
    model = _linearised_model(plant, timestep)
    data = mujoco.MjData(model)
    smap = StateMap.of(model)
    smap.write(data, operating_point(plant, about))
    mujoco.mj_forward(model, data)
    nx = 2 * model.nv + model.na
    A = np.zeros((nx, nx))
    B = np.zeros((nx, model.nu))
    mujoco.mjd_transitionFD(model, data, _EPS, True, A, B, None, None)
    # mjd_transitionFD orders its state [dq (nv), qvel (nv), act (na)].
    order = [smap.x_dof, smap.theta_dof, model.nv + smap.x_dof, model.nv + smap.theta_dof]
    if smap.current_act is not None:
        order.append(2 * model.nv + smap.current_act)
    return A[np.ix_(order, order)], B[order][:, [smap.drive]]
