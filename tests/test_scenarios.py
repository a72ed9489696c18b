"""Every scenario of the catalogue, headless: its verdict and the physics it claims."""

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from conftest import GOOD_PLANT
from invpend import load_plant
from invpend.cli import main
from invpend.catalogue import load_scenario, scenario_names
from invpend.runner import run_scenario

CATALOGUE = {
    "open_loop_step", "open_loop_tilt", "pole_placement_slow", "pole_placement", "pole_placement_rig", "observer",
    "lqr_balance", "kalman_balance", "tracking_integral", "disturbance", "model_mismatch", "sampling_and_delay",
    "swingup", "swingup_observer", "robust_balance", "robust_tracking", "robust_filtering",
    "limit_cycle", "mpc_step", "mpc_tracking",
}


def test_the_catalogue_is_complete():
    assert CATALOGUE <= set(scenario_names())


@pytest.fixture(scope="module")
def results():
    """Each scenario run once, at full length (the whole catalogue takes a few seconds)."""
    return {name: run_scenario(scenario=load_scenario(name)) for name in sorted(CATALOGUE)}


def rows(result):
    return {r.name: r for r in result.rows}


def test_every_scenario_passes_its_verdict(results):
    failed = [name for name, result in results.items() if not result.passed]
    assert not failed


def test_plot_draws_one_figure_per_variant_of_every_scenario_with_units_and_the_verdict(results):
    """What `run NAME --plot` saves, read back from the figure objects: one per variant, units on every
    axis, the verdict in the title ("informative" for an informative variant); the linear prediction drawn for the linear state feedbacks."""
    import matplotlib.pyplot as plt

    from invpend.scope import run_figures

    for name, result in results.items():
        figures = run_figures(result)
        assert list(figures) == [r.label for r in result.runs], name
        for label, fig in figures.items():
            axes = fig.axes
            assert len(axes) == 3 and all(ax.get_ylabel().endswith("]") for ax in axes), (name, label)
            assert axes[-1].get_xlabel() == "time t [s]"
            heading = fig._suptitle.get_text().splitlines()[0]  # a second line says why a run stopped early
            informative = next(r.informative for r in result.runs if r.label == label)
            assert heading.endswith("informative" if informative else "PASS" if result.passed else "FAIL"), (name, label)
            plt.close(fig)
    lines = {line.get_label() for line in run_figures(results["tracking_integral"])["integral"].axes[0].get_lines()}
    assert any("linear" in line for line in lines), lines
    plt.close("all")


def test_open_loop_directions_and_model_agreement(results):
    step = results["open_loop_step"]
    x, th = step.trace.state[-1, 0], step.trace.state[-1, 1]
    assert th < -0.1 and x > 0.05  # falls left, cart right
    assert rows(step)["nonlinear model vs MuJoCo: max |Δθ| over 0.5 s"].value < 1e-3
    tilt = results["open_loop_tilt"]
    assert tilt.trace.state[-1, 1] > np.radians(10) and tilt.trace.state[-1, 0] < 0
    linear = rows(tilt)["linear model vs MuJoCo: max |Δθ| over 0.5 s"].value
    nonlinear = rows(tilt)["nonlinear model vs MuJoCo: max |Δθ| over 0.5 s"].value
    assert linear > 10 * nonlinear  # the linear model departs as the angle grows


def test_pole_sets_of_seed000(results):
    assert rows(results["pole_placement"])["cart_rise_time"].value < 1.0
    slow = rows(results["pole_placement_slow"])
    assert not slow["cart_rise_time"].passed and slow["cart_rise_time"].value > 2.0
    rig = results["pole_placement_rig"]
    assert rig.values["u_peak_commanded"] > 3.5 and np.abs(rig.trace.u_applied).max() <= 3.5
    # The rig ran on quantised potentiometers: readings sit on the 12-bit grid.
    q = rig.plant.cart.travel / 4096
    counts = (rig.trace.measured[:, 0] + rig.plant.cart.travel / 2) / q
    assert np.allclose(counts, np.round(counts))


