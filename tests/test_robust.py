"""Robust state feedback (invpend.robust): each design against its nominal peer, its derivation, its certificate."""

import json
import control
import numpy as np
import pytest

from invpend import load_plant
from invpend.robust import (
    RobustDesignError,
    analyse,
    _penalty,
    _table_one,
    check_certificate,
    guaranteed_cost,
    hinf,
    robust_kalman,
    robust_lqr,
    spectral_radii,
)
from invpend.uncertainty import norm_bounded, polytope

H_STEP = 1e-3

# The numerical example of Terra, Cerri and Ishihara (2014), Section IV, as a public implementation of it
# writes it (the paper itself was not reachable from here): three states, two inputs, one uncertain direction.
PAPER = {
    "F": np.array([[1.1, 0, 0], [0, 0, 1.2], [-1, 1, 0]]),
    "G": np.array([[0, 1], [1, 1], [-1, 0]]),
    "H": np.array([[0.7], [0.5], [-0.7]]),
    "EF": np.array([[0.4, 0.5, -0.6]]),
    "EG": np.array([[0.4, -0.4]]),
}


def _none(n, m):
    return np.zeros((n, 1)), np.zeros((1, n)), np.zeros((1, m))


@pytest.fixture(scope="module")
def ip01():
    """quanser_ip01's polytope (its [uncertainty] table), its norm-bounded model, per-sample weights."""
    poly = polytope(load_plant("quanser_ip01"), H_STEP, samples=100)
    Q, R = np.diag([1.0, 1.0, 1.0, 1.0]) * H_STEP, np.eye(1) * H_STEP
    return poly, norm_bounded(poly), Q, R


def test_robust_lqr_without_uncertainty_is_dlqr():
    F, G = PAPER["F"], PAPER["G"]
    K, P, _ = control.dlqr(F, G, np.eye(3), np.eye(2))
    design = robust_lqr(F, G, np.eye(3), np.eye(2), *_none(3, 2))
    assert np.allclose(design.K, K, rtol=1e-8, atol=1e-12) and np.allclose(design.P, P, rtol=1e-8)


def test_robust_lqr_without_uncertainty_is_dlqr_on_a_rig(ip01):
    poly, _, Q, R = ip01
    K, P, E = control.dlqr(poly.F, poly.G, Q, R)
    design = robust_lqr(poly.F, poly.G, Q, R, *_none(4, 1))
    assert np.abs(design.K - K).max() <= 1e-8 * np.abs(K).max()
    assert np.abs(design.P - P).max() <= 1e-8 * np.abs(P).max()
    assert np.allclose(np.sort_complex(E), design.poles, atol=1e-10)


def test_the_eliminated_recursion_is_the_papers_table_one_step_by_step():
    """The derivation's check: the push-through form robust_lqr iterates equals Table I's block array."""
    rng = np.random.default_rng(3)
    Q, R = np.eye(3), np.diag([1.0, 2.0])
    args = (PAPER["F"], PAPER["G"], Q, R, PAPER["H"], PAPER["EF"], PAPER["EG"])
    for mu in (1e2, 1e5, 1e8):
        P_next = np.eye(3) + 0.1 * (lambda a: a @ a.T)(rng.standard_normal((3, 3)))
        L, K_paper, P = _table_one(*args, P_next, mu)
        Fh, Gh, Ih, sigma = _penalty(PAPER["F"], PAPER["G"], PAPER["H"], PAPER["EF"], PAPER["EG"], mu, 0.5)
        S = sigma + Ih @ np.linalg.solve(P_next, Ih.T) + Gh @ np.linalg.solve(R, Gh.T)
        assert np.allclose(P, Q + Fh.T @ np.linalg.solve(S, Fh), rtol=1e-9, atol=1e-9)
        assert np.allclose(K_paper, -np.linalg.solve(R, Gh.T @ np.linalg.solve(S, Fh)), rtol=1e-9, atol=1e-9)
        assert np.allclose(L, np.linalg.solve(P_next, Ih.T @ np.linalg.solve(S, Fh)), rtol=1e-9, atol=1e-9)
    P = np.eye(3)  # and the stationary points agree
    for _ in range(400):
        L, K_paper, P = _table_one(*args, P, 1e10)
    design = robust_lqr(*args)
    assert np.allclose(-K_paper, design.K, atol=1e-9) and np.allclose(P, design.P, rtol=1e-9)


