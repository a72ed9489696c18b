"""The plant state ``[x, θ, ẋ, θ̇(, i)]`` read from and written to MuJoCo, by name.

Addresses are looked up once by joint and actuator name (``slider``,
``hinge``, ``drive``), never by position in qpos/qvel.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["StateMap"]


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    index = mujoco.mj_name2id(model, kind, name)
    if index < 0:  # as the named accessors say it
        raise KeyError(f"the model has no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return index


@dataclass(frozen=True)
class StateMap:
    """Where each state entry lives in a compiled cart-pole model.

    Attributes:
        x_qpos, theta_qpos: addresses in ``qpos``.
        x_dof, theta_dof: addresses in ``qvel``/``qacc``.
        drive: actuator id of the drive (index into ``ctrl``).
        current_act: address of the motor current in ``act``, or None
            when the motor has no inductance.
    """

    x_qpos: int
    theta_qpos: int
    x_dof: int
    theta_dof: int
    drive: int
    current_act: int | None

    @classmethod
    def of(cls, model: mujoco.MjModel) -> StateMap:
        # by id into the model's arrays: the named accessors (model.joint("slider")) cost a run 30 µs
        slider, hinge, drive = (_id(model, kind, name) for kind, name in
                                ((mujoco.mjtObj.mjOBJ_JOINT, "slider"), (mujoco.mjtObj.mjOBJ_JOINT, "hinge"),
                                 (mujoco.mjtObj.mjOBJ_ACTUATOR, "drive")))
        act = int(model.actuator_actadr[drive])
        return cls(
            x_qpos=int(model.jnt_qposadr[slider]),
            theta_qpos=int(model.jnt_qposadr[hinge]),
            x_dof=int(model.jnt_dofadr[slider]),
            theta_dof=int(model.jnt_dofadr[hinge]),
            drive=drive,
            current_act=act if act >= 0 else None,
        )

    @property
    def size(self) -> int:
        """Number of state entries, 4 or 5."""
        return 4 if self.current_act is None else 5

    def read(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """The state of ``data`` as ``[x, θ, ẋ, θ̇(, i)]``."""
        out = np.empty(self.size) if out is None else out
        out[0], out[1] = data.qpos[self.x_qpos], data.qpos[self.theta_qpos]
        out[2], out[3] = data.qvel[self.x_dof], data.qvel[self.theta_dof]
        if self.current_act is not None:
            out[4] = data.act[self.current_act]
        return out

    def write(self, data: mujoco.MjData, state) -> None:
        """Put ``[x, θ, ẋ, θ̇(, i)]`` into ``data`` (a missing current means 0)."""
        data.qpos[self.x_qpos], data.qpos[self.theta_qpos] = state[0], state[1]
        data.qvel[self.x_dof], data.qvel[self.theta_dof] = state[2], state[3]
        if self.current_act is not None:
            data.act[self.current_act] = state[4] if len(state) > 4 else 0.0

    def derivative(self, data: mujoco.MjData) -> np.ndarray:
        """``[ẋ, θ̇, ẍ, θ̈(, di/dt)]`` as computed by the last ``mj_forward``."""
        out = [data.qvel[self.x_dof], data.qvel[self.theta_dof], data.qacc[self.x_dof], data.qacc[self.theta_dof]]
        if self.current_act is not None:
            out.append(data.act_dot[self.current_act])
        return np.array(out)
