"""Fitting plant parameters so the MuJoCo model reproduces a recorded trajectory.

A recording is the input applied to the rig and what its sensors read —
time t [s], voltage u [V], cart position x [m], pendulum angle θ [rad] —
from a CSV file (columns ``t, voltage, x, theta``) or from an ``.rrd`` the
tool wrote (the applied input and the measured series). The chosen plant
fields are adjusted by ``scipy.optimize.least_squares`` over MuJoCo
rollouts driven by the recorded input from the recorded initial position
(at rest), minimising the misfit in x and θ, each scaled by its own spread.
Parameters are searched as log-factors of the starting plant, so they stay
positive; the confidence intervals come from the Jacobian at the solution.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from invpend.csvfile import read_columns
from invpend.errors import InvpendError
from invpend.params import Plant
from invpend.sim import rollout

__all__ = ["PlantFit", "Recording", "fit_plant", "read_recording", "write_fitted_plant"]


class RecordingError(InvpendError):
    """A recording that cannot be used."""


@dataclass(frozen=True)
class Recording:
    """A measured trajectory, one row per sample.

    Attributes:
        t: sample times [s], evenly spaced from 0.
        u: input applied over each sample period [V or force command].
        x: measured cart position [m].
        theta: measured pendulum angle [rad].
        source: where it came from.
    """

    t: np.ndarray
    u: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    source: str = ""

    @property
    def period(self) -> float:
        return float(self.t[1] - self.t[0])


def _check(t, source) -> None:
    if len(t) < 10:
        raise RecordingError(f"{source}: {len(t)} samples; a fit needs at least 10")
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-6, atol=1e-9) or dt[0] <= 0:
        bad = int(np.argmax(np.abs(dt - dt[0]) > 1e-9)) + 2
        raise RecordingError(f"{source}: row {bad}: samples must be evenly spaced in t")


def _read_csv(path: Path) -> Recording:
    cols = read_columns(path, ("t", "voltage", "x", "theta"), RecordingError)
    t = cols["t"]
    _check(t, path)
    return Recording(t - t[0], cols["voltage"], cols["x"], cols["theta"], str(path))


def _read_rrd(path: Path) -> Recording:
    from invpend.record import read_series  # rerun is imported only for .rrd input

    series = read_series(path)
    for entity in ("/cart/position", "/pendulum/angle", "/input/voltage"):
        if entity not in series:
            raise RecordingError(f"{path}: no {entity[1:]} series; is this a recording written by invpend?")
    measured = 2 if "/estimation_error" in series else 1  # [true, (estimated), measured, ...]
    t, position = series["/cart/position"]
    _check(t, path)
    return Recording(t - t[0], series["/input/voltage"][1][:, 1],  # [commanded, applied, ...]
                     position[:, measured], series["/pendulum/angle"][1][:, measured], str(path))


def read_recording(path: str | Path) -> Recording:
    """A recording from a CSV (``t, voltage, x, theta``) or an invpend ``.rrd``."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    return _read_rrd(path) if path.suffix == ".rrd" else _read_csv(path)


@dataclass(frozen=True)
class PlantFit:
    """The result of a plant fit.

    Attributes:
        plant: the fitted plant.
        fields: the fitted fields, in order.
        start, value: their starting and fitted values.
        low, high: 95 % confidence intervals.
        residual_before, residual_after: RMS of the scaled misfit [-].
        rms_x, rms_theta: RMS misfit after the fit [m, rad].
    """

    plant: Plant
    fields: tuple[str, ...]
    start: np.ndarray
    value: np.ndarray
    low: np.ndarray
    high: np.ndarray
    residual_before: float
    residual_after: float
    rms_x: float
    rms_theta: float


def fit_plant(recording: Recording, plant: Plant, fields: list[str], *, timestep: float | None = None) -> PlantFit:
    """Fit ``fields`` of ``plant`` to the recording (see module docstring).

    Args:
        recording: what the rig did.
        plant: the starting plant (the fit keeps every other field).
        fields: dotted plant fields, e.g. ``["cart.viscous_friction", "pendulum.com_distance"]``.
        timestep: physics step [s]; default the recording's sample period.
    """
    if not fields:
        raise InvpendError("--fit: name at least one plant field")
    start = np.array([plant.value(f) for f in fields])
    for f, v in zip(fields, start):
        if v <= 0:
            raise InvpendError(f"--fit {f}: its starting value is {v:g}; give the plant a positive first guess")
    h = recording.period if timestep is None else timestep
    hold = round(recording.period / h)
    u = np.repeat(recording.u[:-1], hold)
    x0 = np.zeros(len(plant.state_names))
    x0[0], x0[1] = recording.x[0], recording.theta[0]
    duration = recording.t[-1]
    sx, sth = max(np.std(recording.x), 1e-6), max(np.std(recording.theta - np.mean(recording.theta)), 1e-6)

    def residual(z):
        trial = plant.with_values(dict(zip(fields, start * np.exp(z))))
        _, X = rollout(trial, x0, duration, timestep=h, u=u)
        X = X[::hold]
        return np.concatenate([(X[:, 0] - recording.x) / sx, (X[:, 1] - recording.theta) / sth])

    r0 = residual(np.zeros(len(fields)))
    sol = least_squares(residual, np.zeros(len(fields)), x_scale=0.1, diff_step=1e-4, xtol=1e-10, ftol=1e-10)
    r = sol.fun
    dof = max(1, len(r) - len(fields))
    s2 = float(r @ r) / dof
    try:
        cov = s2 * np.linalg.inv(sol.jac.T @ sol.jac)
        sz = np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        sz = np.full(len(fields), math.inf)
    tq = float(stats.t.ppf(0.975, dof))
    value = start * np.exp(sol.x)
    fitted = plant.with_values(dict(zip(fields, value)))
    n = len(recording.t)
    return PlantFit(
        plant=fitted, fields=tuple(fields), start=start, value=value,
        low=start * np.exp(sol.x - tq * sz), high=start * np.exp(sol.x + tq * sz),
        residual_before=float(np.sqrt(np.mean(r0**2))), residual_after=float(np.sqrt(np.mean(r**2))),
        rms_x=float(np.sqrt(np.mean((r[:n] * sx) ** 2))), rms_theta=float(np.sqrt(np.mean((r[n:] * sth) ** 2))),
    )


def write_fitted_plant(fit: PlantFit, source: Path, target: Path, recording: str) -> None:
    """Copy the plant file ``source`` to ``target`` with the fitted values in place, comments kept."""
    lines = source.read_text(encoding="utf-8").splitlines()
    for field, value, low, high in zip(fit.fields, fit.value, fit.low, fit.high):
        section, _, key = field.partition(".")
        note = f"# fitted to {recording}: 95 % {low:.4g} … {high:.4g}"
        current, done = "", False
        for k, line in enumerate(lines):
            header = re.match(r"\s*\[(\w+)\]", line)
            if header:
                if current == section and not done:
                    lines.insert(k, f"{key} = {value:.6g}  {note}")
                    done = True
                    break
                current = header.group(1)
                continue
            if current == section and re.match(rf"\s*{re.escape(key)}\s*=", line):
                lines[k] = f"{key} = {value:.6g}  {note}"
                done = True
                break
        if not done:
            lines.append(f"{key} = {value:.6g}  {note}")
    target.write_text("\n".join(lines) + "\n", encoding="utf-8")