def test_observer_estimates_from_measurements_only(results):
    r = rows(results["observer"])
    assert r["RMS error of θ estimate"].value < 1e-3
    assert r["RMS error of dθ/dt estimate"].value < 0.02
    assert "estimator poles (s-plane): -23, -22, -21, -20" in results["observer"].runs[0].design


def test_lqr_balance_against_seed001(results):
    result = results["lqr_balance"]
    gain = result.runs[0].controller.gain
    assert np.abs(gain.K).max() < 100  # the published K is ~1e11
    assert gain.K[0, 0] == pytest.approx(-np.sqrt(1 / 0.1))  # position weight 1, R = 0.1
    assert any("10^7 too small" in s for s in result.findings)
    by_label = {r.label: r for r in result.runs}
    assert all(by_label[label].trace.completed for label in ("2°", "5°", "10°"))
    assert "end stop" in by_label["15°"].trace.stop_reason


def test_kalman_beats_the_filtered_derivative_on_the_same_noise(results):
    result = results["kalman_balance"]
    kal, der = result.runs
    assert np.array_equal(kal.trace.measured[:1], der.trace.measured[:1])  # same noise, same start
    r = rows(result)
    assert r["RMS dθ/dt error, Kalman / derivative"].value < 0.5


def test_tracking_removes_the_push(results):
    result = results["tracking_integral"]
    integral, plain = result.runs
    last = rows(result)["r = -0.25 m until t = 41.0 s: |x − r| / step"].value
    assert last < 0.02
    end = plain.trace.t > 40.5
    assert np.abs(plain.trace.state[end, 0] - plain.trace.reference[end]).mean() > 0.02  # without ξ the push remains
    assert np.abs(integral.trace.state[:, 0]).max() < result.plant.cart.travel / 2


def test_disturbances_are_recovered(results):
    r = [row for row in results["disturbance"].rows if "back within" in row.name]
    assert len(r) == 4 and all(row.passed for row in r)


def test_model_mismatch_finds_the_back_emf_mistake(results):
    result = results["model_mismatch"]
    by_label = {r.label: r for r in result.runs}
    assert by_label["correct model"].trace.completed
    assert by_label["inertia about the pivot"].trace.completed
    assert not by_label["back-EMF with Kg"].trace.completed
    assert by_label["both mistakes, derivative"].trace.completed
    assert result.findings[-1] == "Alone, only “back-EMF with Kg” explains the instability seed 000 met with its observer."


def test_sampling_and_delay_finds_where_it_breaks(results):
    result = results["sampling_and_delay"]
    held = {r.label: r.trace.completed and r.values["final_theta"] < 0.01 for r in result.runs}
    assert held["1000 Hz"] and held["200 Hz"] and held["50 Hz"]
    assert all(held[f"1 kHz + {d} ms delay"] for d in (1, 2, 5))
    assert not held["1 kHz + 150 ms delay"]
    assert "it breaks at" in result.findings[0] and "it breaks with" in result.findings[1]
    r = rows(result)  # the delay margin, bisected in MuJoCo to 1 ms and predicted by the linear loop's PM/ω
    assert 0.080 <= r["delay_margin_measured"].value < 0.100
    assert abs(r["delay_margin_measured"].value - r["delay_margin_predicted"].value) <= 0.002
    assert "Bisected in MuJoCo, the delay margin is" in result.findings[2]


def _swingup_rows(result):
    return {r.name: r.value for r in result.rows}


@pytest.mark.parametrize("name", ["swingup", "swingup_observer"])
def test_swingup_on_quanser_within_its_limits(results, name):
    """Caught by 10 s, balanced 5 s later, inside the track, 48+ of 50 random starts (here: the count)."""
    result = results[name]
    r = _swingup_rows(result)
    assert r["caught (last switch to balance) at"] <= 10.0
    assert r["max |θ| from 5 s after the catch"] < 0.05 and r["max |x| from 5 s after the catch"] < 0.05
    assert r["largest |x| / (travel/2)"] < 0.9  # no end-stop contact, with margin
    assert np.abs(result.trace.u_applied).max() <= result.plant.input_limit
    print(f"{name}: {r['random hanging starts that passed every margin (of 50)']:.0f} of 50 random hanging starts passed")
    assert r["random hanging starts that passed every margin (of 50)"] >= 48
    from invpend.model import wrap

    assert np.abs(wrap(result.trace.state[:, 1])).min() < 0.05 and result.trace.state[0, 1] > np.pi - 0.3  # it came up


