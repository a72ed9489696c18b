"""Model-predictive control: the limits hold at every sample, the fallback, warm starts, a peer solver."""

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import GOOD_PLANT

from invpend import load_plant
from invpend.catalogue import load_scenario
from invpend.cli import main
from invpend.mpc import MPC, MPCControl, mpc_design
from invpend.recipes import Step
from invpend.runner import run_scenario
from invpend.sim import run


@pytest.fixture(scope="module")
def plant():
    return load_plant("quanser_ip01")


@pytest.fixture(scope="module")
def mpc_step():
    return run_scenario(scenario=load_scenario("mpc_step"))


def _design(plant, **changes):
    settings = {"horizon": 30, "Q": np.diag([30, 10, 1, 0.1]), "R": 0.05, "u_max": 3.5, "x_max": 0.388,
                "theta_max": 0.3, **changes}
    return mpc_design(plant, 0.03, **settings)


def test_the_mpc_plans_within_the_limits_at_every_sample(mpc_step, plant):
    """Input hard: the MPC's own command is inside ±3.5 V at every sample (no clamp needed). State soft: the
    cart stays inside its soft limit and out of the last 10 % of the track, with every plan's slack ~0."""
    for label in ("0.3 m, full state", "0.3 m, observer", "0.55 m, MPC"):
        run_ = next(r for r in mpc_step.runs if r.label == label)
        assert np.all(np.abs(run_.trace.u_commanded) <= 3.5 + 1e-9), label
        x_max = run_.controller.design.x_max
        assert np.all(np.abs(run_.trace.state[:, 0]) <= x_max), label
        assert run_.controller.slack_peak < 1e-6 and not run_.controller.fallbacks, label
    assert mpc_step.passed


def test_the_larger_step_is_completed_by_the_mpc_and_lost_by_the_clamped_designs(mpc_step, plant):
    runs = {r.label: r for r in mpc_step.runs}
    mpc = runs["0.55 m, MPC"]
    assert mpc.trace.completed and all(row.passed for row in mpc.rows)
    assert np.abs(mpc.trace.state[:, 0]).max() < 0.9 * plant.cart.travel / 2
    for label in ("0.55 m, seed 000's poles clamped", "0.55 m, LQR with the MPC's weights clamped"):
        assert not runs[label].trace.completed, label  # the end stop, or the pendulum falls


def test_an_unfinished_solve_falls_back_to_the_clamped_lqr_and_says_so(plant):
    controller = MPCControl(_design(plant), 1e-3, 3.5, max_iter=1)  # OSQP stops before it has solved
    trace = run(plant, controller, x0=[0, 0.05, 0, 0], duration=1.0, input_limit=3.5)
    assert len(controller.fallbacks) == len(controller.solve_times) == 34
    assert trace.completed and abs(trace.state[-1, 1]) < 0.05  # the LQR holds it
    modes = [text for _, kind, text in trace.events if kind == "mode"]
    assert modes and "lqr fallback (OSQP: maximum iterations reached)" in modes[0]


def test_a_warm_start_gives_the_cold_start_solution(plant):
    controller = MPCControl(_design(plant), 1e-3, 3.5, eps=1e-8)
    x = np.array([-0.2, 0.02, 0.1, 0.0])
    first, _ = controller.plan(x, 0.25, 0.0)
    controller._z = first  # as after a sample: the next solve starts from this plan shifted
    x_next = controller.design.F @ x + controller.design.G.ravel() * first[4 * 31]
    warm, status_warm = controller.plan(x_next, 0.25, first[4 * 31], warm=True)
    cold, status_cold = MPCControl(_design(plant), 1e-3, 3.5, eps=1e-8).plan(x_next, 0.25, first[4 * 31],
                                                                           warm=False)
    assert status_warm == status_cold == "solved"
    assert np.max(np.abs(warm - cold)) < 1e-5


def test_the_first_input_agrees_with_python_controls_optimal_control(plant):
    """The same finite-horizon problem (quadratic cost, dlqr terminal cost, input range) on one state,
    solved by python-control's optimal.solve_ocp (scipy SLSQP): the first inputs agree to 1e-4."""
    import control
    import control.optimal as opt

    design = _design(plant)
    controller = MPCControl(design, 1e-3, 3.5, eps=1e-10, max_iter=100_000)
    x, r = np.array([0.05, 0.03, 0.0, 0.0]), 0.2
    z, status = controller.plan(x, r, 0.0, warm=False)
    system = control.ss(design.F, design.G, np.eye(4), np.zeros((4, 1)), design.period)
    target = np.array([r, 0.0, 0.0, 0.0])
    result = opt.solve_ocp(system, np.arange(design.horizon + 1) * design.period, x,
                           opt.quadratic_cost(system, design.Q, np.atleast_2d(design.R), x0=target),
                           [opt.input_range_constraint(system, -3.5, 3.5)],
                           terminal_cost=opt.quadratic_cost(system, design.P, None, x0=target),
                           minimize_options={"ftol": 1e-12, "maxiter": 2000}, print_summary=False)
    assert status == "solved" and result.success
    assert abs(z[4 * (design.horizon + 1)] - result.inputs[0, 0]) < 1e-4


