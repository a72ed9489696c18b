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
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from invpend.errors import InvpendError
from invpend.model import wrap
from invpend.paths import written_whole
from invpend.trace import Trace

__all__ = ["CSV_COLUMNS", "ScopeData", "linear_prediction", "read_csv", "read_scope_data", "scope_figure", "write_csv"]

CSV_COLUMNS: tuple[tuple[str, str], ...] = (
    ("t", "s"), ("x", "m"), ("theta", "rad"), ("x_dot", "m/s"), ("theta_dot", "rad/s"),
    ("x_measured", "m"), ("theta_measured", "rad"), ("reference", "m"), ("u_commanded", "V"),
    ("u_applied", "V"), ("current", "A"), ("saturated", "-"),
    ("x_estimate", "m"), ("theta_estimate", "rad"), ("x_dot_estimate", "m/s"), ("theta_dot_estimate", "rad/s"),
)
"""The columns of :func:`write_csv` and their units (u in V for a motor plant, command units otherwise).

The ``_estimate`` columns are the state the controller was given: the estimator's, or the true state when it
had none (NaN for a run with no sample)."""


def _columns(trace: Trace) -> np.ndarray:
    """The CSV's columns; the angles from upright in [−π, π), whatever the turns."""
    state = trace.state[:, :4].copy()
    state[:, 1] = wrap(state[:, 1])
    estimate = np.full((len(trace), 4), np.nan)
    if trace.estimate.shape[1] >= 4:
        estimate[:] = trace.estimate[:, :4]
        estimate[:, 1] = wrap(estimate[:, 1])
    return np.column_stack([trace.t, state, trace.measured[:, 0], wrap(trace.measured[:, 1]), trace.reference,
                            trace.u_commanded, trace.u_applied, trace.current, trace.saturated.astype(float),
                            estimate])


PHYSICS_STEP_LINE = "# invpend trace; physics step {h!r} s"
"""The trace CSV's first line: a comment (``#``) naming the physics step the run took, which ``identify plant``
replays it at."""


