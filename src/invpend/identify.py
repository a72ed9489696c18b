r"""Identifying a DC motor from bench data, with the uncertainty shown.

Steady-state bench rows (terminal voltage V [V], current i [A], speed ω
[rad/s]) are fitted by least squares to the armature equation

.. math:: V = R\,i + K_e\,ω,

with standard errors from the residual variance and 95 % intervals from
Student's t. The resistive torque at steady speed, :math:`K_t i = F + B ω`
(:math:`K_t = K_e` in SI units), gives Coulomb friction F [N·m] and viscous
friction B [N·m·s/rad], from the rows where the shaft turns (a locked-rotor
row, ω = 0, serves R and Ke only: its torque is what holds the rotor). A spin-down time constant τ (the time to fall from
ω0 to a fraction f of it with the motor open) gives the rotor inertia, with
both frictions acting: :math:`J = B τ / \ln\big((ω_0 + F/B)/(f ω_0 + F/B)\big)`
(:math:`J = B τ` when F = 0 and f = e⁻¹).

The fit says, in plain words, when the data cannot determine a parameter —
typically R from rows taken on a spinning motor, where the current barely
varies and moves with the speed — and what measurement would.

References:
    Seed 001 (IFAM 2025), section 2.1: the same model and bench procedure;
    its R = V/I on a spinning motor and its averaged Ke are what this fit
    replaces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

from invpend.csvfile import read_columns
from invpend.errors import InvpendError

__all__ = ["BenchData", "Estimate", "MotorFit", "fit_motor", "read_bench_csv"]

REQUIRED = {"voltage": "V", "current": "A", "speed": "rad/s"}
"""Columns a bench file must have, and their units."""

LIMITS = {"voltage": 1e5, "current": 1e4, "speed": 1e6}
"""The largest reading of each column a bench can give [V, A, rad/s] (the plant file's largest voltage limit;
ten kiloamperes; ten million rpm): a cell beyond it is a mistake, refused naming its line."""


class DataError(InvpendError):
    """Bench data that cannot be used."""


@dataclass(frozen=True)
class BenchData:
    """Steady-state bench rows.

    Attributes:
        voltage: terminal voltage [V].
        current: armature current [A].
        speed: shaft speed [rad/s].
        source: where the rows came from.
    """

    voltage: np.ndarray
    current: np.ndarray
    speed: np.ndarray
    source: str = ""


def read_bench_csv(path: str | Path) -> BenchData:
    """Read ``voltage, current, speed`` columns (any order, more columns ignored).

    Raises:
        DataError: one line naming the file and the row or column at fault:
            a missing column, a non-numeric or non-finite cell, fewer than
            three rows, a column that does not vary, a reading beyond :data:`LIMITS`.
    """
    columns = read_columns(path, REQUIRED, DataError, limits=LIMITS)
    n = len(columns["voltage"])
    if n < 3:
        raise DataError(f"{path}: {n} data row{'s' if n != 1 else ''}; the fit needs at least 3")
    for c in REQUIRED:
        if np.ptp(columns[c]) == 0:
            raise DataError(f"{path}: column {c} is constant ({columns[c][0]:g}); it must vary across the rows")
    return BenchData(*(columns[c] for c in REQUIRED), source=str(path))


@dataclass(frozen=True)
class Estimate:
    """A fitted value with its uncertainty.

    Attributes:
        value: the estimate.
        stderr: its standard error (same unit).
        low, high: the 95 % confidence interval.
        unit: the unit.
    """

    value: float
    stderr: float
    low: float
    high: float
    unit: str

    @property
    def relative(self) -> float:
        """stderr / |value|."""
        return self.stderr / abs(self.value) if self.value else math.inf

    def contains(self, x: float) -> bool:
        return self.low <= x <= self.high

    @property
    def poorly_determined(self) -> bool:
        """A standard error above 10 % of the value, or a 95 % interval that reaches zero (for a value that must
        be positive)."""
        return self.relative > 0.1 or self.low <= 0

    def text(self) -> str:
        return f"{self.value:.4g} ± {self.stderr:.2g} {self.unit} (95 %: {self.low:.4g} … {self.high:.4g})"


@dataclass(frozen=True)
class MotorFit:
    """What the bench data say about the motor.

    Attributes:
        resistance: R [Ω].
        back_emf_constant: Ke [V·s/rad] (= Kt [N·m/A] in SI units).
        coulomb: Coulomb friction F [N·m].
        viscous: viscous friction B [N·m·s/rad].
        inertia: rotor inertia J [kg·m²], when a spin-down was given.
        inductance: L [H], when given.
        condition: condition number of the voltage regression (columns scaled to unit norm).
        correlation: correlation between current and speed over the rows.
        residual_rms: RMS of V − (R·i + Ke·ω) [V].
        rows: number of rows.
        warnings: plain-language notes on what the data cannot determine.
    """

    resistance: Estimate
    back_emf_constant: Estimate
    coulomb: Estimate
    viscous: Estimate
    inertia: float | None
    inductance: float | None
    condition: float
    correlation: float
    residual_rms: float
    rows: int
    warnings: list[str] = field(default_factory=list)

    @property
    def refusal(self) -> str:
        """Why a plant file would refuse the fitted R, Ke (as Kt too) or J, in its own words; "" when it takes them."""
        from invpend.params import field_spec

        for dotted, value in (("motor.resistance", self.resistance.value),
                              ("motor.back_emf_constant", self.back_emf_constant.value),
                              ("motor.rotor_inertia", self.inertia)):
            spec = field_spec(dotted)
            if value is not None and not spec.accepts(value):
                return f"{dotted} = {value:.3g} is outside {spec.text()}"
        return ""

    @property
    def physical(self) -> bool:
        """R, Ke and J (when estimated) lie in a plant file's ranges (R and Ke > 0 among them)."""
        return not self.refusal

    def toml(self, *, gear_ratio: float = 1.0, pinion_radius: float | None = None,
             voltage_limit: float | None = None) -> str:
        """A ready ``[motor]`` block for a plant file (unknown fields marked to fill in)."""
        def value(v):
            return f"{v:.4g}" if v is not None else "0.0  # FILL IN"

        return "\n".join([
            "[motor]",
            f"torque_constant = {self.back_emf_constant.value:.4g}   # N·m/A, = Ke in SI units",
            f"back_emf_constant = {self.back_emf_constant.value:.4g} # V·s/rad, ± {self.back_emf_constant.stderr:.2g}",
            f"resistance = {self.resistance.value:.4g}        # Ω, ± {self.resistance.stderr:.2g}"
            + ("  (poorly determined: see the warnings)" if self.resistance.poorly_determined else ""),
            f"inductance = {self.inductance if self.inductance is not None else 0.0:g}            # H",
            f"rotor_inertia = {value(self.inertia)}     # kg·m²" + ("" if self.inertia else "  (give a spin-down)"),
            f"gear_ratio = {gear_ratio:g}",
            f"pinion_radius = {value(pinion_radius)}  # m",
            f"voltage_limit = {value(voltage_limit)}  # V",
            _friction_line("viscous_friction", self.viscous, "N·m·s/rad at the shaft"),
            _friction_line("coulomb_friction", self.coulomb, "N·m at the shaft"),
        ]) + "\n"


