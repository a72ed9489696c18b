"""Design on python-control: poles, closed forms, conventions and clear errors."""

import re

import control
import numpy as np
import pytest

from invpend import InvpendError, design, linearize, load_plant
from invpend.design import DesignError
from invpend.recipes import LQR, Integral, Kalman

FINAL = [-2.5 + 1.65j, -2.5 - 1.65j, -10, -9]
C_MEASURED = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])


@pytest.fixture(scope="module")
def quanser():
    return linearize(load_plant("quanser_ip01"))


def _close(a, b, tol=1e-6):
    a, b = np.sort_complex(np.asarray(a, complex)), np.sort_complex(np.asarray(b, complex))
    return np.max(np.abs(a - b) / np.maximum(1, np.abs(b))) < tol


def test_seed000_final_poles_are_achieved(quanser):
    A, B = quanser
    g = design.place(A, B, FINAL)
    assert _close(np.linalg.eigvals(A - B @ g.K), FINAL)
    assert g.convention == "u = u0 - K (x - x0)" and g.dt is None
    # Sign convention: a positive tilt (top toward +x) asks for a push to the right.
    assert g.K[0, 1] < 0


def test_digital_place_maps_poles_to_z(quanser):
    A, B = quanser
    dt = 1e-3
    g = design.place(A, B, FINAL, dt=dt)
    Ad, Bd = design.discretize(A, B, dt)
    assert _close(np.linalg.eigvals(Ad - Bd @ g.K), np.exp(np.array(FINAL) * dt))


def test_lqr_scalar_closed_form():
    """ẋ = u, cost ∫ q x² + r u²: K = sqrt(q/r), P = sqrt(q r)."""
    q, r = 4.0, 0.25
    g = design.lqr([[0.0]], [[1.0]], [[q]], [[r]])
    assert g.K[0, 0] == pytest.approx(np.sqrt(q / r))
    assert g.P[0, 0] == pytest.approx(np.sqrt(q * r))


def test_dlqr_uses_the_zoh_pair(quanser):
    A, B = quanser
    g = design.lqr(A, B, np.eye(4), 0.1, dt=1e-3)
    Ad, Bd = design.discretize(A, B, 1e-3)
    K, _, _ = control.dlqr(Ad, Bd, np.eye(4), 0.1)
    assert np.allclose(g.K, K) and np.all(np.abs(g.poles) < 1)


def test_integral_place_augments_with_r_minus_cx(quanser):
    A, B = quanser
    poles = FINAL + [-3]
    g = design.integral_place(A, B, C_MEASURED[:1], poles)
    # Closed loop of [x; ξ] with u = −K x + ki ξ, ξ̇ = −C x (r = 0).
    Acl = np.block([[A - B @ g.K, B @ g.ki], [-C_MEASURED[:1], np.zeros((1, 1))]])
    assert _close(np.linalg.eigvals(Acl), poles)
    gd = design.integral_place(A, B, C_MEASURED[:1], poles, dt=1e-3)
    Ad, Bd = design.discretize(A, B, 1e-3)
    Acl = np.block([[Ad - Bd @ gd.K, Bd @ gd.ki], [-1e-3 * C_MEASURED[:1], np.eye(1)]])
    assert _close(np.linalg.eigvals(Acl), np.exp(np.array(poles) * 1e-3))


@pytest.mark.parametrize("dt", [None, 1e-3, 1e-2])
def test_repeated_poles_go_through_ackermann(quanser, dt):
    """{−1 ± 1.732j, −5, −5, −5}: place cannot repeat a pole with one input; acker can, checked by the
    characteristic polynomial (the computed eigenvalues of a triple pole scatter by ~ε^(1/3))."""
    A, B = quanser
    poles = [-1 + 1.732j, -1 - 1.732j, -5, -5, -5]
    g = design.integral_place(A, B, C_MEASURED[:1], poles, dt=dt)
    requested = np.exp(np.array(poles) * dt) if dt else np.array(poles)
    assert _close(g.poles, requested, 1e-6)
    if dt is None:
        Acl = np.block([[A - B @ g.K, B @ g.ki], [-C_MEASURED[:1], np.zeros((1, 1))]])
    else:
        Ad, Bd = design.discretize(A, B, dt)
        Acl = np.block([[Ad - Bd @ g.K, Bd @ g.ki], [-dt * C_MEASURED[:1], np.eye(1)]])
        Acl = (Acl - np.eye(5)) / dt  # the delta form: eig(Acl) = 1 + dt·eig(this)
        requested = (requested - 1) / dt
    want = np.real(np.poly(requested))
    assert np.abs(np.poly(Acl) - want).max() <= 1e-9 * np.abs(want).max()
    assert _close(np.linalg.eigvals(Acl), requested, 1e-3)  # the eigenvalues themselves, only this close
    twice = design.place(A, B, [-2, -2, -3, -4])
    assert _close(twice.poles, [-2, -2, -3, -4], 1e-9)


def test_integral_lqr_is_stable(quanser):
    A, B = quanser
    g = design.integral_lqr(A, B, C_MEASURED[:1], np.diag([1, 1, 1, 1, 10]), 0.1, dt=1e-3)
    assert g.K.shape == (1, 4) and g.ki.shape == (1, 1) and np.all(np.abs(g.poles) < 1)


