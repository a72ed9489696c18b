"""Sweep samples: which plant fields vary and how (``--vary``, ``--grid``), drawn reproducibly.

SPEC forms (relative to the nominal value where marked ``x`` or ``%``):

==================  =====================================================
``0.8x..1.2x``      uniform between 0.8 and 1.2 times the nominal value
``0.1..0.3``        uniform between two absolute values
``±10%``            normal, one sigma 10 % of the nominal value
``±0.02``           normal, one sigma 0.02 (absolute)
``0.1,0.2,0.4``     one of the listed values
==================  =====================================================

Each sample gets its own noise seed, ``seed + index``, so a sweep is
reproducible and the same whether run locally or on a cluster.

A spec is refused before any sample runs when its field is unknown, given
twice, or when a range's end, a listed value or a grid point lies outside the
field's physical range. A normal distribution can reach any value: its
samples that fall outside the physical range are not run but written as
*invalid* rows (``valid = False`` with the reason) and left out of the pass
rate. Finished
samples are always written, also when a later sample fails or the sweep is
interrupted.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from invpend.errors import InvpendError
from invpend.params import NUMBER_PATTERN as _NUMBER
from invpend.params import Plant, PlantError, parse_number, physical_refusal, uniform_range
from invpend.params import plant_reason  # noqa: F401 - re-exported: it lived here before the parser was shared

__all__ = ["MAX_SAMPLES", "Dimension", "Sample", "grid_samples", "parse_grid", "parse_vary", "refuse_repeated_fields",
           "samples_for"]


MAX_SAMPLES = 1_000_000
"""Largest number of samples one sweep runs (more would not fit in memory before it started)."""


def _nominal(option: str, item: str, field: str, plant: Plant) -> float:
    """The nominal value of ``field``, or a one-line refusal naming the option."""
    try:
        return plant.value(field)
    except PlantError:
        raise InvpendError(f"{option} {item!r}: no plant field {field!r} in {plant.path or plant.name}") from None


def _check_physical(option: str, item: str, plant: Plant, field: str, value: float, what: str) -> None:
    """Refuse ``value`` of ``field`` up front when the plant would refuse it."""
    reason = physical_refusal(plant, field, value)
    if reason:
        raise InvpendError(f"{option} {item!r}: {what} {value:g} is outside the physical range ({reason})")


@dataclass(frozen=True)
class Dimension:
    """One varied plant field.

    Attributes:
        field: dotted plant field ("pendulum.mass").
        kind: "uniform", "normal" or "choice".
        low, high: bounds of a uniform range (absolute).
        mean, sigma: a normal's centre and spread (absolute).
        values: the choices.
    """

    field: str
    kind: str
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    sigma: float = math.nan
    values: tuple[float, ...] = ()

    def value(self, u: float) -> float:
        """The value at quantile ``u`` in [0, 1)."""
        if self.kind == "uniform":
            return self.low + u * (self.high - self.low)
        if self.kind == "normal":
            from scipy import stats  # here, not at import: scipy.stats takes 0.6 s, a refused --vary none

            return self.mean + self.sigma * float(stats.norm.ppf(min(max(u, 1e-12), 1 - 1e-12)))
        return self.values[min(int(u * len(self.values)), len(self.values) - 1)]


def parse_vary(item: str, plant: Plant) -> Dimension:
    """``FIELD=SPEC`` (see module docstring) as a :class:`Dimension`."""
    field, sep, spec = item.partition("=")
    field, spec = field.strip(), spec.strip().replace(" ", "")
    if not sep or not spec:
        raise InvpendError(f"--vary {item!r}: expected FIELD=SPEC, e.g. pendulum.mass=0.8x..1.2x")
    nominal = _nominal("--vary", item, field, plant)
    try:
        bounds = uniform_range(spec, field, nominal)  # the range parser shared with [uncertainty] and --uncertain
    except ValueError as exc:
        raise InvpendError(f"--vary {item!r}: {exc}") from None
    if bounds is not None:
        lo, hi = bounds
        _check_physical("--vary", item, plant, field, lo, "the low end")
        _check_physical("--vary", item, plant, field, hi, "the high end")
        return Dimension(field, "uniform", low=lo, high=hi)
    m = re.fullmatch(rf"(?:±|\+-)({_NUMBER})(%?)", spec)
    if m:
        sigma = float(m[1]) * (abs(nominal) / 100 if m[2] else 1.0)
        if not sigma > 0:
            zero = f"the nominal {field} is 0, so a relative spread is 0; give an absolute one, e.g. ±0.02" \
                if m[2] and nominal == 0 else "the spread must be > 0"
            raise InvpendError(f"--vary {item!r}: {zero}")
        return Dimension(field, "normal", mean=nominal, sigma=sigma)
    try:
        values = tuple(parse_number(v) for v in spec.split(","))
    except ValueError:
        raise InvpendError(f"--vary {item!r}: SPEC must be a..b, 0.8x..1.2x, ±10%, ±0.02 or a list a,b,c") from None
    for v in values:
        _check_physical("--vary", item, plant, field, v, "the value")
    return Dimension(field, "choice", values=values)


def parse_grid(item: str, plant: Plant) -> tuple[str, np.ndarray]:
    """``FIELD=a..b:n`` (a, b absolute or with ``x``) as the grid's values."""
    field, _, spec = item.partition("=")
    field = field.strip()
    m = re.fullmatch(rf"({_NUMBER})(x?)\.\.({_NUMBER})(x?):([0-9]+)", spec.strip())
    if not m or not 2 <= int(m[5]) <= MAX_SAMPLES:
        raise InvpendError(f"--grid {item!r}: expected FIELD=a..b:n with 2 <= n <= {MAX_SAMPLES}, "
                           "e.g. pendulum.mass=0.1..0.6:11")
    nominal = _nominal("--grid", item, field, plant)
    lo = float(m[1]) * (nominal if m[2] else 1.0)
    hi = float(m[3]) * (nominal if m[4] else 1.0)
    if not lo < hi:  # as --vary refuses it: a reversed grid is a typing slip
        raise InvpendError(f"--grid {item!r}: the range must run from low to high")
    values = np.linspace(lo, hi, int(m[5]))
    for v in (lo, hi):  # the ends; a field's physical range is an interval
        _check_physical("--grid", item, plant, field, v, "the grid point")
    return field, values