def write_csv(trace: Trace, path: str | Path) -> Path:
    """Write the trace as CSV: a comment line naming the physics step (:data:`PHYSICS_STEP_LINE`), a header
    ``name [unit]`` per column (:data:`CSV_COLUMNS`), then one row per sample.

    Numbers are written with 17 significant digits, so :func:`read_csv` gets them back exactly.
    """
    path = Path(path)
    unit_u = "V" if trace.plant.motor is not None else "-"
    header = [f"{name} [{unit_u if unit == 'V' else unit}]" for name, unit in CSV_COLUMNS]
    with written_whole(path) as part, part.open("w", newline="", encoding="utf-8") as f:
        f.write(PHYSICS_STEP_LINE.format(h=float(trace.timestep)) + "\n")
        out = csv.writer(f)
        out.writerow(header)
        out.writerows([[f"{v:.17g}" for v in row] for row in _columns(trace)])
    return path


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of a file :func:`write_csv` wrote, by name (without the unit)."""
    with Path(path).open(newline="", encoding="utf-8") as f:
        rows = [row for row in csv.reader(f) if row and not row[0].startswith("#")]
    names = [h.split(" [", 1)[0] for h in rows[0]]
    data = np.array(rows[1:], float).reshape(-1, len(names))
    return {name: data[:, j] for j, name in enumerate(names)}


@dataclass(frozen=True)
class ScopeData:
    """What a scope figure draws (from a :class:`Trace`, or from a recording by :func:`read_scope_data`).

    Attributes:
        t: sample times [s]; x, x_measured, reference [m]; theta, theta_measured [rad] (wrapped, from
            upright); u_commanded, u_applied [V or command units].
        half_travel: the end stops at ±this [m]; input_limit: the clamp [V or command units].
        input_unit: "V" or "command".
        stop_reason: why the run ended early, or None (from a recording: its first stop or interrupted event).
        plant_name: the rig's name, under the title (from a recording: its summary's).
    """

    t: np.ndarray
    x: np.ndarray
    x_measured: np.ndarray
    reference: np.ndarray
    theta: np.ndarray
    theta_measured: np.ndarray
    u_commanded: np.ndarray
    u_applied: np.ndarray
    half_travel: float
    input_limit: float
    input_unit: str
    stop_reason: str | None = None
    plant_name: str = ""

    @classmethod
    def of(cls, trace: Trace) -> ScopeData:
        return cls(trace.t, trace.state[:, 0], trace.measured[:, 0], trace.reference, wrap(trace.state[:, 1]),
                   wrap(trace.measured[:, 1]), trace.u_commanded, trace.u_applied, trace.plant.cart.travel / 2,
                   trace.input_limit, "V" if trace.plant.motor is not None else "command", trace.stop_reason,
                   trace.plant.name)


def read_scope_data(path: str | Path) -> tuple[ScopeData, str, str | None]:
    """``(data, title, verdict)`` of an invpend ``.rrd`` recording, read by series name.

    Raises:
        InvpendError: not a recording invpend wrote (the message names the file and what is missing).
    """
    from invpend.record import read_events, read_labels, read_named_series, read_rrd, read_summary

    series, summary, labels, events = read_rrd(path, (read_named_series, read_summary, read_labels, read_events))
    names = {"x": ("cart/position", "x true"), "x_measured": ("cart/position", "x measured"),
             "reference": ("cart/position", "x reference"), "theta": ("pendulum/angle", "θ true"),
             "theta_measured": ("pendulum/angle", "θ measured"), "u_commanded": ("input/voltage", "u commanded"),
             "u_applied": ("input/voltage", "u applied"), "half_travel": ("cart/position", "track end +"),
             "input_limit": ("input/voltage", "+limit")}
    missing = [f"{e} '{n}'" for e, n in names.values() if (e, n) not in series]
    if missing:
        raise InvpendError(f"{path}: no {missing[0]} series; is this a recording written by invpend?")
    t = series[names["x"]][0]
    values = {key: series[which][1] for key, which in names.items()}
    title = summary.partition("\n")[0].lstrip("# ").strip()
    found = re.search(r"## scenario verdict: (PASS|FAIL)", summary)
    ended = [text if kind == "stop" else "interrupted (Ctrl-C)" for _, kind, text in events
             if kind in ("stop", "interrupted")]
    data = ScopeData(t, values["x"], values["x_measured"], values["reference"], wrap(values["theta"]),
                     wrap(values["theta_measured"]), values["u_commanded"], values["u_applied"],
                     float(values["half_travel"][0]), float(values["input_limit"][0]),
                     "V" if "u applied [V]" in labels.get("input/voltage", []) else "command",
                     ended[0] if ended else None, rig.group(1) if (rig := re.search(r"## plant\n\n(.+)\n", summary)) else "")
    from invpend.reports import INFORMATIVE

    return data, title, "informative" if INFORMATIVE in summary else found.group(1) if found else None


def _broken(theta: np.ndarray) -> np.ndarray:
    """θ wrapped to [−π, π) with a gap (NaN) where it wraps, so that a turn is not drawn as a vertical line."""
    out = np.array(theta, float)
    out[1:][np.abs(np.diff(out)) > np.pi] = np.nan
    return out


def scope_figure(run: Trace | ScopeData, *, title: str = "", verdict: str | None = None, band: float | None = None,
                 prediction: tuple[np.ndarray, np.ndarray] | None = None):
    """The scope picture of a run (a :class:`matplotlib.figure.Figure`; nothing is shown or saved).

    Args:
        run: the run's trace, or its :class:`ScopeData`.
        title: what ran (scenario, variant).
        verdict: "PASS" / "FAIL", put in the title.
        band: half-width of the pendulum's settling band [rad], drawn around upright.
        prediction: ``(t, states)`` of a model's prediction (states (N, ≥2): x, θ), dashed.
    """
    from matplotlib.figure import Figure  # no pyplot: no global state, no backend choice

    d = ScopeData.of(run) if isinstance(run, Trace) else run
    fig = Figure(figsize=(8, 7), dpi=110, layout="constrained")
    ax_x, ax_th, ax_u = fig.subplots(3, 1, sharex=True)
    t = d.t
    ax_x.plot(t, d.x, color="tab:blue", label="x", zorder=3)
    ax_x.plot(t, d.x_measured, color="tab:cyan", lw=0.7, label="x measured", zorder=2)
    ax_x.plot(t, d.reference, color="black", lw=1, ls=":", label="reference")
    for side, label in ((-d.half_travel, "end stops"), (d.half_travel, None)):
        ax_x.axhline(side, color="tab:red", lw=1, ls="--", label=label)
    ax_x.set_ylabel("cart x [m]")
    ax_th.plot(t, _broken(d.theta), color="tab:orange", label="θ", zorder=3)
    ax_th.plot(t, _broken(d.theta_measured), color="gold", lw=0.7, label="θ measured", zorder=2)
    if band is not None and math.isfinite(band):
        ax_th.axhspan(-band, band, color="tab:green", alpha=0.15, label=f"±{band:g} rad band")
    ax_th.set_ylabel("pendulum θ [rad]")
    if prediction is not None:
        tp, xp = prediction
        ax_x.plot(tp, xp[:, 0], color="black", ls="--", lw=0.9, label="linear prediction", zorder=4)
        ax_th.plot(tp, xp[:, 1], color="black", ls="--", lw=0.9, label="linear prediction", zorder=4)
    ax_u.plot(t, d.u_commanded, color="tab:gray", lw=0.8, label="commanded")
    ax_u.plot(t, d.u_applied, color="tab:purple", label="applied")
    for side, label in ((-d.input_limit, "input limit"), (d.input_limit, None)):
        ax_u.axhline(side, color="tab:red", lw=1, ls="--", label=label)
    ax_u.set_ylabel(f"input u [{d.input_unit}]")
    ax_u.set_xlabel("time t [s]")
    for ax in (ax_x, ax_th, ax_u):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    head = " — ".join(s for s in (title, verdict) if s)
    if d.plant_name:  # five rigs' figures of one scenario told apart
        head += f"\n{d.plant_name}" if head else d.plant_name
    if d.stop_reason:
        head += f"\nstopped at t = {t[-1]:.3f} s: {d.stop_reason}" if len(t) else f"\n{d.stop_reason}"
    fig.suptitle(head or "run")
    return fig


def linear_prediction(trace: Trace, A: np.ndarray, B: np.ndarray, K: np.ndarray,
                      ki: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(t, states)``: the linear sampled-data loop the design believed in, from the run's start.

    The plant ``ẋ = A·x + B·u`` with ``u`` held over each control period (exact
    zero-order hold), and at each sample ``u = −K·(x − [r, 0, …])`` or, with an
    integral gain ``ki``, ``u = −K·x + ki·ξ``, ``ξ += Ts·(r − x)`` (as
    :class:`~invpend.controllers.IntegralTracking`); no clamp, no sensors, no
    estimator: where the run leaves it, the nonlinearity, the clamp or the
    estimator is at work.
    """
    from scipy.signal import cont2discrete

    n = A.shape[0]
    K = np.atleast_2d(K)[0, :n]
    Ad, Bd, *_ = cont2discrete((A, B.reshape(n, -1), np.eye(n), np.zeros((n, 1))), trace.control_period)
    Bd = Bd.ravel()
    out = np.empty((len(trace.t), n))
    x = trace.state[0, :n].copy()
    x[1] = wrap(x[1])
    xi = 0.0
    for k, r in enumerate(trace.reference):
        out[k] = x
        if ki:
            u = -K @ x + ki * xi
            xi += trace.control_period * (r - x[0])
        else:
            u = -K @ x + K[0] * r
        x = Ad @ x + Bd * u
    return trace.t, out


def run_figures(result) -> dict:
    """The scope figure of each run of a scenario's result, by variant label, as ``run --plot`` draws them:
    the verdict in the title ("informative" for an informative variant), the spec's bands, and the linear
    prediction for a linear state feedback (with or without integral action)."""
    from invpend.controllers import IntegralTracking, StateFeedbackControl
    from invpend.recipes import design_model
    from invpend.reports import run_title

    verdict = "PASS" if result.passed else "FAIL"
    figures = {}
    for run in result.runs:
        prediction = None
        if isinstance(run.controller, (StateFeedbackControl, IntegralTracking)) and len(run.trace):
            A, B = design_model(result.plant.with_values(dict(run.scenario.plant_changes)))
            gain = run.controller.gain
            ki = float(np.ravel(gain.ki)[0]) if isinstance(run.controller, IntegralTracking) else 0.0
            prediction = linear_prediction(run.trace, A, B, gain.K, ki)
        shown = "informative" if run.informative else verdict  # an informative variant is not judged
        figures[run.label] = run.trace.plot(title=run_title(result.scenario.name, run.label), verdict=shown,
                                            band=run.scenario.pendulum_band_floor or None, prediction=prediction)
    return figures
