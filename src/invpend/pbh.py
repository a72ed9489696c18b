"""Controllability and observability by the Popov–Belevitch–Hautus (PBH) test, scale-invariantly.

The rank of the raw controllability matrix ``[B, AB, A²B, …]`` is
numerically meaningless for a stiff model (a motor with inductance: its
singular values span 20 decades). The PBH test asks instead, at each
eigenvalue λ of A, whether ``[A − λI, B]`` has full row rank, on the matrix
equilibrated first, so units and time scales do not decide the answer.
numpy and scipy only: no python-control import.

References:
    Hautus, "Controllability and observability conditions of linear
    autonomous systems", Indagationes Mathematicae 31, 1969.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import svd

__all__ = ["CONTROLLABILITY_TOLERANCE", "Controllability", "controllability", "observability"]

CONTROLLABILITY_TOLERANCE = 1e-8
"""PBH margin at or below which a mode counts as uncontrollable [-] (about √ε: the
eigenvalue of a defective mode is only that accurate)."""


@dataclass(frozen=True)
class Controllability:
    """The PBH test of ``(A, B)`` at the pole where it comes closest to failing.

    Attributes:
        margin: smallest ``σ_min / σ_max`` of ``[A − λI, B]`` over the poles
            λ of A, rows and columns equilibrated first [-]; 0 for an
            uncontrollable mode, of order 0.1 for the shipped plants.
        pole: the pole λ where the margin is smallest [1/s].
        states: the states that mode involves (its left null vector).
        tolerance: margin at or below which the plant is not controllable [-].
        uncontrollable: every pole with a margin at or below ``tolerance``,
            with the states its mode involves.
    """

    margin: float
    pole: complex
    states: tuple[str, ...]
    tolerance: float = CONTROLLABILITY_TOLERANCE
    uncontrollable: tuple[tuple[complex, tuple[str, ...]], ...] = ()

    @property
    def controllable(self) -> bool:
        return self.margin > self.tolerance


def _equilibrate(M: np.ndarray, sweeps: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """``D_r·M·D_c`` with rows of unit norm and columns of equal norm (zero ones left alone), and ``diag(D_r)``.

    Alternating row and column scaling (Sinkhorn) until the column norms
    settle to 1e-6, at most ``sweeps`` times: the result hardly depends on
    how ``M`` was scaled to begin with.
    """
    M = M.copy()
    rows = np.ones(M.shape[0])
    live_rows, live_cols = np.linalg.norm(M, axis=1) > 0, np.linalg.norm(M, axis=0) > 0
    col_norm = np.sqrt(live_rows.sum() / max(live_cols.sum(), 1))  # what unit rows leave per column
    for _ in range(sweeps):
        r = np.linalg.norm(M, axis=1)
        r[~live_rows] = 1.0
        M /= r[:, None]
        rows /= r
        c = np.linalg.norm(M, axis=0) / col_norm
        c[~live_cols] = 1.0
        M /= c
        if np.all(np.abs(c - 1) < 1e-6):
            break
    return M, rows


def controllability(A, B, names=None, tolerance: float = CONTROLLABILITY_TOLERANCE) -> Controllability:
    """Whether ``(A, B)`` is controllable, by the PBH test, scale-invariantly.

    ``(A, B)`` is controllable iff ``[A − λI, B]`` has full row rank at
    every eigenvalue λ of A. Scaling its rows and columns by any nonzero
    factors keeps that rank, so each is equilibrated before its singular
    values are taken: the test then does not depend on units, nor on the
    fast current mode of a motor with inductance (the raw controllability
    matrix of that 5-state model has singular values 20 decades apart).

    Args:
        A: n×n, B: n×m, continuous time.
        names: the state names, for :attr:`Controllability.states`.
        tolerance: see :data:`CONTROLLABILITY_TOLERANCE`.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    n = A.shape[0]
    names = tuple(names) if names is not None else tuple(f"x{i}" for i in range(n))
    modes = []  # (margin, pole, states) at each distinct pole
    for lam in np.sort_complex(np.linalg.eigvals(A)):
        if modes and abs(lam - modes[-1][1]) <= 1e-9 * (1 + abs(lam)):
            continue  # a repeated pole: [A − λI, B] is the same matrix
        M, rows = _equilibrate(np.hstack([A - lam * np.eye(n), B]).astype(complex))
        U, s, _ = svd(M)
        w = np.abs(U[:, n - 1] * rows)  # left null vector of [A − λI, B], unscaled
        states = tuple(nm for nm, wi in zip(names, w) if wi > 1e-6 * w.max())
        modes.append((float(s[n - 1] / s[0]) if s[0] > 0 else 0.0, complex(lam), states))
    margin, lam, states = min(modes, key=lambda m: m[0])
    bad = tuple((z, st) for m, z, st in modes if m <= tolerance)
    return Controllability(margin, lam, states, tolerance, bad)




def observability(A, C, names=None, tolerance: float = CONTROLLABILITY_TOLERANCE) -> Controllability:
    """Whether ``(A, C)`` is observable: the PBH test of the dual pair ``(Aᵀ, Cᵀ)``."""
    return controllability(np.asarray(A, float).T, np.asarray(C, float).T, names, tolerance)