def test_swingup_on_the_other_shipped_plants():
    """usp_lasi swings up; ifam_lqr's long pendulum cannot within its (assumed) track in the time allowed, and
    says why: ideal pumping within the 1.84 m/s² its 0.8 m track holds needs 6.6 s, more than half of the 10 s."""
    from invpend import load_plant

    scenario = replace(load_scenario("swingup"), checks=replace(load_scenario("swingup").checks, campaign=5, required=5))
    lasi = run_scenario(scenario=scenario, plant=load_plant("usp_lasi"))
    assert lasi.passed
    ifam = run_scenario(scenario=scenario, plant=load_plant("ifam_lqr"))
    assert not ifam.passed
    assert "not feasible by the rule" in ifam.findings[0] and "the track allows 1.84" in ifam.findings[0]
    assert rows(ifam)["ideal pumping time within a_max"].value == pytest.approx(6.58, abs=0.01)


# Each scenario on the test rig, cut to 2 s: its exit code, and why.
ON_THE_TEST_RIG_FOR_2_S = {
    "open_loop_step": 0, "open_loop_tilt": 0,  # their 0.5 s comparison fits
    "pole_placement": 1,  # the pendulum has not settled within 2 s (spec: settled, 2 % band, by 5 s)
    "pole_placement_slow": 1,  # slow poles: not settled either, beyond the failures it reproduces
    "pole_placement_rig": 1,  # the rig's design overshoots the test rig's shorter (0.8 m) track: end stop
    "observer": 0, "lqr_balance": 0, "kalman_balance": 0, "model_mismatch": 0, "sampling_and_delay": 0,
    "tracking_integral": 1,  # the first step (to +0.20 m) has not settled by 2 s
    "disturbance": 1,  # its taps come at 4, 7 and 10 s: their recoveries are not measurable in 2 s
    "swingup": 1, "swingup_observer": 1,  # not caught by 2 s
    "robust_balance": 0,  # with --uncertain (the test rig has no [uncertainty] table), as robust_tracking
    "robust_tracking": 1,  # the step at 1 s has not settled by 2 s on any plant of the set
    "robust_filtering": 0,
    "limit_cycle": 1,  # its cycle is measured after 10 s: nothing to measure in 2 s
    "mpc_step": 1,  # 0.30 m: the pendulum not settled by 2 s; the 0.55 m step is for the IP01's 0.914 m track,
    # on the test rig's 0.8 m one the MPC's soft limit (0.34 m) leaves too little room: it reaches the end stop
    "mpc_tracking": 1,  # the cart not yet within 2 % of the first plateau at 2 s
}


def test_the_expected_codes_cover_the_catalogue():
    assert set(ON_THE_TEST_RIG_FOR_2_S) == CATALOGUE


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_every_scenario_runs_on_a_users_plant_file(name, write_plant, capsys):
    path = write_plant(GOOD_PLANT)
    extra = ["--uncertain", "pendulum.mass=0.8x..1.2x"] if name.startswith("robust_") else []
    code = main(["run", name, "--plant", str(path), "--duration", "2", "--json", "-", *extra])
    data = json.loads(capsys.readouterr().out)
    assert data["plant"] == "test rig" and data["duration"] == 2.0 and data["metrics"]
    assert code == ON_THE_TEST_RIG_FOR_2_S[name]
    assert data["verdict"] == ("pass" if code == 0 else "fail")
    if name == "pole_placement_rig":
        assert data["runs"][0]["stop_reason"].startswith("hit the end stop")