def _friction_line(field: str, estimate: Estimate, unit: str) -> str:
    """A friction field of the ``[motor]`` block; a negative fit (not physical) is written as 0 and says so."""
    if estimate.value < 0:
        return f"{field} = 0.0   # {unit}; the fit gave {estimate.value:.3g}, negative, so left at 0"
    return f"{field} = {estimate.value:.4g}   # {unit}, ± {estimate.stderr:.2g}"


def _ols(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients, their standard errors, and the residuals of y ≈ X·β."""
    beta, _, rank, _ = np.linalg.lstsq(X, y, rcond=None)
    if rank < X.shape[1]:
        raise np.linalg.LinAlgError("rank deficient")
    resid = y - X @ beta
    dof = max(1, len(y) - X.shape[1])
    s2 = float(resid @ resid) / dof
    cov = s2 * np.linalg.inv(X.T @ X)
    return beta, np.sqrt(np.diag(cov)), resid


def _estimate(value, stderr, dof, unit) -> Estimate:
    t = float(stats.t.ppf(0.975, max(1, dof)))
    return Estimate(float(value), float(stderr), float(value - t * stderr), float(value + t * stderr), unit)


def fit_motor(data: BenchData, *, spin_down_tau: float | None = None, spin_down_from: float | None = None,
              spin_down_fraction: float = math.exp(-1.0), inductance: float | None = None) -> MotorFit:
    """Fit R, Ke, F, B (and J from a spin-down) to steady-state bench rows.

    Args:
        data: the rows.
        spin_down_tau: time for the open motor to fall from ``spin_down_from``
            to ``spin_down_fraction`` of it [s]; None: no inertia estimate.
        spin_down_from: the speed the spin-down starts at [rad/s]; default the
            fastest row.
        spin_down_fraction: the fraction the time is measured to [-].
        inductance: L [H], if measured (passed through).

    Raises:
        DataError: a spin-down time or speed, or an inductance, that is not
            physical (not > 0, or < 0 for L), or rows in which current and
            speed are proportional (R and Ke cannot be separated at all).

    A fit whose R, Ke or J comes out not positive is returned with a warning
    saying so (:attr:`MotorFit.physical` is False).
    """
    for name, value, ok in (("--spin-down-tau", spin_down_tau, lambda v: v > 0),
                            ("--spin-down-from", spin_down_from, lambda v: v > 0),
                            ("--inductance", inductance, lambda v: v >= 0)):
        if value is not None and not (math.isfinite(value) and ok(value)):
            raise DataError(f"{name}: must be {'>= 0' if name == '--inductance' else '> 0'}, got {value:g}")
    if spin_down_from is not None and spin_down_tau is None:
        raise DataError("--spin-down-from: needs --spin-down-tau (the time the spin-down took)")
    if not 0 < spin_down_fraction < 1:
        raise DataError(f"spin-down fraction: must be between 0 and 1, got {spin_down_fraction:g}")
    V, i, w = data.voltage, data.current, data.speed
    n = len(V)
    X = np.column_stack([i, w])
    try:
        (R, Ke), (sR, sKe), resid = _ols(X, V)
    except np.linalg.LinAlgError:
        raise DataError(f"{data.source or 'bench data'}: current and speed are proportional across the rows, so R "
                        "and Ke cannot be separated; add rows at other loads, or a locked-rotor test (ω = 0)") from None
    dof = n - 2
    scaled = X / np.linalg.norm(X, axis=0)
    condition = float(np.linalg.cond(scaled))
    rho = float(np.corrcoef(i, w)[0, 1])
    resistance = _estimate(R, sR, dof, "Ω")
    back_emf = _estimate(Ke, sKe, dof, "V·s/rad")

    # Friction from the turning rows only: a locked rotor's torque is what holds it, not friction (it serves R).
    turning = w != 0
    m = int(turning.sum())
    if m < 3:
        raise DataError(f"{data.source or 'bench data'}: {m} rows with the shaft turning; the friction fit needs at "
                        "least 3 (locked-rotor rows, ω = 0, serve only R and Ke)")
    torque = Ke * i[turning]  # Kt = Ke (SI)
    (F, B), (sF, sB), _ = _ols(np.column_stack([np.ones(m), w[turning]]), torque)
    coulomb = _estimate(F, sF, m - 2, "N·m")
    viscous = _estimate(B, sB, m - 2, "N·m·s/rad")

    inertia, no_inertia = None, ""
    if spin_down_tau is not None:
        w0 = float(np.max(w)) if spin_down_from is None else spin_down_from
        if not B > 0:
            no_inertia = "the fitted viscous friction is not positive, so the spin-down cannot be read"
        else:
            start, end = w0 + F / B, spin_down_fraction * w0 + F / B
            if 0 < end < start:
                inertia = B * spin_down_tau / math.log(start / end)
            else:  # a negative Coulomb friction larger than B·ω: the fitted friction would speed the motor up
                no_inertia = (f"with the fitted friction (F = {F:.3g} N·m, B = {B:.3g} N·m·s/rad) the motor would not "
                              f"slow down from {w0:g} rad/s, so the spin-down cannot be read")

    warnings = []
    if not R > 0:
        warnings.append(f"R came out {R:.3g} Ω, which is not physical (it must be > 0); the [motor] block below "
                        "would be refused: measure R with a locked-rotor test (shaft held, ω = 0, then R = V/I).")
    if not Ke > 0:
        warnings.append(f"Ke came out {Ke:.3g} V·s/rad, which is not physical (it must be > 0): check the signs of the "
                        "current and speed columns.")
    spread = float(np.std(i) / np.mean(np.abs(i)))
    if resistance.poorly_determined:
        warnings.append(
            f"R is poorly determined (95 %: {resistance.low:.3g} … {resistance.high:.3g} Ω, a standard error of "
            f"{100 * resistance.relative:.0f} %): across the rows the current barely varies "
            f"({i.min():.3g}–{i.max():.3g} A, ± {100 * spread:.0f} %) and moves with the speed (correlation {rho:.2f}), "
            "so current and back-EMF cannot be told apart; a locked-rotor test (shaft held, ω = 0, then R = V/I) "
            "would determine it."
        )
    if back_emf.poorly_determined:
        warnings.append(f"Ke is poorly determined (95 %: {back_emf.low:.3g} … {back_emf.high:.3g} V·s/rad, a standard "
                        f"error of {100 * back_emf.relative:.0f} %): run the motor over a wider range of speeds.")
    if viscous.relative > 0.5 or coulomb.relative > 0.5:
        warnings.append("The friction split into Coulomb and viscous parts is poorly determined: the resistive "
                        "torque barely changes with speed over these rows.")
    if no_inertia:
        warnings.append(f"No inertia: {no_inertia}.")
    return MotorFit(resistance, back_emf, coulomb, viscous, inertia, inductance, condition, rho,
                    float(np.sqrt(np.mean(resid**2))), n, warnings)