def test_the_robust_regulator_cancels_the_uncertain_part_on_the_papers_example():
    F, G, H, EF, EG = PAPER["F"], PAPER["G"], PAPER["H"], PAPER["EF"], PAPER["EG"]
    design = robust_lqr(F, G, np.eye(3), np.eye(2), H, EF, EG)
    assert np.abs(EF - EG @ design.K).max() < 1e-6  # u = −K·x makes E_F·x + E_G·u vanish
    radii = spectral_radii(design.K, [(F + d * H @ EF, G + d * H @ EG) for d in np.linspace(-1, 1, 21)])
    assert np.ptp(radii) < 1e-6 and radii.max() < 1  # so every Δ gives the same, stable loop
    nominal = control.dlqr(F, G, np.eye(3), np.eye(2))[0]
    assert spectral_radii(nominal, [(F + H @ EF, G + H @ EG)]).max() > radii.max()


def test_on_the_single_input_rig_the_robust_regulator_says_why_it_cannot(ip01):
    _, nb, Q, R = ip01
    with pytest.raises(RobustDesignError, match="cancelling E_F·x \\+ E_G·u") as err:
        robust_lqr(nb.F, nb.G, Q, R, nb.H, nb.E_F, nb.E_G, max_iterations=5000)
    assert "\n" not in str(err.value)


def test_guaranteed_cost_with_one_model_is_the_lqr(ip01):
    poly, _, Q, R = ip01
    K, P, _ = control.dlqr(poly.F, poly.G, Q, R)
    design = guaranteed_cost([(poly.F, poly.G)], Q, R, dt=H_STEP)
    assert np.abs(design.K - K).max() <= 1e-3 * np.abs(K).max()
    assert np.abs(design.P - P).max() <= 1e-3 * np.abs(P).max()


def test_guaranteed_cost_is_certified_at_every_vertex_independently_of_the_solver(ip01):
    poly, _, Q, R = ip01
    vertices = [(v.F, v.G) for v in poly.vertices]
    design = guaranteed_cost(vertices, Q, R, dt=H_STEP, nominal=(poly.F, poly.G))
    cert = check_certificate(design.P, design.K, vertices)
    assert cert.certified and len(cert.largest) == 32 and cert.largest.max() < 0 and cert.contraction.max() < 1
    for F, G in vertices:  # and the cost bound: A_clᵀPA_cl − P + Q + KᵀRK ⪯ 0, within the solver's tolerance
        A = F - G @ design.K
        bound = A.T @ design.P @ A - design.P + Q + design.K.T @ R @ design.K
        assert np.linalg.eigvalsh((bound + bound.T) / 2).max() <= 1e-6 * np.abs(design.P).max()
    assert spectral_radii(design.K, [(s.F, s.G) for s in poly.samples]).max() < 1


def test_guaranteed_cost_says_infeasible_when_no_gain_can_serve_every_vertex(ip01):
    poly, _, Q, R = ip01
    flipped = [(poly.F, poly.G), (poly.F, -poly.G)]  # the input's sign unknown: no one gain stabilises both
    with pytest.raises(RobustDesignError, match="infeasible for this uncertainty set"):
        guaranteed_cost(flipped, Q, R, dt=H_STEP)


def test_hinf_without_uncertainty_is_dlqr_and_with_it_reaches_its_gamma(ip01):
    poly, nb, Q, R = ip01
    K = control.dlqr(poly.F, poly.G, Q, R)[0]
    assert np.abs(hinf(poly.F, poly.G, Q, R, *_none(4, 1), dt=H_STEP).K - K).max() <= 1e-8 * np.abs(K).max()
    design = hinf(nb.F, nb.G, Q, R, nb.H, nb.E_F, nb.E_G, dt=H_STEP)
    C = np.linalg.cholesky(Q).T
    closed = control.ss(nb.F - nb.G @ design.K, nb.H,
                        np.vstack([C, -np.sqrt(R) @ design.K, nb.E_F - nb.E_G @ design.K]), 0, H_STEP)
    assert control.norm(closed, "inf") == pytest.approx(design.gamma, rel=1e-3)
    assert np.abs(design.poles).max() < 1


def test_analyse_certifies_a_gain_on_the_whole_set_or_says_it_cannot(ip01):
    poly, _, Q, R = ip01
    K = control.dlqr(poly.F, poly.G, Q, R)[0]
    found = analyse(K, poly)
    assert found.vertex_radius < 1 and found.sample_radius < 1 and found.certificate is not None
    assert 0 < found.contraction < 1
    assert check_certificate(found.certificate, K, [(v.F, v.G) for v in poly.vertices]).certified
    weak = analyse(0.02 * K, poly)  # a fiftieth of the gain: unstable somewhere in the set
    assert weak.vertex_radius > 1 and weak.certificate is None and np.isnan(weak.contraction)