def test_variants_record_one_file_each(tmp_path, capsys):
    path = tmp_path / "kb.rrd"
    assert main(["run", "kalman_balance", "--duration", "1", "--rrd", str(path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kb-Kalman.rrd", "kb-derivative.rrd"]


def test_shortened_runs_still_judge(tmp_path):
    """--duration applies to every variant."""
    result = run_scenario(scenario=replace(load_scenario("lqr_balance"), duration=1.0))
    assert [len(r.trace) for r in result.runs[:3]] == [1001] * 3


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("duration", ["0.01", "0.002"])
@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_runs_too_short_for_their_figures_say_so_without_warnings(name, duration, capsys):
    """A 10 ms or 2 ms run: no numpy warning (they are errors here) and no traceback; what cannot be
    measured is NaN, printed "n/a", and a bounded figure that cannot be measured fails the verdict."""
    if name == "sampling_and_delay":  # its slowest variants sample every 20 ms and 5 ms
        code = main(["run", name, "--duration", duration])
        assert code == 2 and "is not a whole number of" in capsys.readouterr().err
        return
    code = main(["run", name, "--duration", duration, "--json", "-"])
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert captured.err == "" and code == (0 if data["verdict"] == "pass" else 1)
    nan = {row["metric"] for row in data["metrics"] if row["value"] == "nan"}
    bounded_nan = [row for row in data["metrics"] if row["metric"] in nan and row["limit"] is not None]
    assert all(not row["pass"] for row in bounded_nan)
    if name in ("pole_placement", "pole_placement_slow", "pole_placement_rig", "observer"):
        assert {"cart_rise_time", "cart_settling_time", "steady_state_error"} <= nan and code == 1
    if name in ("open_loop_step", "open_loop_tilt"):  # the 0.5 s comparison cannot be made
        assert code == 1 and "the checks need: they are not measured" in data["findings"][0]
    if name == "observer":
        assert {"RMS error of θ estimate", "RMS error of dθ/dt estimate"} <= nan
        main(["run", name, "--duration", duration])
        table = capsys.readouterr().out
        assert re.search(r"RMS error of θ estimate +n/a", table) and "cart_rise_time" in table


def test_robust_balance_the_certified_design_holds_where_the_lqr_fails(results):
    """Seed 002's subject, in MuJoCo: on the stressed set the nominal LQR balances fewer than 80 % of 200 plants and
    the guaranteed-cost design at least 95 %, their 95 % intervals apart; on the plant's own set both hold."""
    result = results["robust_balance"]
    r = rows(result)
    assert r["stressed set, lqr: success_rate"].value < 0.8
    assert r["stressed set, guaranteed_cost: success_rate"].value >= 0.95
    assert r["stressed set, lqr: success_rate, 95 % interval high"].value \
        < r["stressed set, guaranteed_cost: success_rate, 95 % interval low"].value
    assert r["lqr: success_rate"].value >= 0.95 and r["guaranteed_cost: success_rate"].value >= 0.95
    for prefix in ("", "stressed set, "):
        assert r[f"{prefix}guaranteed_cost: certificate, worst V(x⁺)/V(x) over the vertices"].value < 1
        assert r[f"{prefix}guaranteed_cost: stability certified on the whole set (1) or not (0)"].value == 1
        assert r[f"{prefix}robust_lqr: designed (1) or not (0)"].value == 0
        assert r[f"{prefix}hinf: H∞ level γ (< 1: stable on the norm-bounded set)"].value > 0
    text = " ".join(result.findings)
    assert "the nominal LQR fails where the certified design holds" in text
    assert "; γ = " in text and "stopped early (a fall or the end stop)" in text  # the stressed LQR's misses
    assert "cancelling E_F·x + E_G·u" in text


def test_robust_balance_needs_an_uncertainty_set(write_plant, capsys):
    path = write_plant(GOOD_PLANT)
    assert main(["run", "robust_balance", "--plant", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "invpend: error: test rig: robust_balance needs the plant's [uncertainty] table (or --uncertain)"


def test_robust_tracking_with_integral_action_across_the_set(results):
    """The integral designs on the stressed set: the certified one tracks at least 95 % of the plants, the LQR fewer,
    intervals apart."""
    r = rows(results["robust_tracking"])
    gc, lqr = "stressed set, guaranteed_cost: success_rate", "stressed set, lqr: success_rate"
    assert r[gc].value >= 0.95 and r[lqr].value < r[gc].value
    assert r[f"{lqr}, 95 % interval high"].value < r[f"{gc}, 95 % interval low"].value
    assert r["stressed set, guaranteed_cost: certificate, worst V(x⁺)/V(x) over the vertices"].value < 1
    assert r["lqr: success_rate"].value >= 0.95  # on the plant's own set the LQR is enough


def test_robust_filtering_compares_the_filters_on_the_same_plants_and_noise(results):
    """Kalman against Sayed's filter on 100 plants of quanser_ip01's set: both balance every plant; the rows
    and the finding say, with numbers, that the robust filter is worse on average and better only in the worst
    dx/dt (what this rig shows; the issue's hoped-for margin is not there)."""
    result = results["robust_filtering"]
    r = rows(result)
    assert r["Kalman: success_rate"].value == 1 and r["robust Kalman: success_rate"].value == 1
    across = r["robust Kalman / Kalman: RMS dθ/dt error across the set, mean"].value
    assert across == pytest.approx(r["robust Kalman: RMS dθ/dt error across the set, mean"].value
                                   / r["Kalman: RMS dθ/dt error across the set, mean"].value)
    assert across > 1 and r["robust Kalman: RMS dx/dt error across the set, worst"].value \
        < r["Kalman: RMS dx/dt error across the set, worst"].value
    # the mismatch is what hurts: across the set the Kalman filter's errors are several times its nominal ones
    assert r["Kalman: RMS dθ/dt error across the set, mean"].value > 3 * r["Kalman: RMS dθ/dt error, nominal plant"].value
    text = " ".join(result.findings)
    assert f"errors are {r['robust Kalman / Kalman: RMS dx/dt error across the set, mean'].value:.2f}× and {across:.2f}×" in text
    assert "Why: Sayed's filter minimises" in text
    # one mismatch at a time: the cart's friction at the top of its range hurts the Kalman filter most, and
    # there the robust filter lowers the cart-velocity error but raises the pendulum's
    at = "at cart.viscous_friction = 5"
    assert r[f"Kalman: RMS dθ/dt error {at}"].value > 10 * r["Kalman: RMS dθ/dt error, nominal plant"].value
    assert r[f"robust Kalman / Kalman: RMS dx/dt error {at}"].value < 1 < r[f"robust Kalman / Kalman: RMS dθ/dt error {at}"].value
    assert f"the Kalman filter errs most {at}" in text and "(lower on dx/dt, higher on dθ/dt)" in text


def test_limit_cycle_is_made_by_the_friction_and_predicted_by_its_describing_function(results):
    """Seed 000's "balanced but kept oscillating": with 0.5 N of dry friction on the rig's sensors the cart swings
    ±12.5 mm every 2.4 s, the describing function says ±14.9 mm every 2.18 s (within 30 %); without friction the
    quantised readings move it by a twentieth of that; on ideal sensors the cart sticks and the period lengthens."""
    result = results["limit_cycle"]
    r = rows(result)
    assert r["rig: amplitude: |measured / predicted − 1|"].value <= 0.3
    assert r["rig: period: |measured / predicted − 1|"].value <= 0.3
    assert r["rig: amplitude_predicted"].value == pytest.approx(0.0149, rel=0.02)
    assert r["rig: amplitude_measured"].value > 10 * r["quantisation, no dry friction: amplitude_measured"].value
    assert r["friction, ideal sensors: period_measured"].value > 1.3 * r["rig: period_measured"].value
    text = " ".join(result.findings)
    assert "The dry friction makes the cycle" in text and "a dwell the relay model does not have" in text


def test_robust_kalman_recipe_is_the_kalman_filter_without_uncertainty():
    from invpend import load_plant
    from invpend.recipes import Kalman, RobustKalman
    from invpend.seeds import rig_potentiometers

    plant = load_plant("quanser_ip01")
    certain = replace(plant, uncertainty=())
    kalman = Kalman(rig_potentiometers.variances)(plant, 1e-3).design
    assert np.abs(RobustKalman(rig_potentiometers.variances)(certain, 1e-3).design.L - kalman.L).max() \
        <= 1e-8 * np.abs(kalman.L).max()
    assert np.abs(RobustKalman(rig_potentiometers.variances)(plant, 1e-3).design.L - kalman.L).max() > 1e-3


def test_swingup_campaign_follows_the_seed_and_explains_its_misses():
    """--seed moves the campaign's starts (seed 0 keeps the catalogue's); a missed start is explained."""
    from invpend import load_plant
    from invpend.checks import SwingUpChecks

    check = SwingUpChecks(campaign=3, required=3)
    plant = load_plant("ifam_lqr")  # its long pendulum cannot be swung up inside its track: every start misses
    assert check.starts(plant, 0) == SwingUpChecks(campaign=3).starts(plant)
    assert check.starts(plant, 0) != check.starts(plant, 1)
    base = replace(load_scenario("swingup"), checks=check, duration=6.0)
    starts = check.run_campaign(plant, base)
    assert [s.x0 for s in starts] == check.starts(plant, 0) and not any(s.passed for s in starts)
    assert all("of the 0.88 J it needs" in s.why and "closest to upright" in s.why for s in starts)
    moved = check.run_campaign(plant, replace(base, seed=1))
    assert [s.x0 for s in moved] == check.starts(plant, 1)
    text = check.campaign_finding(plant, run_scenario(scenario=base, plant=plant).runs[0])
    assert text.startswith("0 of 3 random hanging starts passed every margin (caught by 10 s; from 5 s after the "
                           "catch |θ| ≤ 0.05 rad and |x| ≤ 0.04 m; |x| within 90 % of the half-travel; |u| within its "
                           f"limit); not passed: #0 (x0 = {starts[0].x0[0]:+.3f} m, θ0 = ")


def test_swingup_campaign_counts_starts_that_passed_every_margin_and_says_which_a_caught_one_failed():
    """Dry cart friction: the balance holds θ but leaves the cart off centre. The start is caught in time and fails
    only the |x| margin: the count says "passed every margin", the finding says it was caught and which margin it
    failed, by how much. That |x| margin is a share of the half-travel, not one figure for every track."""
    from invpend import load_plant
    from invpend.checks import SwingUpChecks

    check = SwingUpChecks(campaign=1, required=1)
    assert check.position_limit(load_plant("quanser_ip01")) == pytest.approx(0.0457)
    sticky = load_plant("quanser_ip01").with_values({"cart.coulomb_friction": 0.8})
    scenario = replace(load_scenario("swingup"), checks=check, duration=10.0)
    result = run_scenario(scenario=scenario, plant=sticky)
    assert rows(result)["random hanging starts that passed every margin (of 1)"].value == 0
    [start] = check.run_campaign(sticky, result.runs[0].scenario)
    assert start.t_catch < 10.0 and start.why.startswith(f"caught at {start.t_catch:.2f} s; failed: max |x| from 5 s "
                                                         "after the catch (0.05")
    assert start.why.endswith(" m > 0.0457 m)")
    text = check.campaign_finding(sticky, result.runs[0])
    assert "0 of 1 random hanging starts passed every margin" in text
    assert "; 1 of the 1 that did not were caught in time and failed a margin after; not passed: #0 (x0 = " in text


def test_swingup_diagnosis_says_what_the_run_shows_not_a_fallback():
    """No budget ran out: the finding says what the run shows, not "the pumping could not add energy faster than the
    losses" (which it said on a rig without any friction, and when the command stayed far below its limit)."""
    from invpend import load_plant

    base = load_scenario("swingup")
    scenario = replace(base, checks=replace(base.checks, campaign=0))
    quanser = load_plant("quanser_ip01")
    weak = quanser.with_values({"motor.voltage_limit": 1.5})  # no friction at all: slow pumping
    run = run_scenario(scenario=scenario, plant=weak).runs[0]
    why = base.checks.diagnosis(weak, run)
    assert "the energy was still rising when the run ended (" in why and "losses" not in why
    assert why.endswith("pumping this slow needs longer than the 10 s allowed; closest to upright 1.35 rad; failed: "
                        "never caught")
    held = quanser.with_values({"pendulum.coulomb_friction": 0.1})  # the pivot sticks; the swing-up leaves it out
    result = run_scenario(scenario=scenario, plant=held)
    assert "the command stayed within 32 % of its limit: the swing-up did not push harder; dry friction may have held " \
           "it: the pivot's 0.1 N·m (the pendulum swung 0.03 rad at most)" in result.findings[0]


def test_swingup_campaign_starts_on_the_rig_s_own_track(write_plant):
    """The random starts' cart positions: ±0.1 m on the shipped rigs' tracks, a quarter of the half-travel on a
    shorter one (a ±0.1 m start on a 0.1 m track is beyond the end stops: the whole command aborted)."""
    from invpend import load_plant
    from invpend.checks import SwingUpChecks

    check = SwingUpChecks(campaign=50)
    for name in ("quanser_ip01", "usp_lasi", "ifam_lqr"):
        assert check.start_spread(load_plant(name)) == 0.1
    short = load_plant(write_plant(GOOD_PLANT.replace("travel = 0.8", "travel = 0.1")))
    x0 = np.array([s[0] for s in check.starts(short)])
    assert np.abs(x0).max() <= 0.25 * 0.05 and np.abs(x0).max() > 0.2 * 0.05
    few = replace(check, campaign=2, required=2)
    scenario = replace(load_scenario("swingup"), checks=few, duration=1.0)
    assert len(few.run_campaign(short, scenario)) == 2  # every start runs (none is refused as beyond the end stops)


def test_robust_findings_do_not_claim_the_lqr_suffices_when_nothing_succeeds():
    """Cut to 3 s, the 6 s stretch of robust_tracking cannot settle: no design succeeds, and the finding says so."""
    from invpend.robust_campaign import RobustCampaign
    from invpend.checks import TrackingSteps

    campaign = RobustCampaign(methods=("lqr", "guaranteed_cost"), q=(10.0, 10.0, 1.0, 1.0, 20.0), r=0.1, integral=True,
                              tracking=TrackingSteps(tail=0.5, tolerance=0.05), samples=4)
    scenario = replace(load_scenario("robust_tracking"), duration=3.0, checks=campaign, findings=campaign.findings)
    result = run_scenario(scenario=scenario)
    assert rows(result)["lqr: success_rate"].value == 0 and not result.passed
    assert "no design reaches 95 %" in result.findings[-1] and "already succeeds" not in " ".join(result.findings)
    # each design's sentence says which condition its samples missed (it pointed at rows that do not exist)
    assert "tracked the steps on 0 of 4 plants (0.0 %, 95 % interval 0.0–49.0 %); of the 4 missed, 4 do not track a " \
           "step, " in result.findings[0]
    assert "certified on the whole set (of stability: it says nothing of how close to upright or how fast to the " \
           "step)" in result.findings[0]


def test_tracking_integral_says_when_the_push_is_beyond_the_drive(write_plant, capsys):
    """A drive whose largest force is below the 4 N push: the finding says no controller can hold it, and the
    integral run's sentence says where it stopped and judges only the stretches it finished."""
    path = write_plant(GOOD_PLANT.replace("voltage_limit = 6.0", "voltage_limit = 1.8"))
    assert load_plant(path).largest_force == pytest.approx(0.008 * 4 / 0.006 * 1.8 / 2.5)
    main(["run", "tracking_integral", "--plant", str(path), "--duration", "30", "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    findings = data["findings"]
    stretches = [m["metric"] for m in data["metrics"] if m["metric"].startswith("r = ")]
    assert stretches and all(m.split("until t = ")[1].split(" s")[0] in ("6.0", "11.0", "16.0", "21.0", "26.0")
                             for m in stretches)  # planned ends only: the stretch the stop cut has no row
    assert findings[0] == ("The 4 N push from t = 21.5 s is more than this drive's largest force (3.84 N): "
                           "no controller can hold the cart against it.")
    assert "ends every stretch it finished within" in findings[1] and ", and stopped at t = " in findings[1]


def test_swingup_says_a_run_shorter_than_its_deadline_is_too_short(capsys):
    """A 3 s run against the 10 s deadline: no physical diagnosis (the energy budget was not the matter)."""
    main(["run", "swingup", "--duration", "3", "--json", "-"])
    [finding] = json.loads(capsys.readouterr().out)["findings"]
    assert finding.startswith("The 3 s run is too short to judge the swing-up: it is allowed 10 s")


HEAVY_RIG = GOOD_PLANT.replace("mass = 0.5", "mass = 1.2").replace("travel = 0.8", "travel = 1.6") \
    .replace("mass = 0.2", "mass = 0.6").replace("com_distance = 0.3", "com_distance = 0.5") \
    .replace("torque_constant = 0.008", "torque_constant = 0.005").replace("back_emf_constant = 0.008",
                                                                        "back_emf_constant = 0.005") \
    .replace("resistance = 2.5", "resistance = 4.0").replace("voltage_limit = 6.0", "voltage_limit = 5.0")
"""A heavy, long pendulum on a weak motor (a new-user trial's rig): seed 000's 3.5 V clamp holds it half the time."""


def test_sampling_and_delay_shows_but_does_not_check_a_linear_margin_on_a_clamped_loop(write_plant, capsys):
    path = write_plant(HEAVY_RIG)
    main(["run", "sampling_and_delay", "--plant", str(path), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    gap = next(m for m in data["metrics"] if m["metric"] == "delay margin, |measured − predicted|")
    assert gap["limit"] is None and gap["value"] > 0.002
    assert "so the two need not agree: their gap is shown, not checked." in data["findings"][-1]


def test_open_loop_step_stopped_by_a_short_track_still_says_which_way_things_went(write_plant, capsys):
    """The end stop at 0.498 s of the 0.5 s window: no check is measured, but the finding gives the directions
    over the part that ran."""
    path = write_plant(GOOD_PLANT.replace("travel = 0.8", "travel = 0.1"))
    main(["run", "open_loop_step", "--plant", str(path), "--json", "-"])
    [finding, *_] = json.loads(capsys.readouterr().out)["findings"]
    assert "the checks need: they are not measured; over the " in finding
    assert "the pendulum has fallen to the left" in finding and "the cart has moved right" in finding


def test_a_stretch_cut_by_the_stop_has_no_row(write_plant, capsys):
    """The heavy rig falls at 22.8 s, 1.8 s into the stretch that ends at 26 s: no row for it (its name would
    carry the stop time), the finished stretches keep theirs."""
    main(["run", "tracking_integral", "--plant", str(write_plant(HEAVY_RIG)), "--duration", "25", "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    ends = [m["metric"].split("until t = ")[1].split(" s")[0] for m in data["metrics"] if m["metric"].startswith("r = ")]
    assert data["runs"][0]["stop_reason"] and ends == ["6.0", "11.0", "16.0", "21.0"]


def test_open_loop_directions_are_read_at_the_horizontal_on_a_fast_rig(write_plant):
    """A light 0.1 m pendulum (unstable pole ~8.6 /s) is past hanging by 0.5 s, its cart pulled back right: the
    fall's directions are read when it reaches the horizontal (at 0.5 s the tilt read "cart moved right", FAIL)."""
    from conftest import GOOD_PLANT

    text = GOOD_PLANT.replace("mass = 0.2", "mass = 0.03").replace("com_distance = 0.3", "com_distance = 0.1\n"
                                                                   "inertia = 1e-4")
    result = run_scenario(scenario=load_scenario("open_loop_tilt"), plant=load_plant(write_plant(text)))
    r = rows(result)
    assert r["cart moves left: x − x(0) by 0.5 s or the horizontal"].value < 0 and result.passed
    assert result.findings[0].startswith("By 0.")
    assert ", when the pendulum reaches the horizontal, the pendulum has fallen on" in result.findings[0]
