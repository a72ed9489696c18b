"""A run as a scope picture (matplotlib) and as a CSV file, without Rerun.

:func:`scope_figure` stacks x, θ and u over one time axis: the cart with
its reference and the track's end stops, the pendulum (wrapped, from
upright) with the settling band, the input commanded and applied with the
input limit; an optional prediction (e.g. the linear closed loop) dashed
over x and θ; units on every axis and the verdict in the title.
:func:`write_csv` / :func:`read_csv` keep a trace as text, a header of names
and units, every number at full precision.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from invpend.model import wrap
from invpend.trace import Trace

__all__ = ["CSV_COLUMNS", "linear_prediction", "read_csv", "scope_figure", "write_csv"]

CSV_COLUMNS: tuple[tuple[str, str], ...] = (
    ("t", "s"), ("x", "m"), ("theta", "rad"), ("x_dot", "m/s"), ("theta_dot", "rad/s"),
    ("x_measured", "m"), ("theta_measured", "rad"), ("reference", "m"), ("u_commanded", "V"),
    ("u_applied", "V"), ("current", "A"), ("saturated", "-"),
)
"""The columns of :func:`write_csv` and their units (u in V for a motor plant, command units otherwise)."""


def _columns(trace: Trace) -> np.ndarray:
    return np.column_stack([trace.t, trace.state[:, :4], trace.measured[:, :2], trace.reference,
                            trace.u_commanded, trace.u_applied, trace.current, trace.saturated.astype(float)])


def write_csv(trace: Trace, path: str | Path) -> Path:
    """Write the trace as CSV: a header ``name [unit]`` per column (:data:`CSV_COLUMNS`), then one row per sample.

    Numbers are written with 17 significant digits, so :func:`read_csv` gets them back exactly.
    """
    path = Path(path)
    unit_u = "V" if trace.plant.motor is not None else "-"
    header = [f"{name} [{unit_u if unit == 'V' else unit}]" for name, unit in CSV_COLUMNS]
    with path.open("w", newline="", encoding="utf-8") as f:
        out = csv.writer(f)
        out.writerow(header)
        out.writerows([[f"{v:.17g}" for v in row] for row in _columns(trace)])
    return path


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of a file :func:`write_csv` wrote, by name (without the unit)."""
    with Path(path).open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    names = [h.split(" [", 1)[0] for h in rows[0]]
    data = np.array(rows[1:], float).reshape(-1, len(names))
    return {name: data[:, j] for j, name in enumerate(names)}


def scope_figure(trace: Trace, *, title: str = "", verdict: str | None = None, band: float | None = None,
                 prediction: tuple[np.ndarray, np.ndarray] | None = None):
    """The scope picture of a run (a :class:`matplotlib.figure.Figure`; nothing is shown or saved).

    Args:
        trace: the run.
        title: what ran (scenario, variant).
        verdict: "PASS" / "FAIL", put in the title.
        band: half-width of the pendulum's settling band [rad], drawn around upright.
        prediction: ``(t, states)`` of a model's prediction (states (N, ≥2): x, θ), dashed.
    """
    from matplotlib.figure import Figure  # no pyplot: no global state, no backend choice

    unit_u = "V" if trace.plant.motor is not None else "command"
    fig = Figure(figsize=(8, 7), dpi=110, layout="constrained")
    ax_x, ax_th, ax_u = fig.subplots(3, 1, sharex=True)
    t = trace.t
    half = trace.plant.cart.travel / 2
    ax_x.plot(t, trace.state[:, 0], color="tab:blue", label="x", zorder=3)
    ax_x.plot(t, trace.measured[:, 0], color="tab:cyan", lw=0.7, label="x measured", zorder=2)
    ax_x.plot(t, trace.reference, color="black", lw=1, ls=":", label="reference")
    for side, label in ((-half, "end stops"), (half, None)):
        ax_x.axhline(side, color="tab:red", lw=1, ls="--", label=label)
    ax_x.set_ylabel("cart x [m]")
    theta = wrap(trace.state[:, 1])
    ax_th.plot(t, theta, color="tab:orange", label="θ", zorder=3)
    ax_th.plot(t, wrap(trace.measured[:, 1]), color="gold", lw=0.7, label="θ measured", zorder=2)
    if band is not None and math.isfinite(band):
        ax_th.axhspan(-band, band, color="tab:green", alpha=0.15, label=f"±{band:g} rad band")
    ax_th.set_ylabel("pendulum θ [rad]")
    if prediction is not None:
        tp, xp = prediction
        ax_x.plot(tp, xp[:, 0], color="black", ls="--", lw=0.9, label="linear prediction", zorder=4)
        ax_th.plot(tp, xp[:, 1], color="black", ls="--", lw=0.9, label="linear prediction", zorder=4)
    ax_u.plot(t, trace.u_commanded, color="tab:gray", lw=0.8, label="commanded")
    ax_u.plot(t, trace.u_applied, color="tab:purple", label="applied")
    for side, label in ((-trace.input_limit, "input limit"), (trace.input_limit, None)):
        ax_u.axhline(side, color="tab:red", lw=1, ls="--", label=label)
    ax_u.set_ylabel(f"input u [{unit_u}]")
    ax_u.set_xlabel("time t [s]")
    for ax in (ax_x, ax_th, ax_u):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    head = " — ".join(s for s in (title, verdict) if s)
    if trace.stop_reason:
        head += f"\nstopped at t = {t[-1]:.3f} s: {trace.stop_reason}" if len(t) else f"\n{trace.stop_reason}"
    fig.suptitle(head or "run")
    return fig


def linear_prediction(trace: Trace, A: np.ndarray, B: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t, states)``: the linear closed loop ``ẋ = A·x + B·u``, ``u = −K·(x − [r, 0, …])``, from the run's start.

    The model the design believed in, sampled at the run's control period (exact for the held reference),
    without the input clamp or the sensors: where the run leaves it, the nonlinearity, the clamp or the
    estimator is at work.
    """
    from scipy.linalg import expm

    n = A.shape[0]
    K = np.atleast_2d(K)[:, :n]
    Acl = A - B.reshape(n, -1) @ K
    drive = (B.reshape(n, -1) @ K[:, :1]).ravel()  # per metre of reference
    dt = trace.control_period
    block = expm(np.block([[Acl, drive[:, None]], [np.zeros((1, n + 1))]]) * dt)
    step, gain = block[:n, :n], block[:n, n]
    out = np.empty((len(trace.t), n))
    x = trace.state[0, :n].copy()
    x[1] = wrap(x[1])
    for k, r in enumerate(trace.reference):
        out[k] = x
        x = step @ x + gain * r
    return trace.t, out
