"""Every scenario of the catalogue, headless: its verdict and the physics it claims."""

import json
from dataclasses import replace

import numpy as np
import pytest

from conftest import GOOD_PLANT
from invpend.cli import main
from invpend.scenario import load_scenario, run, scenario_names

CATALOGUE = {
    "open_loop_step", "open_loop_tilt", "pole_placement_slow", "pole_placement", "pole_placement_rig", "observer",
    "lqr_balance", "kalman_balance", "tracking_integral", "disturbance", "model_mismatch", "sampling_and_delay",
    "swingup", "swingup_observer",
}


def test_the_catalogue_is_complete():
    assert CATALOGUE <= set(scenario_names())


@pytest.fixture(scope="module")
def results():
    """Each scenario run once, at full length (the whole catalogue takes a few seconds)."""
    return {name: run(scenario=load_scenario(name)) for name in sorted(CATALOGUE)}


def rows(result):
    return {r.name: r for r in result.rows}


def test_every_scenario_passes_its_verdict(results):
    failed = [name for name, result in results.items() if not result.passed]
    assert not failed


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
    print(f"{name}: {r['random hanging starts caught (of 50)']:.0f} of 50 random hanging starts caught")
    assert r["random hanging starts caught (of 50)"] >= 48
    assert result.trace.state[:, 1].min() < 0.5 < np.pi - 0.3 < result.trace.state[0, 1]  # it really came up


def test_swingup_on_the_other_shipped_plants():
    """usp_lasi swings up; ifam_lqr's long pendulum cannot within its (assumed) track, and says why."""
    from invpend import load_plant

    scenario = replace(load_scenario("swingup"), checks=replace(load_scenario("swingup").checks, campaign=5, required=5))
    lasi = run(scenario=scenario, plant=load_plant("usp_lasi"))
    assert lasi.passed
    ifam = run(scenario=scenario, plant=load_plant("ifam_lqr"))
    assert not ifam.passed
    assert "track budget" in ifam.findings[0] and "of the 0.88 J it needs" in ifam.findings[0]


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_every_scenario_runs_on_a_users_plant_file(name, write_plant, capsys):
    path = write_plant(GOOD_PLANT)
    code = main(["run", name, "--plant", str(path), "--duration", "2", "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert code in (0, 1) and data["plant"] == "test rig" and data["metrics"]


def test_variants_record_one_file_each(tmp_path, capsys):
    path = tmp_path / "kb.rrd"
    assert main(["run", "kalman_balance", "--duration", "1", "--rrd", str(path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kb-Kalman.rrd", "kb-derivative.rrd"]


def test_shortened_runs_still_judge(tmp_path):
    """--duration applies to every variant."""
    result = run(scenario=replace(load_scenario("lqr_balance"), duration=1.0))
    assert [len(r.trace) for r in result.runs[:3]] == [1001] * 3