def test_robust_kalman_without_uncertainty_is_the_kalman_filter(ip01):
    from invpend.design import kalman
    from invpend.model import linearize

    poly, _, _, _ = ip01
    A, B = linearize(load_plant("quanser_ip01"), "upright")
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    Qn, Rn = np.eye(4) * 1e-6, np.diag([1e-7, 1e-6])
    standard = kalman(A, np.eye(4), C, Qn, Rn, B=B, dt=H_STEP)
    robust = robust_kalman(standard.Ad, np.eye(4), C, Qn, Rn, *_none(4, 4), B=standard.Bd, dt=H_STEP)
    assert np.abs(robust.L - standard.L).max() <= 1e-8 * np.abs(standard.L).max()
    assert np.allclose(robust.Ad, standard.Ad) and np.allclose(robust.poles, standard.poles, atol=1e-10)


def test_robust_kalman_with_uncertainty_is_stable_at_every_vertex(ip01):
    poly, nb, _, _ = ip01
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    Qn, Rn = np.eye(4) * 1e-6, np.diag([1e-7, 1e-6])
    robust = robust_kalman(nb.F, np.eye(4), C, Qn, Rn, nb.H, nb.E_F, np.zeros((nb.E_F.shape[0], 4)), B=nb.G,
                           dt=H_STEP)
    assert np.abs(robust.poles).max() < 1 and np.abs(robust.Ad - nb.F).max() > 0  # F̂ ≠ F, if slightly
    for v in poly.vertices:  # the estimation error of the robust filter on each vertex's model, u = 0
        error = (np.eye(4) - robust.L @ C) @ v.F
        assert np.abs(np.linalg.eigvals(error)).max() < 1


def test_the_filter_findings_word_each_ratio_as_measured():
    from invpend.filter_campaign import _compared

    assert _compared([0.86, 1.01]) == "lower on dx/dt, about the same on dθ/dt"  # a trial rig's: not "worse"
    assert _compared([1.14, 1.22]) == "higher on both" and _compared([0.72, 0.9]) == "lower on both"


@pytest.mark.parametrize("scenario", ["robust_balance", "robust_tracking"])
def test_the_robust_campaigns_run_on_a_plant_with_a_winding_s_inductance(scenario):
    """ifam_lqr's motor has inductance (five states); the designs believe the four-state model, and so does the
    campaign's linear analysis (it gave a traceback: a 5×5 F against a four-entry K). A range on the inductance
    itself is left out of the designs' set, as the inductance is (it gave the same traceback in the LMI)."""
    from dataclasses import replace

    from invpend.catalogue import load_scenario
    from invpend.params import with_uncertainty
    from invpend.runner import run_scenario

    sc = load_scenario(scenario)
    few = replace(sc.checks, samples=4, methods=("lqr", "guaranteed_cost", "robust_lqr"))
    plant = with_uncertainty(load_plant("ifam_lqr"), ["motor.inductance=0.5x..2x"])
    result = run_scenario(scenario=replace(sc, checks=few, findings=None), plant=plant)
    rows = {r.name: r.value for r in result.rows}
    assert result.plant.has_current_state and rows["guaranteed_cost: success_rate"] == 1.0


def test_a_robust_recipe_with_a_fallback_designs_it_when_the_set_is_infeasible_and_says_why():
    """A force drive whose gain may be almost nothing: no guaranteed-cost design exists. robust_balance's own run
    then shows the LQR, named in its design lines, where it stopped the whole scenario as bad input."""
    from invpend.params import with_uncertainty
    from invpend.recipes import Robust

    from dataclasses import replace

    plant = with_uncertainty(replace(load_plant("usp_lasi"), uncertainty=()), ["force.gain=0.001x..1x"])
    with pytest.raises(RobustDesignError, match="guaranteed_cost: infeasible for this uncertainty set"):
        Robust("guaranteed_cost")(plant, 1e-3, plant.input_limit)
    fell_back = Robust("guaranteed_cost", fallback="lqr")(plant, 1e-3, plant.input_limit)
    assert np.array_equal(fell_back.gain.K, Robust("lqr")(plant, 1e-3, plant.input_limit).gain.K)
    assert fell_back.describe()[-1].startswith("guaranteed_cost: infeasible for this uncertainty set (2 vertices)")
    assert fell_back.describe()[-1].endswith(": this run uses the lqr design instead")



def test_a_rig_outside_its_own_uncertain_range_gets_a_verdict_not_a_traceback(capsys):
    """com_distance 0.5 m against the file's absolute 0.295..0.335 m: a design stable at every vertex is unstable
    on the nominal plant outside the set, whose Lyapunov solution (which scales the LMI) is then not positive;
    the square root of its diagonal made NaN and cvxpy raised "Problem data contains NaN or Inf"."""
    from invpend.cli import main

    code = main(["run", "robust_balance", "--set", "pendulum.com_distance=0.5", "--set", "pendulum.inertia=0.0175",
                 "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert code in (0, 1) and data["verdict"] in ("pass", "fail")
    assert any("lies outside its uncertain range" in note for note in data["notes"]), data["notes"]