def test_observer_poles_continuous_and_current_form(quanser):
    A, B = quanser
    poles = [-20, -21, -22, -23]
    cont = design.observer(A, C_MEASURED, poles)
    assert _close(np.linalg.eigvals(A - cont.L @ C_MEASURED), poles)
    disc = design.observer(A, C_MEASURED, poles, B=B, dt=1e-3)
    err = (np.eye(4) - disc.L @ C_MEASURED) @ disc.Ad
    assert _close(np.linalg.eigvals(err), np.exp(np.array(poles) * 1e-3))


def test_kalman_current_form_gain_and_poles(quanser):
    A, B = quanser
    Rn = np.diag([1e-8, 1e-6])
    k = design.kalman(A, B, C_MEASURED, 1e-2, Rn, B=B, dt=1e-3)
    _, P, E = control.dlqe(k.Ad, B, C_MEASURED, 1e-2, Rn)
    assert np.allclose(k.L, P @ C_MEASURED.T @ np.linalg.inv(C_MEASURED @ P @ C_MEASURED.T + Rn))
    assert _close(k.poles, E)


def test_bad_pole_lists_are_refused(quanser):
    A, B = quanser
    with pytest.raises(design.DesignError, match="3 poles given for a system of order 4"):
        design.place(A, B, [-1, -2, -3])
    with pytest.raises(design.DesignError, match="complex pole .* has no conjugate"):
        design.place(A, B, [-1 + 1j, -2, -3, -4])
    with pytest.raises(design.DesignError, match=r"^place: pole \(nan\+0j\) is not a finite number$"):
        design.place(A, B, [-1, -2, -3, float("nan")])


def test_uncontrollable_and_unobservable_are_refused(quanser):
    A, B = quanser
    with pytest.raises(design.DesignError, match="not controllable"):
        design.place(A, np.zeros_like(B), [-1, -2, -3, -4])
    with pytest.raises(design.DesignError, match="not observable"):
        design.observer(A, np.array([[0.0, 0, 1, 0]]), [-1, -2, -3, -4])  # cart velocity only


def test_the_stiff_five_state_model_is_designed_not_refused():
    """With 0.18 mH the raw controllability matrix has singular values 20 decades apart; PBH says controllable."""
    from invpend import linearize, load_plant

    plant = load_plant("quanser_ip01").with_values({"motor.inductance": 0.00018})
    A, B = linearize(plant)
    gain = design.lqr(A, B, np.diag([1.0, 1, 1, 1, 0.01]), [[0.1]], dt=1e-3)
    assert gain.K.shape == (1, 5) and np.all(np.abs(gain.poles) < 1)


def test_the_refusal_names_the_mode_and_is_one_line(quanser):
    A, B = quanser
    with pytest.raises(design.DesignError) as info:
        design.lqr(A, np.zeros_like(B), np.eye(4), [[1.0]])
    assert str(info.value).startswith("the pair (A, B) is not controllable: u cannot move the mode(s) at λ = ")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("make, message", [
    (lambda p: LQR(r=0)(p, 1e-3, 6.0), "LQR: r must be a finite number > 0 (the input's weight), got 0"),
    (lambda p: LQR(q=(1, 1, 1))(p, 1e-3, 6.0), "LQR: q must be 4 finite weights >= 0, one per state, got (1, 1, 1)"),
    (lambda p: LQR(q=(-1, 1, 1, 1))(p, 1e-3, 6.0), "LQR: q must be 4 finite weights >= 0, one per state, got (-1, 1, 1, 1)"),
    (lambda p: LQR(digital=True)(p, 0.0, 6.0), "LQR: the control period dt must be a finite number > 0 [s], got 0.0"),
    (lambda p: Integral(q=(1, 1, 1, 1))(p, 1e-3, 6.0), "Integral: q must be 5 finite weights >= 0, one per state, "
                                                       "got (1, 1, 1, 1)"),
    (lambda p: Kalman((-1e-8, 1e-6))(p, 1e-3), "Kalman: measurement_noise must be two finite numbers > 0 (x, θ), "
                                               "got (-1e-08, 1e-06)"),
])
def test_weights_that_cannot_be_are_refused_before_python_control_sees_them(make, message):
    with pytest.raises(InvpendError) as info:
        make(load_plant("quanser_ip01"))
    assert str(info.value) == message


@pytest.mark.parametrize("Q, R, message", [
    (np.eye(4), -0.1, "lqr: R must be positive definite (R > 0); its smallest eigenvalue is -0.1"),
    (-np.eye(4), 1.0, "lqr: Q must be positive semidefinite (Q ⪰ 0); its smallest eigenvalue is -1"),
    (np.eye(3), 1.0, "lqr: Q must be 4×4, got 3×3"),
    (np.triu(np.ones((4, 4))), 1.0, "lqr: Q must be symmetric and finite"),
])
def test_lq_weights_that_are_not_a_cost_are_named(Q, R, message):
    """A negative R got python-control's "Hamiltonian" failure, which names neither R nor its sign."""
    from invpend.recipes import design_model

    A, B = design_model(load_plant("quanser_ip01"))
    with pytest.raises(DesignError, match=f"^{re.escape(message)}$"):
        design.lqr(A, B, Q, R)
