"""Step-response figures and limit checks of a closed-loop :class:`~invpend.trace.Trace`.

Figures are computed on the *true* state (what the rig did), not on the
measurements. The cart figures use :func:`step_info` (python-control's
``step_info`` definitions, in numpy: judging a run does not import
python-control) on the cart position relative to its start: rise time 10-90 % of the final value,
settling time into a 2 % band around the final value, overshoot in %.
The final value is the mean of the last ``tail`` seconds, so the step
figures need at least ``2·tail`` of run after the step; a shorter run (or
one that stops early) reports them as NaN, not measurable. The pendulum
returns to zero, so its settling time is the last time |θ| leaves a band of
2 % of its own peak |θ| (with a floor of ``pendulum_band_floor`` [rad], the
level below which a balancing loop on real sensors always jitters).

A :class:`Spec` bounds any of the figures; :meth:`Spec.check` returns one
:class:`Row` per figure (value, limit, pass/fail), informative rows having
no limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from invpend.model import wrap
from invpend.trace import Trace

__all__ = ["FIGURES", "Row", "Spec", "apart", "figures", "pendulum_settling_time", "ratio", "recovery", "rms"]


def apart(value: float, limit: float | None, digits: int = 4) -> str:
    """``value`` to ``digits`` significant digits, or to as many more as it takes not to read as ``limit``
    (1.00016 against a limit of 1 reads "1.0002", not "1", beside its FAIL)."""
    if limit is not None and math.isfinite(value) and value != limit:
        while digits < 15 and float(f"{value:.{digits}g}") == limit:
            digits += 1
    return f"{value:.{digits}g}"


# name -> (unit, description)
FIGURES: dict[str, tuple[str, str]] = {
    "completed": ("", "ran the full duration without an early stop"),
    "cart_rise_time": ("s", "cart 10-90 % rise time"),
    "cart_settling_time": ("s", "cart settling time, 2 % band"),
    "cart_overshoot": ("%", "cart overshoot"),
    "steady_state_error": ("", "|final cart position − reference| / |step|"),
    "pendulum_peak": ("rad", "largest |θ| from upright"),
    "pendulum_settling_time": ("s", "pendulum settling time, 2 % of its peak"),
    "u_peak_commanded": ("V", "largest |u| the controller asked for"),
    "u_peak_applied": ("V", "largest |u| applied"),
    "saturation_time": ("s", "time the input spent clamped"),
    "x_peak": ("m", "largest |x|"),
    "final_x": ("m", "final cart position (mean of the last 0.5 s; n/a for a run that stopped early)"),
    "final_theta": ("rad", "final |θ| from upright (mean of the last 0.5 s; n/a for a run that stopped early)"),
}


def pendulum_settling_time(t: np.ndarray, theta: np.ndarray, band_floor: float = 0.0) -> float:
    """Last time |θ| exceeds max(2 % of its peak, ``band_floor``) [s]; 0 if never, NaN without samples."""
    return _settling(t, np.abs(wrap(theta)), band_floor)


def _settling(t: np.ndarray, mag: np.ndarray, band_floor: float) -> float:
    """:func:`pendulum_settling_time` of the angle's magnitude |wrap(θ)| [rad]."""
    if mag.size == 0:
        return math.nan
    band = max(0.02 * mag.max(), band_floor)
    outside = np.nonzero(mag > band)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] + 1 >= len(t):
        return math.inf
    return float(t[outside[-1] + 1])


def step_info(y: np.ndarray, t: np.ndarray, final: float) -> dict[str, float]:
    """Rise time (10-90 %), 2 % settling time and overshoot [%] of a step response ``y(t)`` towards ``final``.

    The definitions of python-control's ``step_info`` (time-series form), in numpy: the same
    numbers without importing python-control (about a second) to judge a run.
    """
    y, t = np.asarray(y, float), np.asarray(t, float)
    out = {"RiseTime": math.nan, "SettlingTime": math.nan, "Overshoot": math.nan}
    final = float(final) if final else float(y[-1])  # as step_info: a final value of 0 means "the last sample"
    if not math.isfinite(final) or final == 0:  # no step to measure (a run ending on it, at 0)
        return out
    sign = np.sign(final)
    lower = np.nonzero(sign * (y - 0.1 * final) >= 0)[0]
    upper = np.nonzero(sign * (y - 0.9 * final) >= 0)[0]
    if lower.size and upper.size:
        out["RiseTime"] = float(t[upper[0]] - t[lower[0]])
    outside = np.nonzero(np.abs(y / final - 1) >= 0.02)[0]
    settled = 0 if outside.size == 0 else outside[-1] + 1
    if settled < len(t):
        out["SettlingTime"] = float(t[settled])
    excess = np.abs((sign * y).max()) - abs(final)
    out["Overshoot"] = float(abs(100.0 * excess / final)) if excess > 0 else 0.0
    return out