def test_the_recipe_follows_the_plant_and_refuses_a_period_off_the_grid(plant):
    controller = MPC()(plant, 1e-3, 3.5)
    assert controller.design.x_max == pytest.approx(0.85 * plant.cart.travel / 2)
    assert controller.design.u_max == 3.5 and controller.every == 90
    with pytest.raises(Exception, match="whole number"):
        replace(MPC(), period=0.0905)(plant, 1e-3, 3.5)
    assert MPC()(plant, 1e-3, 3.5).step(0.0, np.zeros(4), 0.0) == pytest.approx(0.0, abs=1e-6)
    sc = replace(load_scenario("mpc_step"), variants=(), duration=1.0, reference=Step(0.1))
    result = run_scenario(scenario=sc)  # no variants: one run with no label, which the findings must not split
    assert result.runs[0].trace.completed
    assert any(f.startswith("The run misses the spec: ") for f in result.findings)


def test_a_force_drive_s_mpc_speaks_of_a_command_not_volts():
    force = load_plant("usp_lasi")  # a [force] plant: u is a command, F = gain·u
    assert force.motor is None
    lines = MPC()(force, 1e-3, 5.0).describe()
    assert "|u| ≤ 5 hard" in lines[0] and " V " not in lines[0]
    assert "|u| ≤ 3.5 V hard" in MPC()(load_plant("quanser_ip01"), 1e-3, 3.5).describe()[0]


def test_a_force_drive_s_mpc_check_rows_carry_no_volts():
    sc = load_scenario("mpc_step")
    result = run_scenario(scenario=replace(sc, duration=1.0, variants=sc.variants[:1], findings=None),
                          plant=load_plant("usp_lasi"))
    units = {r.name: r.unit for r in result.rows}
    assert "V" not in units.values() and any("|u|" in name for name in units)


def test_mpc_step_on_a_short_track_says_its_targets_lie_beyond_the_soft_limit(write_plant, capsys):
    """A ±0.35 m track: the 0.30 m target is past the MPC's 85 % soft limit, and seed 000's |x| ≤ 0.45 m is
    looser than the track itself; the findings say both."""
    path = write_plant(GOOD_PLANT.replace("travel = 0.8", "travel = 0.7"))
    main(["run", "mpc_step", "--plant", str(path), "--duration", "3", "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert ("On this rig's ±0.35 m track the MPC keeps |x| ≤ 0.297 m (soft, 85 % of half the travel): the 0.30 m "
            "step's target 0.3 m lies beyond it, so the cart stops short.") in data["findings"]
    assert data["notes"] == ["x_peak ≤ 0.45 m is not reached on this rig's ±0.35 m track: the end stop decides instead"]


def test_a_terminal_cost_slycot_cannot_solve_is_one_line(capsys):
    """A 1000 kg pendulum (inside the plant file's range): slycot raises its "may be inaccurate" warning as an
    exception from dlqr; it was a traceback."""
    assert main(["run", "mpc_step", "--set", "pendulum.mass=1000"]) == 2
    assert capsys.readouterr().err == (
        "invpend: error: MPC terminal cost (dlqr): python-control could not solve it for this plant: The computed "
        "solution may be inaccurate due to poor scaling or eigenvalues too close to the boundary of the unit circle.\n")


def test_a_variant_that_cannot_start_on_a_short_track_is_named_before_any_run(write_plant, capsys):
    short = write_plant(GOOD_PLANT.replace("travel = 0.8", "travel = 0.5"))
    assert main(["run", "mpc_step", "--plant", str(short)]) == 2
    assert capsys.readouterr().err == ("invpend: error: mpc_step, variant '0.55 m, MPC': starts the cart at x = -0.275 m, "
                                       "beyond this rig's end stops at ±0.25 m; it needs a track of at least 0.55 m\n")


def test_a_fallen_mpc_run_is_not_said_to_need_its_peak(capsys):
    """1.5 N of dry friction on the cart: the MPC's 0.30 m step drops the pendulum; the finding said "the MPC needs
    at most 3.50 V" of the run that fell."""
    main(["run", "mpc_step", "--set", "cart.coulomb_friction=1.5", "--set", "cart.viscous_friction=6",
          "--duration", "3", "--json", "-"])
    first = json.loads(capsys.readouterr().out)["findings"][0]
    assert first.startswith("On seed 000's 0.30 m step the MPC's run stopped at t = ") and "needs" not in first
