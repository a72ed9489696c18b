r"""Robust state feedback for the uncertain rig: robust LQR, guaranteed cost by LMIs, H∞; and the checks.

Every design works on the **discrete** model MuJoCo steps (``x[k+1] = F·x[k] + G·u[k]``,
:func:`invpend.model.linearize_discrete`; the uncertainty as
:mod:`invpend.uncertainty` describes it) and returns a
:class:`RobustFeedback`: a :class:`~invpend.gains.StateFeedback` (the gain K
with ``u = u0 − K·(x − x0)``, the achieved *nominal* poles ``eig(F − G·K)``,
``dt``, and the design's own quadratic matrix P) plus what the method adds.
Each reduces to the nominal LQR (``control.dlqr``) when the uncertainty is zero.

- :func:`robust_lqr`: the robust regulator of Terra, Cerri and Ishihara
  (below), for the norm-bounded model ``[δF δG] = H·Δ·[E_F E_G]``, ‖Δ‖ ≤ 1.
- :func:`guaranteed_cost`: one gain and one Lyapunov matrix for every vertex
  of the polytope, by LMIs (cvxpy with Clarabel), or "infeasible".
- :func:`hinf`: H∞ state feedback, the textbook peer: the small-gain
  condition ‖T_zw‖∞ < γ from the uncertainty's input ``H·w`` to its output
  ``z = E_F·x + E_G·u`` (with the LQ weights), γ bisected.
- :func:`robust_kalman`: Sayed's steady-state robust filter, beside the
  Kalman filter it reduces to.
- :func:`design_for`: any of :data:`METHODS` for a plant's uncertainty set
  (with integral action through :func:`with_integrator`), as the
  ``robust_balance`` and ``robust_tracking`` scenarios make them.
- :func:`analyse`, :func:`spectral_radii` and :func:`check_certificate`: the
  worst closed-loop spectral radius of any gain over the vertices and samples,
  an LMI search for a common Lyapunov matrix, and its solver-independent
  check (every vertex's ``A_clᵀ·P·A_cl − P`` negative definite).

**The robust regulator.** M. H. Terra, J. P. Cerri and J. Y. Ishihara,
"Optimal robust linear quadratic regulator for systems subject to
uncertainties", IEEE Trans. Automatic Control 59(9):2586–2591, 2014. The
one-step problem (their Section II) is the min-max of a penalty function::

    min_{x⁺, u} max_{δF, δG}  x⁺ᵀ·P⁺·x⁺ + uᵀ·R·u + μ·‖x⁺ − (F + δF)·x − (G + δG)·u‖²  (+ xᵀ·Q·x)

solved as a robust regularised least-squares problem (Sayed and Nascimento's
framework), which gives their Table I: with ``F̂ = [F; E_F]``, ``Ĝ = [G; E_G]``,
``Î = [I; 0]``, ``λ̂ = (1 + α)·‖μ·HᵀH‖`` (any ``λ̂ > ‖μ·HᵀH‖``) and
``Σ = diag(μ⁻¹·I − λ̂⁻¹·H·Hᵀ, λ̂⁻¹·I)``,

    [L; K; P] = 𝓛ᵀ·𝓜⁻¹·𝓡,   𝓜 = [[P⁺⁻¹, 0, 0, 0, I, 0], [0, R⁻¹, 0, 0, 0, I], [0, 0, Q⁻¹, 0, 0, 0],
                                 [0, 0, 0, Σ, Î, −Ĝ], [I, 0, 0, Îᵀ, 0, 0], [0, I, 0, −Ĝᵀ, 0, 0]],

``𝓛`` and ``𝓡`` picking the blocks (:func:`_table_one`, kept as the
reference the tests check against). Eliminating the blocks by the
push-through identity gives the form used here, which needs neither Q⁻¹ nor
a 6×6 block solve::

    𝒮 = Σ + Î·P⁺⁻¹·Îᵀ + Ĝ·R⁻¹·Ĝᵀ,   P = Q + F̂ᵀ·𝒮⁻¹·F̂,   K_paper = −R⁻¹·Ĝᵀ·𝒮⁻¹·F̂,   L = P⁺⁻¹·Îᵀ·𝒮⁻¹·F̂

(``u = K_paper·x``, so our K is ``−K_paper``; ``x⁺ = L·x`` is the closed
loop the penalty settles on). Iterated from ``P⁺ = I`` to its stationary
value (their Theorem 2 gives the conditions for convergence). With no
uncertainty the rows of E drop out and ``Σ = μ⁻¹·I``; as μ → ∞ this is the
Riccati map of the standard LQR, ``P = Q + Fᵀ·(P⁻¹ + G·R⁻¹·Gᵀ)⁻¹·F``, which
is what :func:`robust_lqr` iterates then (Σ = 0). The paper was not
reachable from here: the array above is as a public implementation of the
paper's Table I writes it, and its numerical example (F, G, H, E_F, E_G of
their Section IV) is in the tests; the equation numbers of the paper are
not cited because they could not be checked.

What the regulator does as μ → ∞ (shown in the tests): ``Σ → 0``, so the
uncertain rows become a hard least-squares constraint, ``E_F·x + E_G·u → 0``:
the input cancels what the uncertainty can act on, as far as it can. With
several inputs the rest of the freedom minimises the LQ cost; with the
cart-pole's single input and ``E_G ≠ 0``, the gain is fixed by that
cancellation, whatever Q and R.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla

from invpend.errors import InvpendError
from invpend.gains import EstimatorGain, IntegralFeedback, RobustFeedback

__all__ = [
    "METHODS",
    "Analysis",
    "Certificate",
    "RobustDesignError",
    "RobustFeedback",
    "analyse",
    "check_certificate",
    "guaranteed_cost",
    "hinf",
    "design_for",
    "robust_kalman",
    "robust_lqr",
    "spectral_radii",
    "integrator_augmented",
    "with_integrator",
]

METHODS = ("lqr", "robust_lqr", "guaranteed_cost", "hinf")
"""What :func:`design_for` designs: the nominal discrete LQR (the peer) and the three robust designs."""


class RobustDesignError(InvpendError):
    """A robust design that cannot be made for this model or uncertainty (the message says why)."""


def _matrices(F, G, Q, R):
    F = np.atleast_2d(np.asarray(F, float))
    n = F.shape[0]
    G = np.asarray(G, float).reshape(n, -1)
    Q = np.atleast_2d(np.asarray(Q, float))
    R = np.atleast_2d(np.asarray(R, float))
    if Q.shape != (n, n) or R.shape != (G.shape[1],) * 2:
        raise RobustDesignError(f"Q must be {n}×{n} and R {G.shape[1]}×{G.shape[1]}, got {Q.shape} and {R.shape}")
    return F, G, (Q + Q.T) / 2, (R + R.T) / 2


def _nominal_poles(F, G, K) -> np.ndarray:
    return np.sort_complex(np.linalg.eigvals(F - G @ K).astype(complex))


def _nominal_lqr(F, G, Q, R, dt, method: str) -> RobustFeedback:
    """The nominal discrete LQR (scipy's ``solve_discrete_are``), what every robust design reduces to."""
    X = sla.solve_discrete_are(F, G, Q, R)
    K = np.linalg.solve(R + G.T @ X @ G, G.T @ X @ F)
    return RobustFeedback(K=K, poles=_nominal_poles(F, G, K), requested=None, dt=dt, P=X, method=method)


def _uncertain(H, EF, EG) -> bool:
    return bool(np.any(H)) and (bool(np.any(EF)) or bool(np.any(EG)))


def _penalty(F, G, H, EF, EG, mu: float, alpha: float):
    """``(F̂, Ĝ, Î, Σ)`` of the robust regulator; with no uncertainty the E rows dropped and ``Σ = 0`` (μ → ∞)."""
    n = F.shape[0]
    if not _uncertain(H, EF, EG):
        return F, G, np.eye(n), np.zeros((n, n))
    H, EF, EG = (np.atleast_2d(np.asarray(a, float)) for a in (H, EF, EG))
    q = EF.shape[0]
    lam = (1 + alpha) * np.linalg.norm(mu * H.T @ H, 2)
    sigma = sla.block_diag(np.eye(n) / mu - H @ H.T / lam, np.eye(q) / lam)
    return np.vstack([F, EF]), np.vstack([G, EG.reshape(q, -1)]), np.vstack([np.eye(n), np.zeros((q, n))]), sigma


def _table_one(F, G, Q, R, H, EF, EG, P_next, mu: float, alpha: float = 0.5):
    """One step of the regulator as the paper's Table I writes it (the 6×6 block array; needs Q ≻ 0).

    Returns ``(L, K_paper, P)`` with ``u = K_paper·x``. A reference for the tests: :func:`robust_lqr` uses
    the eliminated form of the module docstring.
    """
    Fh, Gh, Ih, S = _penalty(F, G, H, EF, EG, mu, alpha)
    n, m = G.shape
    r = Fh.shape[0]
    Z = np.zeros
    M = np.block([
        [np.linalg.inv(P_next), Z((n, m)), Z((n, n)), Z((n, r)), np.eye(n), Z((n, m))],
        [Z((m, n)), np.linalg.inv(R), Z((m, n)), Z((m, r)), Z((m, n)), np.eye(m)],
        [Z((n, n)), Z((n, m)), np.linalg.inv(Q), Z((n, r)), Z((n, n)), Z((n, m))],
        [Z((r, n)), Z((r, m)), Z((r, n)), S, Ih, -Gh],
        [np.eye(n), Z((n, m)), Z((n, n)), Ih.T, Z((n, n)), Z((n, m))],
        [Z((m, n)), np.eye(m), Z((m, n)), -Gh.T, Z((m, n)), Z((m, m))],
    ])
    right = np.vstack([Z((n, n)), Z((m, n)), -np.eye(n), Fh, Z((n, n)), Z((m, n))])
    X = np.linalg.solve(M, right)
    at = np.cumsum([0, n, m, n, r, n, m])
    P = -X[at[2]:at[3]] + Fh.T @ X[at[3]:at[4]]
    return X[at[4]:at[5]], X[at[5]:at[6]], (P + P.T) / 2


def _settle(step, n: int, tol: float, max_iterations: int) -> tuple[np.ndarray, int | None]:
    """Iterate the symmetric map ``P ← step(P)`` from the identity until one step changes it by less than tol
    (relative, Frobenius): ``(P, iterations)``, or ``(P, None)`` when it did not settle."""
    P = np.eye(n)
    for k in range(1, max_iterations + 1):
        nxt = step(P)
        nxt = (nxt + nxt.T) / 2
        settled = np.linalg.norm(nxt - P) <= tol * np.linalg.norm(nxt)
        P = nxt
        if settled:
            return P, k
    return P, None


def _rlqr_gain(P, R, Fh, Gh, Ih, sigma, GRG) -> np.ndarray:
    """Our K (``u = −K·x``): the paper's ``K = −R⁻¹·Ĝᵀ·𝒮⁻¹·F̂`` with its sign changed."""
    S = sigma + Ih @ np.linalg.solve(P, Ih.T) + GRG
    return np.linalg.solve(R, Gh.T @ np.linalg.solve(S, Fh))


def robust_lqr(F, G, Q, R, H, EF, EG, *, dt: float | None = None, mu: float = 1e10, alpha: float = 0.5,
               tol: float = 1e-13, max_iterations: int = 50_000, x0=None, u0: float = 0.0) -> RobustFeedback:
    """The stationary robust regulator of Terra, Cerri and Ishihara (2014) (see the module docstring).

    Args:
        F, G: the nominal discrete model (n×n, n×m).
        Q, R: state and input weights per sample (Q ⪰ 0, R ≻ 0).
        H, EF, EG: the norm-bounded uncertainty ``[δF δG] = H·Δ·[E_F E_G]``, ‖Δ‖ ≤ 1
            (:class:`invpend.uncertainty.NormBounded`); zeros for none.
        dt: the sample period [s] the model is for (recorded in the result).
        mu: the penalty μ (the regulator is the μ → ∞ limit; 1e10 is close to it here).
        alpha: λ̂ = (1 + α)·‖μ·HᵀH‖.
        tol: stop when the relative change of P in one step is below this.
        max_iterations: give up (RobustDesignError) after this many steps.

    Raises:
        RobustDesignError: P did not settle, or the nominal closed loop it gives is not stable.
    """
    F, G, Q, R = _matrices(F, G, Q, R)
    if not _uncertain(H, EF, EG):  # the recursion is then the Riccati iteration, slow at 1 kHz: its fixed point
        return replace(_nominal_lqr(F, G, Q, R, dt, "robust_lqr"), x0=x0, u0=u0)
    Fh, Gh, Ih, sigma = _penalty(F, G, H, EF, EG, mu, alpha)
    GRG = Gh @ np.linalg.solve(R, Gh.T)
    P, k = _settle(lambda P: Q + Fh.T @ np.linalg.solve(sigma + Ih @ np.linalg.solve(P, Ih.T) + GRG, Fh),
                   F.shape[0], tol, max_iterations)
    if k is None:
        heading = np.abs(_nominal_poles(F, G, _rlqr_gain(P, R, Fh, Gh, Ih, sigma, GRG))).max()
        raise RobustDesignError(
            f"robust_lqr: P did not settle in {max_iterations} iterations; the gain it heads for leaves a nominal "
            f"pole at |z| = {heading:.7f}: the regulator spends the input on cancelling E_F·x + E_G·u, which "
            "with this uncertainty and this many inputs leaves a mode unregulated")
    K = _rlqr_gain(P, R, Fh, Gh, Ih, sigma, GRG)
    poles = _nominal_poles(F, G, K)
    if not np.all(np.abs(poles) < 1):
        raise RobustDesignError(f"robust_lqr: the nominal closed loop is not stable (largest |pole| "
                                f"{np.abs(poles).max():.6g})")
    return RobustFeedback(K=K, poles=poles, requested=None, dt=dt, P=P, x0=x0, u0=u0, method="robust_lqr",
                          iterations=k)


def _factor(Q) -> np.ndarray:
    """C with ``CᵀC = Q`` (Q ⪰ 0), from its eigen-decomposition."""
    w, V = np.linalg.eigh(Q)
    return (V * np.sqrt(np.clip(w, 0, None))).T


def guaranteed_cost(models: Sequence[tuple[np.ndarray, np.ndarray]], Q, R, *, dt: float, nominal: tuple | None = None,
                    x0=None, u0: float = 0.0) -> RobustFeedback:
    r"""Quadratic guaranteed-cost state feedback for a polytope of models, by LMIs (cvxpy, Clarabel).

    The condition, at every vertex ``(F_i, G_i)`` with ``A_i = F_i − G_i·K`` and ``P = W⁻¹``,
    ``K = Y·W⁻¹``, is the guaranteed-cost inequality (Boyd, El Ghaoui, Feron, Balakrishnan, *Linear
    Matrix Inequalities in System and Control Theory*, SIAM 1994, §7.2.1, discrete time)::

        A_iᵀ·P·A_i − P + Q + Kᵀ·R·K ⪯ 0,

    so that V = xᵀ·P·x is one Lyapunov function for all of them and ``Σ (xᵀQx + uᵀRu) ≤ x0ᵀ·P·x0``
    for every model of the convex hull (the LMI below is affine in ``(F_i, G_i)``). A 1 kHz model has
    ``F_i ≈ I``, which leaves the usual form ``[[W, A_iW]ᵀ, [A_iW, W]] ⪰ 0`` with nothing but rounding
    between its blocks, so it is written in the delta form: with ``F_i = I + h·Â_i``, ``G_i = h·Ĝ_i``
    and ``N_i = Â_i·W − Ĝ_i·Y``, multiplying by W on both sides and dividing by h gives the same
    condition as::

        [[N_i + N_iᵀ, √h·N_iᵀ, W·Cᵀ/√h, Yᵀ·Dᵀ/√h],
         [√h·N_i,     −W,      0,        0       ],
         [C·W/√h,     0,       −I,       0       ],
         [D·Y/√h,     0,       0,        −I      ]]  ⪯ 0,      CᵀC = Q, DᵀD = R,

    minimising ``trace(W⁻¹)`` (through ``[[X, I], [I, W]] ⪰ 0``), in coordinates scaled so that the
    nominal LQR's P has a unit diagonal and norm 1. With one model the least such P is the Riccati
    solution: the design is the LQR, to the solver's accuracy. Check the result independently with
    :func:`check_certificate`.

    Args:
        models: the vertices ``(F_i, G_i)`` (:class:`invpend.uncertainty.Polytope`'s ``vertices``).
        Q, R: weights per sample (Q ⪰ 0, R ≻ 0).
        dt: the period h [s] the models are for.
        nominal: ``(F_0, G_0)`` for the reported poles and the scaling; default the first model.

    Raises:
        RobustDesignError: "infeasible for this uncertainty set" (no common P exists for one gain),
            or the solver failed.
    """
    import cvxpy as cp

    models = [tuple(np.asarray(a, float) for a in pair) for pair in models]
    F0, G0 = nominal if nominal is not None else models[0]
    F0, G0, Q, R = _matrices(F0, G0, Q, R)
    n, m = G0.shape
    try:
        P_lqr = sla.solve_discrete_are(F0, G0, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RobustDesignError(f"guaranteed_cost: the nominal LQR has no solution: {exc}") from None
    scale = np.abs(P_lqr).max()
    S = np.sqrt(np.diag(P_lqr) / scale)  # x̃ = S·x
    h, rh = dt, np.sqrt(dt)
    C, D = _factor(Q / scale / S[:, None] / S[None, :]), _factor(R / scale)
    W = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    X = cp.Variable((n, n), symmetric=True)
    I_n, I_m, Z_nm = np.eye(n), np.eye(m), np.zeros((n, m))
    constraints = [W >> 1e-9 * I_n, cp.bmat([[X, I_n], [I_n, W]]) >> 0]
    for F, G in models:
        A_hat = (S[:, None] * F / S[None, :] - I_n) / h
        G_hat = S[:, None] * G.reshape(n, m) / h
        N = A_hat @ W - G_hat @ Y
        block = cp.bmat([[N + N.T, rh * N.T, W @ C.T / rh, Y.T @ D.T / rh],
                         [rh * N, -W, np.zeros((n, n)), Z_nm],
                         [C @ W / rh, np.zeros((n, n)), -I_n, Z_nm],
                         [D @ Y / rh, Z_nm.T, Z_nm.T, -I_m]])
        constraints.append((block + block.T) / 2 << 0)
    problem = cp.Problem(cp.Minimize(cp.trace(X)), constraints)
    failures = []
    for solver in (cp.CLARABEL, cp.SCS):  # SCS when Clarabel gives up (it does on some infeasible sets)
        try:
            with warnings.catch_warnings():  # "solution may be inaccurate": the certificate below decides
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver)
            break
        except cp.SolverError as exc:
            failures.append(f"{solver}: {' '.join(str(exc).split())}")
    else:
        raise RobustDesignError(f"guaranteed_cost: the SDP solvers failed ({'; '.join(failures)})")
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise RobustDesignError(f"guaranteed_cost: infeasible for this uncertainty set ({len(models)} vertices): "
                                "no single gain and Lyapunov matrix certify every vertex")
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise RobustDesignError(f"guaranteed_cost: the SDP solver stopped with status {problem.status!r}")
    Pt = np.linalg.inv((W.value + W.value.T) / 2)
    K = (Y.value @ Pt) * S[None, :]
    P = scale * S[:, None] * Pt * S[None, :]
    P = (P + P.T) / 2
    cert = check_certificate(P, K, [(F, G.reshape(n, m)) for F, G in models])
    if not cert.certified:  # a solver's "optimal" on the edge of infeasibility: the check decides
        if not np.all(np.isfinite(cert.largest)):
            raise RobustDesignError(f"guaranteed_cost: infeasible for this uncertainty set ({len(models)} vertices): "
                                    f"the solver's best answer ({problem.status}) is not a finite Lyapunov matrix")
        worst = int(np.argmax(cert.largest))
        raise RobustDesignError(f"guaranteed_cost: infeasible for this uncertainty set ({len(models)} vertices): the "
                                f"solver's best answer ({problem.status}) is not certified at vertex {worst} "
                                f"(largest eigenvalue of A_clᵀPA_cl − P: {cert.largest[worst]:+.3g})")
    return RobustFeedback(K=K, poles=_nominal_poles(F0, G0, K), requested=None, dt=dt, P=P, x0=x0, u0=u0,
                          method="guaranteed_cost")


def _hinf_riccati(F, B1, B2, C1, D12, gamma: float):
    """The discrete H∞ state-feedback Riccati solution and gain at level γ, or None when γ is not reachable."""
    n, p = B1.shape
    m = B2.shape[1]
    B = np.hstack([B1, B2])
    D = np.hstack([np.zeros((C1.shape[0], p)), D12])
    Rt = D.T @ D - sla.block_diag(gamma**2 * np.eye(p), np.zeros((m, m)))
    try:
        X = sla.solve_discrete_are(F, B, C1.T @ C1, Rt, s=C1.T @ D)
    except (np.linalg.LinAlgError, ValueError):
        return None
    X = (X + X.T) / 2
    if np.linalg.eigvalsh(X).min() < -1e-9 * max(1.0, np.abs(X).max()):
        return None
    Lam = Rt + B.T @ X @ B
    N = B.T @ X @ F + D.T @ C1
    L11, L12, L21, L22 = Lam[:p, :p], Lam[:p, p:], Lam[p:, :p], Lam[p:, p:]
    if np.linalg.eigvalsh((L11 + L11.T) / 2).max() >= 0:  # the disturbance's worst case must be a maximum
        return None
    # u plays first, w answers: u = −(Λ22 − Λ21 Λ11⁻¹ Λ12)⁻¹ (N2 − Λ21 Λ11⁻¹ N1) x
    K = np.linalg.solve(L22 - L21 @ np.linalg.solve(L11, L12), N[p:] - L21 @ np.linalg.solve(L11, N[:p]))
    if np.abs(np.linalg.eigvals(F - B2 @ K)).max() >= 1:
        return None
    return X, K


def hinf(F, G, Q, R, H, EF, EG, *, dt: float, x0=None, u0: float = 0.0, rtol: float = 1e-4) -> RobustFeedback:
    """H∞ state feedback: the least γ (bisected) with ‖T_zw‖∞ < γ, w entering as ``H·w``.

    The generalised plant is ``x⁺ = F·x + H·w + G·u`` with the output
    ``z = [C·x; D·u; E_F·x + E_G·u]`` (``CᵀC = Q``, ``DᵀD = R``): the LQ
    performance and the uncertainty's own output, so that by the small-gain
    theorem γ < 1 guarantees stability for every ``‖Δ‖ ≤ 1`` of the
    norm-bounded model (``w = Δ·(E_F·x + E_G·u)``). At each γ the discrete
    H∞ Riccati equation of state feedback (Başar and Bernhard, *H∞-Optimal
    Control and Related Minimax Design Problems*, 1995, ch. 3; the control
    plays before the disturbance) is solved with scipy's
    ``solve_discrete_are`` and its indefinite weight; the result's γ is
    checked by python-control's ``norm(·, 'inf')`` of the closed loop.
    python-control's ``hinfsyn`` (slycot ``sb10ad``) is continuous-time and
    output-feedback (it returns a dynamic controller), so it is not the tool
    for a static gain of the discrete model. With no uncertainty the w
    channel vanishes and the design is the LQR.

    Raises:
        RobustDesignError: no stabilising γ was found.
    """
    F, G, Q, R = _matrices(F, G, Q, R)
    n, m = G.shape
    C, D = _factor(Q), _factor(R)
    if not _uncertain(H, EF, EG):
        return replace(_nominal_lqr(F, G, Q, R, dt, "hinf"), x0=x0, u0=u0, gamma=0.0)
    H, EF, EG = (np.atleast_2d(np.asarray(a, float)) for a in (H, EF, EG))
    C1 = np.vstack([C, np.zeros((m, n)), EF])
    D12 = np.vstack([np.zeros((n, m)), D, EG.reshape(-1, m)])
    low, high = 0.0, 1.0
    reached = _hinf_riccati(F, H, G, C1, D12, high)
    while reached is None:
        low, high = high, 2 * high
        if high > 1e6:
            raise RobustDesignError("hinf: no stabilising state feedback reaches a finite γ (tried up to 1e6)")
        reached = _hinf_riccati(F, H, G, C1, D12, high)
    while high - low > rtol * high:
        mid = (low + high) / 2
        at_mid = _hinf_riccati(F, H, G, C1, D12, mid)
        if at_mid is None:
            low = mid
        else:
            high, reached = mid, at_mid
    X, K = reached
    return RobustFeedback(K=K, poles=_nominal_poles(F, G, K), requested=None, dt=dt, P=X, x0=x0, u0=u0,
                          method="hinf", gamma=high)


@dataclass(frozen=True)
class Certificate:
    """The solver-independent check of a common Lyapunov matrix P for ``A_i = F_i − G_i·K``.

    Attributes:
        largest: per model, the largest eigenvalue of ``A_iᵀ·P·A_i − P`` (negative: V = xᵀPx decreases).
        contraction: per model, the largest generalized eigenvalue of ``(A_iᵀ·P·A_i, P)``: V(x⁺) ≤ c·V(x)
            for every x, scale-free (below 1: certified).
        certified: P positive definite and every contraction below 1.
    """

    largest: np.ndarray
    contraction: np.ndarray
    certified: bool


def check_certificate(P, K, models: Sequence[tuple[np.ndarray, np.ndarray]]) -> Certificate:
    """Whether ``V(x) = xᵀ·P·x`` decreases for every model ``(F_i, G_i)`` under ``u = −K·x`` (numpy, scipy)."""
    P = np.asarray(P, float)
    P = (P + P.T) / 2
    K = np.atleast_2d(np.asarray(K, float))
    if np.linalg.eigvalsh(P).min() <= 0:
        return Certificate(np.full(len(models), np.nan), np.full(len(models), np.nan), False)
    largest, contraction = [], []
    for F, G in models:
        A = F - G @ K
        after = A.T @ P @ A
        after = (after + after.T) / 2
        largest.append(np.linalg.eigvalsh(after - P).max())
        contraction.append(sla.eigh(after, P, eigvals_only=True).max())
    contraction = np.array(contraction)
    return Certificate(np.array(largest), contraction, bool(np.all(contraction < 1)))


def spectral_radii(K, models: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """``max |eig(F_i − G_i·K)|`` for each model (below 1: that model's closed loop is stable)."""
    K = np.atleast_2d(np.asarray(K, float))
    return np.array([np.abs(np.linalg.eigvals(F - G @ K)).max() for F, G in models])


def integrator_augmented(F, G, C, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The discrete model with ``ξ[k+1] = ξ[k] + dt·(r − C·x)`` appended (r = 0 in the model).

    ``F_a = [[F, 0], [−dt·C, I]]``, ``G_a = [G; 0]``; the state is ``[x; ξ]``. The one augmentation of
    the discrete integral designs (:func:`invpend.design.integral_lqr` and this module's).
    """
    C = np.atleast_2d(np.asarray(C, float))
    n, p = F.shape[0], C.shape[0]
    return np.block([[F, np.zeros((n, p))], [-dt * C, np.eye(p)]]), np.vstack([G, np.zeros((p, G.shape[1]))])


def with_integrator(poly, C, dt: float):
    """The polytope with every model augmented by :func:`integrator_augmented`."""
    from invpend.uncertainty import ModelPoint

    def points(models):
        return tuple(ModelPoint(v.values, *integrator_augmented(v.F, v.G, C, dt)) for v in models)

    F, G = integrator_augmented(poly.F, poly.G, C, dt)
    return replace(poly, F=F, G=G, vertices=points(poly.vertices), samples=points(poly.samples))


def design_for(method: str, plant, dt: float, Q, R, *, integral_of=None):
    """One of :data:`METHODS` for ``plant``'s uncertainty set, on the discrete model at ``dt`` [s] about upright.

    The polytope is the vertices of ``plant.uncertainty`` (:func:`invpend.uncertainty.polytope`), the
    norm-bounded model the one fitted to them; Q and R are per sample. "lqr" ignores the uncertainty.
    With ``integral_of`` (the row C of the tracked output, 1×n) the design is for the plant augmented
    with the integrator of ``r − C·x`` (:func:`with_integrator`; Q is then (n+1)×(n+1)) and the result
    an :class:`~invpend.gains.IntegralFeedback`, ``u = −K·x + ki·ξ``; otherwise a :class:`RobustFeedback`.
    """
    from invpend.uncertainty import norm_bounded, polytope

    if method not in METHODS:
        raise RobustDesignError(f"unknown robust design {method!r}; one of {', '.join(METHODS)}")
    poly = polytope(plant, dt)
    if integral_of is not None:
        poly = with_integrator(poly, integral_of, dt)
    F, G = poly.F, poly.G
    if method == "lqr":
        design = _nominal_lqr(*_matrices(F, G, Q, R), dt, "lqr")
    elif method == "guaranteed_cost":
        design = guaranteed_cost([(v.F, v.G) for v in poly.vertices], Q, R, dt=dt, nominal=(F, G))
    else:
        nb = norm_bounded(poly)
        design = (robust_lqr if method == "robust_lqr" else hinf)(F, G, Q, R, nb.H, nb.E_F, nb.E_G, dt=dt)
    if integral_of is None:
        return design
    n = F.shape[0] - 1
    return IntegralFeedback(K=design.K[:, :n], ki=-design.K[:, n:], C=np.atleast_2d(np.asarray(integral_of, float)),
                            poles=design.poles, requested=None, dt=dt, P=design.P)


@dataclass(frozen=True)
class Analysis:
    """Robust stability of one linear gain ``u = −K·x`` over a polytope (:func:`analyse`).

    Attributes:
        vertex_radius: the largest closed-loop spectral radius over the vertices.
        sample_radius: the same over the sampled interior points (NaN with none).
        certificate: a common Lyapunov matrix P for every vertex, checked by :func:`check_certificate`
            (so V = xᵀPx decreases on the whole convex hull), or None when the LMI found none.
        contraction: V(x⁺) ≤ c·V(x) at every vertex with this c (:class:`Certificate`; NaN without P).
    """

    vertex_radius: float
    sample_radius: float
    certificate: np.ndarray | None
    contraction: float


DECAY = 1e-3
"""Least decay rate [1/s] of V = xᵀPx that :func:`analyse` asks of its certificate: V(x⁺) ≤ (1 − 2·DECAY·h)·V(x)."""


def analyse(K, poly, *, dt: float | None = None) -> Analysis:
    """Worst-case spectral radius of ``F_i − G_i·K`` over a polytope's vertices and samples, and an LMI certificate.

    The certificate is a P ≻ 0 with ``A_iᵀ·P·A_i − P ≺ 0`` at every vertex (cvxpy, Clarabel), searched in
    the delta form of :func:`guaranteed_cost` (``A_i = I + h·N_i``: ``[[N_iᵀP + PN_i, √h·N_iᵀP], [√h·PN_i, −P]]
    ≺ 0``) in coordinates scaled by the nominal loop's Lyapunov matrix, and kept only when
    :func:`check_certificate` confirms it without the solver.

    Args:
        K: the gain (u = −K·x).
        poly: an :class:`invpend.uncertainty.Polytope` (its vertices, samples and timestep).
        dt: h [s]; default the polytope's timestep.
    """
    import cvxpy as cp

    K = np.atleast_2d(np.asarray(K, float))
    h = poly.timestep if dt is None else dt
    vertices = [(v.F, v.G) for v in poly.vertices]
    vertex_radius = float(spectral_radii(K, vertices).max())
    sample_radius = float(spectral_radii(K, [(v.F, v.G) for v in poly.samples]).max()) if poly.samples else np.nan
    if vertex_radius >= 1:
        return Analysis(vertex_radius, sample_radius, None, np.nan)
    n = poly.F.shape[0]
    try:
        P0 = sla.solve_discrete_lyapunov((poly.F - poly.G @ K).T, np.eye(n))
    except (np.linalg.LinAlgError, ValueError):
        return Analysis(vertex_radius, sample_radius, None, np.nan)
    scale = np.diag(P0) / np.abs(P0).max()
    # the nominal loop's Lyapunov solution scales the LMI; one outside the set may be unstable (P0 not positive)
    S = np.sqrt(scale) if np.all(np.isfinite(scale)) and np.all(scale > 0) else np.ones(n)
    P = cp.Variable((n, n), symmetric=True)
    constraints = [P >> np.eye(n)]
    for F, G in vertices:
        N = (S[:, None] * (F - G @ K) / S[None, :] - np.eye(n)) / h
        block = cp.bmat([[N.T @ P + P @ N + 2 * DECAY * P, np.sqrt(h) * N.T @ P], [np.sqrt(h) * P @ N, -P]])
        constraints.append((block + block.T) / 2 << 0)
    problem = cp.Problem(cp.Minimize(cp.trace(P)), constraints)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL)
    except (cp.SolverError, ValueError):  # ValueError: cvxpy's "problem data contains NaN or Inf"
        return Analysis(vertex_radius, sample_radius, None, np.nan)
    if P.value is None:
        return Analysis(vertex_radius, sample_radius, None, np.nan)
    found = S[:, None] * ((P.value + P.value.T) / 2) * S[None, :]
    cert = check_certificate(found, K, vertices)
    contraction = float(cert.contraction.max())
    return Analysis(vertex_radius, sample_radius, found if cert.certified else None, contraction)


def robust_kalman(F, G, H, Q, R, M, EF, EG, *, B=None, dt: float, alpha: float = 0.5, tol: float = 1e-13,
                  max_iterations: int = 50_000) -> EstimatorGain:
    """The steady-state robust filter of Sayed (2001), beside the standard Kalman filter it reduces to.

    A. H. Sayed, "A framework for state-space estimation with uncertain models", IEEE Trans.
    Automatic Control 46(7):998–1013, 2001: the model ``x⁺ = (F + δF)·x + (G + δG)·w + B·u``,
    ``y = H·x + v``, ``[δF δG] = M·Δ·[E_F E_G]``, ‖Δ‖ ≤ 1, w and v of covariances Q and R, the known
    input u through a certain B. Each step solves a regularised robust least-squares problem; with
    ``λ̂ = (1 + α)·‖Mᵀ·Hᵀ·R⁻¹·H·M‖`` its solution modifies the quantities of the Kalman recursion::

        P̂ = (P⁻¹ + λ̂·E_FᵀE_F)⁻¹              Q̂ = (Q⁻¹ + λ̂·E_Gᵀ(I + λ̂·E_F·P·E_Fᵀ)⁻¹E_G)⁻¹
        Ĝ = G − λ̂·F·P̂·E_FᵀE_G                F̂ = (F − λ̂·Ĝ·Q̂·E_GᵀE_F)·(I − λ̂·P̂·E_FᵀE_F)
        R̂ = R − λ̂⁻¹·H·M·Mᵀ·Hᵀ
        P⁻ = F·P̂·Fᵀ + Ĝ·Q̂·Ĝᵀ,   P⁺ = P⁻ − P⁻Hᵀ(R̂ + H·P⁻·Hᵀ)⁻¹H·P⁻

    and the estimate ``x̂⁺ = F̂·x̂ + B·u + L·(y − H·(F̂·x̂ + B·u))``, ``L = P⁺·Hᵀ·R̂⁻¹``. Iterated to its
    stationary P. Returned in the current form the runtime estimator steps (``Ad = F̂``, ``Bd = B``,
    ``C = H``, ``P`` the predicted covariance P⁻), so that with no uncertainty it is the discrete Kalman
    filter of :func:`invpend.design.kalman` (the same L). The paper was not reachable from here: these
    are the recursions as its "robust filter in time- and measurement-update form" is commonly restated,
    with the equation numbers not cited for that reason; the tests check the reduction to the Kalman
    filter and the stability of the steady filter at every vertex.

    Args:
        F, G, H: the nominal discrete model (G: how the process noise enters).
        Q, R: process and measurement noise covariances per sample.
        M, EF, EG: the uncertainty; zeros for none. B: the known input's matrix (zeros if None).
        dt: the sample period [s].

    Raises:
        RobustDesignError: P did not settle, or R̂ is not positive definite.
    """
    F, G, H, Q, R = (np.atleast_2d(np.asarray(a, float)) for a in (F, G, H, Q, R))
    n = F.shape[0]
    G = G.reshape(n, -1)
    B = np.zeros((n, 1)) if B is None else np.asarray(B, float).reshape(n, -1)
    uncertain = _uncertain(M, EF, EG)
    if uncertain:
        M, EF, EG = (np.atleast_2d(np.asarray(a, float)) for a in (M, EF, EG))
        EG = EG.reshape(EF.shape[0], -1)
        lam = (1 + alpha) * np.linalg.norm(M.T @ H.T @ np.linalg.solve(R, H @ M), 2)
        uncertain = lam > 0  # M invisible from the measurements: nothing to robustify against
    if uncertain:
        R_hat = R - H @ M @ M.T @ H.T / lam
        if np.linalg.eigvalsh((R_hat + R_hat.T) / 2).min() <= 0:
            raise RobustDesignError("robust_kalman: R − λ̂⁻¹·H·M·Mᵀ·Hᵀ is not positive definite; raise alpha")
    else:
        R_hat = R

    def modified(P):
        if not uncertain:
            return P, Q, G, F
        Pb = P - P @ EF.T @ np.linalg.solve(np.eye(EF.shape[0]) / lam + EF @ P @ EF.T, EF @ P)
        Qh = np.linalg.inv(np.linalg.inv(Q) + lam * EG.T @ np.linalg.solve(np.eye(EF.shape[0]) + lam * EF @ P @ EF.T, EG))
        Gh = G - lam * F @ Pb @ EF.T @ EG
        Fh = (F - lam * Gh @ Qh @ EG.T @ EF) @ (np.eye(n) - lam * Pb @ EF.T @ EF)
        return Pb, Qh, Gh, Fh

    def predicted(P):
        Pb, Qh, Gh, _ = modified(P)
        return F @ Pb @ F.T + Gh @ Qh @ Gh.T

    def step(P):
        Pp = predicted(P)
        return Pp - Pp @ H.T @ np.linalg.solve(R_hat + H @ Pp @ H.T, H @ Pp)

    P, k = _settle(step, n, tol, max_iterations)
    if k is None:
        raise RobustDesignError(f"robust_kalman: P did not settle in {max_iterations} iterations")
    Pb, Qh, Gh, Fh = modified(P)
    Pp = F @ Pb @ F.T + Gh @ Qh @ Gh.T
    Pp = (Pp + Pp.T) / 2
    L = Pp @ H.T @ np.linalg.inv(R_hat + H @ Pp @ H.T)
    poles = np.sort_complex(np.linalg.eigvals((np.eye(n) - L @ H) @ Fh).astype(complex))
    return EstimatorGain(L=L, poles=poles, requested=None, dt=dt, Ad=Fh, Bd=B, C=H, P=Pp)
