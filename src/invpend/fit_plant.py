"""Fitting plant parameters so the MuJoCo model reproduces a recorded trajectory.

A recording is the input applied to the rig and what its sensors read —
time t [s], voltage u [V], cart position x [m], pendulum angle θ [rad] —
from a CSV file (columns ``t, voltage, x, theta``) or from an ``.rrd`` the
tool wrote (the applied input and the measured series). The chosen plant
fields are adjusted by ``scipy.optimize.least_squares`` over MuJoCo
rollouts driven by the recorded input from rest, minimising the misfit in x
and θ, each scaled by its own spread. The initial position and angle are
fitted too (within :data:`OFFSET` spreads of the first readings): a single noisy,
quantised first reading taken as exact shifts the whole simulated
trajectory, and that, not the noise, was what made the fitted values miss
their intervals.
Parameters are searched as log-factors of the starting plant, so they stay
positive, within a factor :data:`MAX_FACTOR` of their start either way; the
95 % confidence intervals come from the Jacobian at the solution with a
Newey–West (HAC) covariance (:func:`hac_covariance`), since the residuals
of quantised, noisy readings are correlated in time.

The fit has *not converged* (:attr:`PlantFit.converged` is False, with the
reasons in :attr:`PlantFit.problems`) when ``least_squares`` stops without
meeting its tolerances (status 0: the evaluation budget is spent; status -1:
improper input), when a fitted value ends on its bound, or when the fitted
model still does not reproduce the recording (its scaled misfit above
:data:`MISFIT`: a local minimum, or a run the model cannot follow open loop).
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
from invpend.params import Plant, PlantError
from invpend.sim import rollout

__all__ = ["INTERVALS", "PlantFit", "Recording", "fit_plant", "hac_covariance", "read_recording",
           "write_fitted_plant"]

INTERVALS = "Newey–West (HAC) covariance at the fit, the initial position and angle fitted with the fields"
"""How the 95 % intervals are made (the identify command prints it)."""

OFFSET = 0.05
"""How far the fitted initial position and angle may move from the first readings, in spreads of x and θ [-]:
room for a reading's noise and quantum, not for a different trajectory."""

MISFIT = 0.05
"""Largest RMS misfit after the fit, in spreads of x and θ, of a fit that reproduces its recording [-], unless
the readings' own noise is larger (three times its estimate from successive readings). A good fit's misfit is
that noise: a few thousandths on the README's example."""

MAX_FACTOR = 1000.0
"""A fitted value stays within this factor of its start, either way [-]."""


class RecordingError(InvpendError):
    """A recording that cannot be used."""


@dataclass(frozen=True)
class Recording:
    """A measured trajectory, one row per sample.

    Attributes:
        t: sample times [s], evenly spaced from 0.
        u: input applied over each sample period [V or force command].
        x: measured cart position [m].
        theta: measured pendulum angle [rad], continuous: a file's angle wrapped to [−π, π) is unwrapped.
        source: where it came from.
        timestep: the physics step of the run that made it [s], when its file says (an invpend trace CSV or
            recording), else None.
    """

    t: np.ndarray
    u: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    source: str = ""
    timestep: float | None = None

    @property
    def period(self) -> float:
        return float(self.t[1] - self.t[0])


def _check(t, source, where) -> None:
    """Enough samples, evenly spaced in time; ``where(k)`` names sample k (0-based) in the file."""
    if len(t) < 10:
        raise RecordingError(f"{source}: {len(t)} samples; a fit needs at least 10")
    dt = np.diff(t)
    uneven = ~np.isclose(dt, dt[0], rtol=1e-6, atol=1e-9) | (dt <= 0)
    if uneven.any():
        k = int(np.argmax(uneven)) + 1 if dt[0] > 0 else 1
        raise RecordingError(f"{source}: {where(k)}: samples must be evenly spaced in t "
                             f"(t = {t[k - 1]:g}, then {t[k]:g} s)")


RECORDING_COLUMNS = {"t": "s", "voltage": "V", "x": "m", "theta": "rad"}
"""A recording's CSV columns and units: the applied voltage and what the sensors read."""

TRACE_COLUMNS = {"t": "s", "u_applied": ("V", "-"), "x_measured": "m", "theta_measured": "rad"}
"""The same in a trace written by ``invpend run --csv`` (whose x and theta are the true state; u in V, or
``[-]``: a force drive's command)."""

LIMITS = {"voltage": 1e5, "x": 100.0, "theta": 1e6, "u_applied": 1e7, "x_measured": 100.0, "theta_measured": 1e6}
"""The largest reading of each column a rig can give [V, m, rad; a force drive's command]: the plant file's
largest voltage and command limits, its longest travel, and an angle of 160 000 turns. A cell beyond is a
mistake, refused naming its line, before it overflows the misfit or makes MuJoCo's rollout unstable."""