@dataclass(frozen=True)
class Sample:
    """One sweep sample: plant field values and the noise seed."""

    index: int
    values: dict[str, float]
    seed: int


def samples_for(dimensions: list[Dimension], n: int, seed: int) -> list[Sample]:
    """``n`` Latin hypercube samples of the dimensions (seeded)."""
    if not 1 <= n <= MAX_SAMPLES:
        raise InvpendError(f"--samples must be in 1..{MAX_SAMPLES}, got {n}")
    from scipy.stats import qmc

    u = qmc.LatinHypercube(d=len(dimensions), seed=seed).random(n)
    return [Sample(k, {d.field: d.value(u[k, j]) for j, d in enumerate(dimensions)}, seed + k) for k in range(n)]


def grid_samples(axes: list[tuple[str, np.ndarray]], seed: int) -> list[Sample]:
    """Every combination of the grid axes (1-D or 2-D)."""
    if not 1 <= len(axes) <= 2:
        raise InvpendError("--grid takes one or two fields")
    if math.prod(len(v) for _, v in axes) > MAX_SAMPLES:
        raise InvpendError(f"--grid: {' × '.join(str(len(v)) for _, v in axes)} points; at most {MAX_SAMPLES}")
    mesh = np.meshgrid(*(v for _, v in axes), indexing="ij")
    points = np.column_stack([m.ravel() for m in mesh])
    return [Sample(k, {f: float(points[k, j]) for j, (f, _) in enumerate(axes)}, seed + k) for k in range(len(points))]


def refuse_repeated_fields(vary: list[str], grid: list[str]) -> None:
    """One field varied twice (in --vary, in --grid, or in both) is refused."""
    seen: dict[str, str] = {}
    for option, items in (("--vary", vary), ("--grid", grid)):
        for item in items:
            field = item.partition("=")[0].strip()
            if field in seen:
                raise InvpendError(f"{option} {item!r}: {field} is already varied by {seen[field]}; "
                                   "give each field once")
            seen[field] = f"{option} {item!r}"
