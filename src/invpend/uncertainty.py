r"""Uncertainty as data: a plant's uncertain ranges as models for robust design.

A plant declares its uncertain fields in its ``[uncertainty]`` table (or
``--uncertain FIELD=RANGE``, :func:`invpend.params.with_uncertainty`); each
is a range ``[low, high]`` in SI units (:class:`invpend.params.UncertainRange`).
This module turns them into the two descriptions robust designs start from,
both of the **discrete-time** model MuJoCo steps,
:func:`invpend.model.linearize_discrete` (``x[k+1] = F·x[k] + G·u[k]``, the
state ``[x, θ, ẋ, θ̇]`` (+ ``i``) in m, rad, m/s, rad/s (A), u in V for a
motor plant or the force command for a force plant; F is dimensionless
entry by entry in row unit over column unit, G in row unit per unit of u):

1. **The polytope** (:func:`polytope`): the models ``(F_i, G_i)`` at the
   ``2^k`` vertices of the box of the k ranges, and at sampled interior
   points of the box — seeded Latin hypercube (the default; the same points
   ``invpend sweep`` draws for those ranges and that seed, through
   :func:`invpend.sampling.samples_for`) or seeded independent uniform
   draws. Vertex order: ``itertools.product`` over the fields in the plant's
   order, low end first, the first field changing slowest. With no
   uncertain field the one vertex is the nominal plant.

2. **The norm-bounded model** (:func:`norm_bounded`)

   .. math:: [δF\;δG] = H\,Δ\,[E_F\;E_G], \qquad \|Δ\|_2 \le 1,

   fitted to the vertex deviations :math:`D_i = [F_i - F_0,\; G_i - G_0]`
   from the nominal model :math:`(F_0, G_0)` as follows.

   a. Column space: the SVD of the deviations side by side,
      :math:`[D_1 \cdots D_N] = U S W^T`; keep the r singular values above
      ``rtol`` times the largest, :math:`U_r`, :math:`s_r`. Row space: the
      SVD of the deviations stacked, :math:`[D_1; \cdots; D_N] = Y T V^T`;
      keep :math:`V_r`, :math:`t_r` likewise. Every :math:`D_i` lies in
      these spaces (up to the discarded singular values), so
      :math:`D_i = U_r M_i V_r^T` with :math:`M_i = U_r^T D_i V_r`.
   b. Weight each direction by the square root of its singular value:
      :math:`H_1 = U_r\,\mathrm{diag}(s_r)^{1/2}`,
      :math:`E_1 = \mathrm{diag}(t_r)^{1/2} V_r^T`, and
      :math:`Δ_i^{(1)} = \mathrm{diag}(s_r)^{-1/2} M_i\,\mathrm{diag}(t_r)^{-1/2}`,
      so that :math:`D_i = H_1 Δ_i^{(1)} E_1`. Every entry of
      :math:`M_i` is at most :math:`\min(s_j, t_l)` in size, so no entry of
      :math:`Δ_i^{(1)}` exceeds 1: small directions do not blow up.
   c. Scale by the largest needed norm :math:`c = \max_i \|Δ_i^{(1)}\|_2`:
      :math:`H = \sqrt c\,H_1`, :math:`E = \sqrt c\,E_1`,
      :math:`Δ_i = Δ_i^{(1)}/c`. Then every vertex is reproduced,
      :math:`D_i = H Δ_i E`, with :math:`\|Δ_i\|_2 \le 1` and equality at
      the vertex that needs most.

   H has full column rank and E full row rank, so :func:`covers` recovers
   each :math:`Δ_i` as :math:`H^+ D_i E^+` (the least-squares solution) and
   checks the residual and the norm. The ball :math:`\{HΔE\}` is convex, so
   it holds the convex hull of the vertex deviations; the model is not
   affine in the parameters (1/mass, products), so an interior point's
   deviation may lie outside that hull: ``include_samples=True`` fits to the
   sampled points as well. The SVD is taken in SI units, so the shape of the
   ball (not the covering) depends on them. With no uncertainty (or ranges
   that do not change F, G) H and E are zero: one column of zeros each, so
   ``H @ E == 0`` with the usual shapes.

Only numpy and scipy (through :mod:`invpend.sampling`): no python-control.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from invpend.errors import InvpendError
from invpend.model import linearize_discrete
from invpend.params import Plant, UncertainRange
from invpend.sampling import Dimension, samples_for

__all__ = [
    "MAX_FIELDS",
    "Covering",
    "ModelPoint",
    "NormBounded",
    "Polytope",
    "covers",
    "dimensions",
    "fit_norm_bounded",
    "norm_bounded",
    "polytope",
]

MAX_FIELDS = 12
"""Most uncertain fields a polytope takes (2^12 = 4096 vertices)."""

SAMPLINGS = ("latin_hypercube", "uniform")


@dataclass(frozen=True, eq=False)
class ModelPoint:
    """The discrete model at one point of the uncertainty box.

    Attributes:
        values: the uncertain fields' values there, dotted field -> value in SI units.
        F: state transition (n×n), row unit over column unit.
        G: input matrix (n×1), row unit per unit of u.
    """

    values: dict[str, float]
    F: np.ndarray
    G: np.ndarray


@dataclass(frozen=True, eq=False)
class Polytope:
    """The discrete models at the vertices (and sampled interior points) of a plant's uncertainty box.

    Attributes:
        plant: the nominal plant (its ``uncertainty`` gives the box).
        timestep: h [s], the step of :func:`invpend.model.linearize_discrete`.
        about: operating point, "upright" or "hanging".
        ranges: the uncertain ranges, in SI units.
        F, G: the nominal model ``(F_0, G_0)``.
        vertices: the 2^k vertex models, in the order of the module docstring.
        samples: the interior points' models.
        sampling: how the interior points were drawn, "latin_hypercube" or "uniform".
        seed: the seed they were drawn with.
    """

    plant: Plant
    timestep: float
    about: str
    ranges: tuple[UncertainRange, ...]
    F: np.ndarray
    G: np.ndarray
    vertices: tuple[ModelPoint, ...]
    samples: tuple[ModelPoint, ...]
    sampling: str
    seed: int

    @property
    def fields(self) -> tuple[str, ...]:
        """The uncertain fields, dotted."""
        return tuple(r.field for r in self.ranges)

    def deviations(self, which: str = "vertices") -> np.ndarray:
        """``D_i = [F_i − F_0, G_i − G_0]`` stacked, shape (N, n, n + 1); which: "vertices", "samples" or "all"."""
        points = {"vertices": self.vertices, "samples": self.samples, "all": self.vertices + self.samples}[which]
        n, m = self.G.shape
        if not points:
            return np.zeros((0, n, n + m))
        return np.stack([np.hstack([p.F - self.F, p.G - self.G]) for p in points])


@dataclass(frozen=True, eq=False)
class NormBounded:
    """``[F G] = [F_0 G_0] + H·Δ·[E_F E_G]`` with ``‖Δ‖₂ ≤ 1`` (Δ is p×q, dimensionless).

    ``H·Δ·E`` has the units of ``[F G]`` entry by entry; H and E split
    them and are not meaningful apart (the fit is in SI units).

    Attributes:
        F, G: the nominal model (n×n, n×1).
        H: left factor (n×p).
        E_F: right factor on the state (q×n).
        E_G: right factor on the input (q×1).
        fitted_to: how many deviations the model was fitted to.
    """

    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    E_F: np.ndarray
    E_G: np.ndarray
    fitted_to: int = 0

    @property
    def E(self) -> np.ndarray:
        """``[E_F E_G]`` (q×(n+1))."""
        return np.hstack([self.E_F, self.E_G])

    def model(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F_0 + H Δ E_F, G_0 + H Δ E_G)`` for one Δ (p×q)."""
        delta = np.asarray(delta, float)
        return self.F + self.H @ delta @ self.E_F, self.G + self.H @ delta @ self.E_G