def _read_csv(path: Path) -> Recording:
    try:
        cols, lines = read_columns(path, RECORDING_COLUMNS, RecordingError, limits=LIMITS, line_numbers=True)
    except RecordingError as plain:
        try:
            trace, lines = read_columns(path, TRACE_COLUMNS, RecordingError, limits=LIMITS, line_numbers=True)
        except RecordingError as trace_error:  # a trace's own fault (a bad cell) is its, not a missing voltage column
            raise plain if str(trace_error).startswith(f"{path}: missing column") else trace_error from None
        cols = {"t": trace["t"], "voltage": trace["u_applied"], "x": trace["x_measured"], "theta": trace["theta_measured"]}
    t = cols["t"]
    _check(t, path, lambda k: f"line {lines[k]}")
    return Recording(t - t[0], cols["voltage"], cols["x"], np.unwrap(cols["theta"]), str(path),
                     _physics_step(_first_line(path)))


def _first_line(path: Path) -> str:
    with path.open(encoding="utf-8-sig", errors="replace") as f:
        return f.readline()


_PHYSICS_STEP = re.compile(r"physics step ([0-9.eE+-]+) s")


def _physics_step(text: str) -> float | None:
    """The physics step a trace CSV's first line or a recording's summary names [s], or None."""
    found = _PHYSICS_STEP.search(text)
    try:
        h = float(found.group(1)) if found else None
    except ValueError:
        return None
    return h if h is not None and math.isfinite(h) and h > 0 else None


def _read_rrd(path: Path) -> Recording:
    from invpend.record import read_named_series, read_rrd, read_summary  # rerun is imported only for .rrd input

    series, summary = read_rrd(path, (read_named_series, read_summary), RecordingError)
    wanted = {"x": ("cart/position", "x measured"), "theta": ("pendulum/angle", "θ measured"),
              "voltage": ("input/voltage", "u applied")}
    for entity, name in wanted.values():
        if (entity, name) not in series:
            raise RecordingError(f"{path}: no {entity} series '{name}'; is this a recording written by invpend?")
    t = series[wanted["x"]][0]
    columns = {key: series[which][1] for key, which in wanted.items()}
    for key in ("theta", "voltage"):
        if not np.array_equal(series[wanted[key]][0], t):
            raise RecordingError(f"{path}: the series do not line up (x has {len(t)} samples, {key} "
                                 f"{len(series[wanted[key]][0])}): a truncated recording?")
    for name, values in columns.items():
        if not np.all(np.isfinite(values)):
            k = int(np.argmax(~np.isfinite(values)))
            raise RecordingError(f"{path}: sample {k + 1} (t = {t[k]:g} s): {name} is not finite")
    _check(t, path, lambda k: f"sample {k + 1}")
    return Recording(t - t[0], columns["voltage"], columns["x"], np.unwrap(columns["theta"]), str(path),
                     _physics_step(summary.partition("## ")[0]))