def figures(trace: Trace, *, step_time: float = 0.0, tail: float = 0.5, pendulum_band_floor: float = 0.0) -> dict[str, float]:
    """Every figure of :data:`FIGURES` for a trace (NaN where it does not apply).

    Args:
        trace: the run.
        step_time: when the reference step starts [s]; times are measured from it.
        tail: length of the end window that defines the final value [s].
        pendulum_band_floor: smallest pendulum settling band [rad].
    """
    t, x, th = trace.t, trace.state[:, 0], trace.state[:, 1]
    out = dict.fromkeys(FIGURES, math.nan)
    out["completed"] = float(trace.completed)
    if len(t) == 0:
        return out
    u = trace.u_commanded
    # fmax skips NaN (a stopped sample's) in one pass; nanmax copies first: a sweep sample's 40 µs
    out["u_peak_commanded"] = float(np.fmax.reduce(np.abs(u)))
    out["u_peak_applied"] = float(np.fmax.reduce(np.abs(trace.u_applied)))
    out["saturation_time"] = float(np.count_nonzero(trace.saturated) * trace.control_period)
    out["x_peak"] = float(np.abs(x).max())
    mag = np.abs(wrap(th))  # |θ| from upright, whatever the turns: computed once for the three figures
    out["pendulum_peak"] = float(mag.max())
    end = t >= t[-1] - tail
    if trace.completed:  # a stopped run has no final value: its last 0.5 s are the fall or the crash
        out["final_x"] = float(x[end].mean())
        out["final_theta"] = float(mag[end].mean())

    after = t >= step_time
    if not after.any():  # the run ended before the step
        return out
    ts = t[after] - step_time
    out["pendulum_settling_time"] = _settling(ts, mag[after], pendulum_band_floor)
    r = trace.reference[after]
    start = x[after][0]
    step = r[-1] - start
    if trace.completed and abs(step) > 0 and ts[-1] >= 2 * tail:
        y = x[after] - start
        final = out["final_x"] - start
        info = step_info(y, ts, final)
        out["cart_rise_time"] = info["RiseTime"]
        out["cart_settling_time"] = info["SettlingTime"]
        out["cart_overshoot"] = info["Overshoot"]
        out["steady_state_error"] = abs(out["final_x"] - r[-1]) / abs(step)
    return out


def rms(values) -> float:
    """Root mean square of an array (NaN-free); NaN for an empty one (not measurable)."""
    values = np.asarray(values, float)
    if values.size == 0:
        return math.nan
    return float(np.sqrt(np.mean(values**2)))


def ratio(a: float, b: float) -> float:
    """a / b, NaN when either is NaN or b is 0 (not measurable), without numpy's warnings."""
    a, b = float(a), float(b)
    return a / b if b != 0 and not math.isnan(a + b) else math.nan


def recovery(t: np.ndarray, signal: np.ndarray, start: float, end: float, band: float) -> tuple[float, float]:
    """Peak |signal| in [start, end) and the time from ``start`` until it stays within ``band``.

    Returns:
        ``(peak, recovery_time)`` [signal unit, s]; the recovery time is inf
        when the signal is still outside the band at ``end``.
    """
    window = (t >= start) & (t < end)
    mag = np.abs(signal[window])
    if mag.size == 0:
        return math.nan, math.nan
    outside = np.nonzero(mag > band)[0]
    if outside.size == 0:
        return float(mag.max()), 0.0
    if outside[-1] == mag.size - 1:
        return float(mag.max()), math.inf
    return float(mag.max()), float(t[window][outside[-1] + 1] - start)


@dataclass(frozen=True)
class Row:
    """One line of a verdict: a figure, its value, its limit and whether it passes.

    ``limit`` is None for informative rows (they always pass); ``at_least``
    marks a lower bound; ``guaranteed`` a bound the loop itself keeps (the
    clamp keeps |u applied| within its limit), which has no margin to rank.
    """

    name: str
    value: float
    limit: float | None
    unit: str
    passed: bool
    at_least: bool = False
    guaranteed: bool = False

    @classmethod
    def bound(cls, name: str, value: float, limit: float, unit: str = "", *, at_least: bool = False,
              guaranteed: bool = False) -> Row:
        """A checked row: passes when value ≤ limit (≥ with ``at_least``)."""
        value = float(value)
        passed = value >= limit if at_least else value <= limit
        return cls(name, value, float(limit), unit, bool(passed), at_least, guaranteed)

    @classmethod
    def info(cls, name: str, value: float, unit: str = "") -> Row:
        """An informative row: shown, never failing."""
        return cls(name, float(value), None, unit, True)

    def to_json(self) -> dict:
        return {"metric": self.name, "value": json_number(self.value), "limit": self.limit,
                "unit": self.unit, "pass": None if self.limit is None else self.passed}  # info: judged by nothing


def json_number(v: float):
    """A number for JSON: itself when finite, else its text ("nan", "inf", "-inf"), which JSON has no number for."""
    return v if math.isfinite(v) else str(v)


@dataclass(frozen=True)
class Spec:
    """Upper bounds on figures (None: not checked, shown as information).

    The seed documents' specifications are in :mod:`invpend.seeds` (seed
    000's: :func:`invpend.seeds.seed000_spec`).
    """

    completed: bool = True
    cart_rise_time: float | None = None
    cart_settling_time: float | None = None
    cart_overshoot: float | None = None
    steady_state_error: float | None = None
    pendulum_peak: float | None = None
    pendulum_settling_time: float | None = None
    u_peak_applied: float | None = None
    x_peak: float | None = None
    final_theta: float | None = None
    final_x: float | None = None
    info: tuple[str, ...] = ("u_peak_commanded", "saturation_time")

    def check(self, values: dict[str, float]) -> list[Row]:
        """One row per bounded figure, then the informative ones."""
        rows = []
        for f in fields(self):
            if f.name == "info":
                continue
            limit = getattr(self, f.name)
            if limit is None or limit is False:
                continue
            unit = FIGURES[f.name][0]
            if f.name == "completed":  # 1.0 or 0.0
                rows.append(Row.bound(f.name, values[f.name], 1.0, unit, at_least=True))
            else:
                rows.append(Row.bound(f.name, values[f.name], limit, unit))
        return rows + [Row.info(name, values[name], FIGURES[name][0]) for name in self.info]