@dataclass(frozen=True, eq=False)
class Covering:
    """How a norm-bounded model reproduces a set of deviations (:func:`covers`).

    Attributes:
        deltas: for each deviation D_i, the Δ_i = H⁺·D_i·E⁺ reproducing it best (least squares).
        norms: ‖Δ_i‖₂ (dimensionless).
        residuals: ‖H·Δ_i·E − D_i‖₂ relative to the largest ‖D_j‖₂ (absolute when every D_j is 0).
        largest_delta: max ‖Δ_i‖₂ (0 for no deviations).
        largest_residual: max of ``residuals``.
        covered: every D_i reproduced (residual ≤ tol) with ‖Δ_i‖₂ ≤ 1 + tol.
        tol: the tolerance used.
    """

    deltas: tuple[np.ndarray, ...]
    norms: np.ndarray
    residuals: np.ndarray
    largest_delta: float
    largest_residual: float
    covered: bool
    tol: float


def dimensions(plant: Plant) -> list[Dimension]:
    """The plant's uncertain ranges as uniform sweep dimensions (:mod:`invpend.sampling`)."""
    return [Dimension(r.field, "uniform", low=r.low, high=r.high) for r in plant.uncertainty]


def _point(plant: Plant, values: dict[str, float], timestep: float, about: str) -> ModelPoint:
    F, G = linearize_discrete(plant.with_values(values) if values else plant, timestep, about)
    return ModelPoint(dict(values), F, G)