def read_recording(path: str | Path) -> Recording:
    """A recording from a CSV (``t, voltage, x, theta``) or an invpend ``.rrd``."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a folder, not a recording")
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
        problems: why the fit has not converged, in plain words (empty when it has).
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
    problems: tuple[str, ...] = ()

    @property
    def converged(self) -> bool:
        return not self.problems


def fit_plant(recording: Recording, plant: Plant, fields: list[str], *, timestep: float | None = None,
              max_evaluations: int | None = None, max_factor: float = MAX_FACTOR) -> PlantFit:
    """Fit ``fields`` of ``plant`` to the recording (see module docstring).

    Args:
        recording: what the rig did.
        plant: the starting plant (the fit keeps every other field).
        fields: dotted plant fields, e.g. ``["cart.viscous_friction", "pendulum.com_distance"]``.
        timestep: physics step [s]; default the recording's own (:attr:`Recording.timestep`), else its sample
            period.
        max_evaluations: budget of misfit evaluations (``least_squares``' ``max_nfev``; the
            finite-difference Jacobian's rollouts come on top); default scipy's, 100 per field.
        max_factor: each value is searched within this factor of its start, either way [-].
    """
    if not fields:
        raise InvpendError("--fit: name at least one plant field")
    if len(set(fields)) != len(fields):
        twice = next(f for f in fields if fields.count(f) > 1)
        raise InvpendError(f"--fit {twice}: given twice; give each field once")
    start = np.array([plant.value(f) for f in fields])
    for f, v in zip(fields, start):
        if v <= 0:
            raise InvpendError(f"--fit {f}: its starting value is {v:g}; give a positive one, e.g. --fit {f}=START")
    h = (recording.timestep or recording.period) if timestep is None else timestep
    hold = round(recording.period / h)
    u = np.repeat(recording.u[:-1], hold)
    duration = recording.t[-1]
    sx, sth = max(np.std(recording.x), 1e-6), max(np.std(recording.theta - np.mean(recording.theta)), 1e-6)
    k = len(fields)

    def residual(params):
        z, (dx, dth) = params[:k], params[k:]
        values = dict(zip(fields, start * np.exp(z)))
        try:
            trial = plant.with_values(values)
        except PlantError as exc:
            raise InvpendError(f"--fit: the search left the plant's physical range ({exc}); "
                               "give starting values nearer the truth") from None
        x0 = np.zeros(len(plant.state_names))  # at rest, where the first readings say, give or take (dx, dth)
        x0[0], x0[1] = recording.x[0] + dx * sx, recording.theta[0] + dth * sth
        _, X = rollout(trial, x0, duration, timestep=h, u=u)
        X = X[::hold]
        return np.concatenate([(X[:, 0] - recording.x) / sx, (X[:, 1] - recording.theta) / sth])

    params0 = np.zeros(k + 2)
    r0 = residual(params0)
    if not np.all(np.isfinite(r0)):
        raise InvpendError(f"{recording.source}: the starting plant's rollout is not finite; check the recording's "
                           "input and the --fit starting values")
    bound = math.log(max_factor)
    sol = least_squares(residual, params0, x_scale=0.1, diff_step=1e-4, xtol=1e-10, ftol=1e-10,
                        bounds=([-bound] * k + [-OFFSET, -OFFSET], [bound] * k + [OFFSET, OFFSET]), max_nfev=max_evaluations)
    r = sol.fun
    problems = []
    if sol.status == 0:
        problems.append(f"least_squares spent its budget of {sol.nfev} evaluations (--max-evaluations) "
                        "before meeting its tolerances")
    elif sol.status < 0:
        problems.append(f"least_squares stopped: {sol.message}")
    for f, z in zip(fields, sol.x[:k]):
        if abs(z) >= bound * (1 - 1e-6):
            problems.append(f"{f} ended on its bound, {max_factor:g} times {'above' if z > 0 else 'below'} its start")
    n = len(recording.t)
    rms_x, rms_theta = float(np.sqrt(np.mean((r[:n] * sx) ** 2))), float(np.sqrt(np.mean((r[n:] * sth) ** 2)))
    misfit = float(np.sqrt(np.mean(r**2)))
    noise = math.hypot(np.std(np.diff(recording.x)) / sx, np.std(np.diff(recording.theta)) / sth) / 2  # RMS of 2, /√2
    allowed = max(MISFIT, 3 * noise)
    if not misfit <= allowed:
        problems.append(f"the fitted model does not reproduce the recording: its RMS misfit (x {rms_x:.2g} m, θ "
                        f"{rms_theta:.2g} rad) is {misfit:.3g} times the readings' own spread, where at most "
                        f"{allowed:.3g} is accepted; a local minimum, or a run the model cannot follow when replayed "
                        "open loop (a balanced pendulum)")
    try:
        sz = np.sqrt(np.diag(hac_covariance(sol.jac, r, len(recording.t))))[:k]
    except np.linalg.LinAlgError:
        sz = np.full(k, math.inf)
    tq = float(stats.norm.ppf(0.975))
    problems += _undetermined(fields, np.asarray(sol.jac)[:, :k], tq * sz)
    value = start * np.exp(sol.x[:k])
    fitted = plant.with_values(dict(zip(fields, value)))
    with np.errstate(over="ignore"):  # an undetermined field's interval runs to inf (a problem above says so)
        low, high = start * np.exp(sol.x[:k] - tq * sz), start * np.exp(sol.x[:k] + tq * sz)
    return PlantFit(
        plant=fitted, fields=tuple(fields), start=start, value=value, low=low, high=high,
        residual_before=float(np.sqrt(np.mean(r0**2))), residual_after=misfit, rms_x=rms_x, rms_theta=rms_theta,
        problems=tuple(problems),
    )


SEPARABLE = 1e-4
"""A fit whose fields' Jacobian (log-scaled) has a singular value below this fraction of its largest cannot tell
them apart: some combination of them leaves the replay unchanged. Over the generated rigs of the tests the
smallest ratio is 6e-3; four fields of which two only ever act as a sum (cart and pendulum mass) give 3e-6."""


def _undetermined(fields: list[str], J: np.ndarray, half_width: np.ndarray) -> list[str]:
    """The problems of fields the recording does not determine: a combination of them the replay does not see
    (the Jacobian's columns, one per field in log space, nearly dependent), or a 95 % interval spanning more than
    the search's own factor either way."""
    out = []
    if len(fields) > 1:
        sv = np.linalg.svd(J, compute_uv=False)
        if not sv[-1] > SEPARABLE * sv[0]:
            out.append(f"the recording does not tell {', '.join(fields)} apart: a combination of them changes the "
                       "replay by less than a ten-thousandth of what the most telling one does (fit fewer fields, or "
                       "a recording that excites them differently)")
    for f, w in zip(fields, half_width):
        if not w <= math.log(MAX_FACTOR):
            out.append(f"{f} is not determined by the recording: its 95 % interval spans more than a factor "
                       f"{MAX_FACTOR:g} either way")
    return out


def hac_covariance(J: np.ndarray, r: np.ndarray, n: int, lags: int | None = None) -> np.ndarray:
    """Covariance of least-squares parameters whose residuals are correlated in time (Newey–West).

    The residual vector is ``n`` samples of x and then ``n`` of θ; the score of
    sample t is ``g_t = J_xᵀ[t]·r_x[t] + J_θᵀ[t]·r_θ[t]``. With the bread
    ``B = (JᵀJ)⁻¹`` and the meat ``S = Σ_l w_l·Σ_t g_t·g_{t−l}ᵀ`` over lags
    ``|l| ≤ L`` with Bartlett weights ``w_l = 1 − |l|/(L + 1)``, the covariance
    is ``B·S·B`` (W. K. Newey and K. D. West, "A simple, positive
    semi-definite, heteroskedasticity and autocorrelation consistent
    covariance matrix", Econometrica 55(3), 1987). The independent-residual
    formula ``s²·(JᵀJ)⁻¹`` it replaces assumes every sample brings new
    information; quantised and noisy readings of a smooth trajectory do not
    (their errors persist over many samples), and it gave intervals an order
    of magnitude too narrow. ``L`` defaults to the lag at which the scores'
    autocorrelation first falls below 0.05 (at least the Newey–West rule of
    thumb ``4·(n/100)^(2/9)``, at most n/4).
    """
    J = np.asarray(J, float)
    g = J[:n] * r[:n, None] + J[n:2 * n] * r[n:2 * n, None]  # (n, p) scores per sample
    g = g - g.mean(axis=0)
    if lags is None:
        total = g.sum(axis=1)
        acf = np.correlate(total, total, "full")[n - 1:] / max(float(total @ total), 1e-300)
        below = np.flatnonzero(np.abs(acf) < 0.05)
        rule = int(4 * (n / 100) ** (2 / 9))
        lags = int(min(max(below[0] if len(below) else n // 4, rule), n // 4))
    meat = g.T @ g
    for lag in range(1, lags + 1):
        gamma = g[lag:].T @ g[:-lag]
        meat += (1 - lag / (lags + 1)) * (gamma + gamma.T)
    bread = np.linalg.inv(J.T @ J)
    cov = bread @ meat @ bread
    return (cov + cov.T) / 2


def _digits(low: float, high: float) -> int:
    """Significant digits that resolve an interval to a tenth of its width (4 at least, 12 at most)."""
    size, width = max(abs(low), abs(high)), high - low
    if not (math.isfinite(size) and math.isfinite(width)) or size == 0 or width <= 0:
        return 6
    return min(12, max(4, math.floor(math.log10(size)) - math.floor(math.log10(width / 10)) + 1))


def write_fitted_plant(fit: PlantFit, source: Path, target: Path, recording: str) -> None:
    """Copy the plant file ``source`` to ``target`` with the fitted values in place, comments kept; each value
    and its interval with the digits that keep the interval's ends apart."""
    lines = source.read_text(encoding="utf-8").splitlines()
    for field, value, low, high in zip(fit.fields, fit.value, fit.low, fit.high):
        section, _, key = field.partition(".")
        n = _digits(low, high)
        entry = f"{key} = {value:.{max(6, n + 1)}g}  # fitted to {recording}: 95 % {low:#.{n}g} … {high:#.{n}g}"
        current, done = "", False
        for k, line in enumerate(lines):
            header = re.match(r"\s*\[(\w+)\]", line)
            if header:
                if current == section and not done:
                    lines.insert(k, entry)
                    done = True
                    break
                current = header.group(1)
                continue
            if current == section and re.match(rf"\s*{re.escape(key)}\s*=", line):
                lines[k] = entry
                done = True
                break
        if not done:
            lines.append(entry)
    target.write_text("\n".join(lines) + "\n", encoding="utf-8")