def polytope(plant: Plant, timestep: float, about: str = "upright", *, samples: int = 0, seed: int = 0,
             sampling: str = "latin_hypercube") -> Polytope:
    """The vertex models (2^k) of ``plant.uncertainty`` and ``samples`` interior points.

    Args:
        plant: the nominal plant, with its uncertain ranges.
        timestep: h [s] of the discrete model.
        about: "upright" or "hanging".
        samples: number of interior points (0 for none).
        seed: their seed.
        sampling: "latin_hypercube" (as ``invpend sweep``) or "uniform" (independent uniform draws,
            ``numpy.random.default_rng(seed)``).

    Raises:
        InvpendError: more than :data:`MAX_FIELDS` uncertain fields, a bad ``sampling`` or ``samples``.
    """
    ranges = plant.uncertainty
    if len(ranges) > MAX_FIELDS:
        raise InvpendError(f"{len(ranges)} uncertain fields give 2^{len(ranges)} vertices; at most {MAX_FIELDS} fields")
    if sampling not in SAMPLINGS:
        raise InvpendError(f"sampling must be one of {', '.join(SAMPLINGS)}, got {sampling!r}")
    if samples < 0:
        raise InvpendError(f"samples must be >= 0, got {samples}")
    F0, G0 = linearize_discrete(plant, timestep, about)
    fields = [r.field for r in ranges]
    vertices = tuple(_point(plant, dict(zip(fields, ends)), timestep, about)
                     for ends in itertools.product(*((r.low, r.high) for r in ranges)))
    interior: list[dict[str, float]] = []
    if samples and ranges:
        if sampling == "latin_hypercube":
            interior = [s.values for s in samples_for(dimensions(plant), samples, seed)]
        else:
            u = np.random.default_rng(seed).random((samples, len(ranges)))
            interior = [{r.field: r.low + u[k, j] * (r.high - r.low) for j, r in enumerate(ranges)}
                        for k in range(samples)]
    elif samples:  # nothing uncertain: every sample is the nominal plant
        interior = [{} for _ in range(samples)]
    points = tuple(_point(plant, values, timestep, about) for values in interior)
    return Polytope(plant, timestep, about, ranges, F0, G0, vertices, points, sampling, seed)


def fit_norm_bounded(F: np.ndarray, G: np.ndarray, deviations: np.ndarray, rtol: float = 1e-10) -> NormBounded:
    """The norm-bounded model about ``(F, G)`` covering ``deviations`` (N, n, n+1); see the module docstring.

    Args:
        F, G: the nominal model.
        deviations: the D_i = [F_i − F, G_i − G].
        rtol: singular values below ``rtol`` times the largest are dropped (the residual this leaves is of that order).
    """
    F, G = np.asarray(F, float), np.asarray(G, float)
    n, m = G.shape
    D = np.asarray(deviations, float).reshape(-1, n, n + m)
    norms = [np.linalg.norm(d, 2) for d in D]
    if not norms or max(norms) == 0:
        return NormBounded(F, G, np.zeros((n, 1)), np.zeros((1, n)), np.zeros((1, m)), len(D))
    U, s, _ = np.linalg.svd(np.hstack(list(D)), full_matrices=False)
    _, t, Vt = np.linalg.svd(np.vstack(list(D)), full_matrices=False)
    Ur, sr = U[:, s > rtol * s[0]], s[s > rtol * s[0]]
    Vr, tr = Vt[t > rtol * t[0]].T, t[t > rtol * t[0]]
    a, b = np.sqrt(sr), np.sqrt(tr)
    deltas = [(Ur.T @ d @ Vr) / a[:, None] / b[None, :] for d in D]
    c = max(np.linalg.norm(x, 2) for x in deltas)
    H = Ur * a * np.sqrt(c)
    E = (b[:, None] * Vr.T) * np.sqrt(c)
    return NormBounded(F, G, H, E[:, :n], E[:, n:], len(D))


def norm_bounded(poly: Polytope, include_samples: bool = False, rtol: float = 1e-10) -> NormBounded:
    """The norm-bounded model covering the polytope's vertices (and its samples, with ``include_samples``)."""
    return fit_norm_bounded(poly.F, poly.G, poly.deviations("all" if include_samples else "vertices"), rtol)


def covers(model: NormBounded, deviations: np.ndarray | Sequence[np.ndarray] | Polytope, tol: float = 1e-9) -> Covering:
    """Whether each deviation D_i is ``H·Δ_i·E`` for some ``‖Δ_i‖₂ ≤ 1``.

    Δ_i is found by least squares, ``H⁺·D_i·E⁺`` (pseudo-inverses; the
    unique solution when D_i lies in the model's range, since H has full
    column rank and E full row rank); the check is on both its norm and the
    residual it leaves, relative to the largest deviation.

    Args:
        model: the norm-bounded model.
        deviations: (N, n, n+1) D_i = [F_i − F_0, G_i − G_0], or a Polytope (its vertex deviations).
        tol: allowed excess of ‖Δ_i‖₂ over 1, and allowed relative residual.
    """
    if isinstance(deviations, Polytope):
        deviations = deviations.deviations("vertices")
    E = model.E
    D = np.asarray(deviations, float).reshape(-1, *model.H.shape[:1], E.shape[1])
    Hp, Ep = np.linalg.pinv(model.H), np.linalg.pinv(E)
    deltas = tuple(Hp @ d @ Ep for d in D)
    scale = max((np.linalg.norm(d, 2) for d in D), default=0.0)
    residuals = np.array([np.linalg.norm(model.H @ x @ E - d, 2) for x, d in zip(deltas, D)])
    if scale > 0:
        residuals = residuals / scale
    norms = np.array([np.linalg.norm(x, 2) for x in deltas])
    largest = float(norms.max()) if len(norms) else 0.0
    worst = float(residuals.max()) if len(residuals) else 0.0
    return Covering(deltas, norms, residuals, largest, worst, largest <= 1 + tol and worst <= tol, tol)
