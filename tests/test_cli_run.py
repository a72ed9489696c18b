"""`invpend run` / `invpend list` and the scenario scripts as a user runs them."""

import json
import warnings
import os
import subprocess
import sys

import pytest

from conftest import GOOD_PLANT
from invpend.cli import main
from invpend.paths import scenarios_dir


def test_list_names_every_scenario_with_a_line(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("pole_placement", "pole_placement_slow"):
        assert any(line.startswith(name + " ") for line in out.splitlines())


def test_list_prints_each_scripts_summary_without_running_it(capsys, monkeypatch):
    from invpend import catalogue

    monkeypatch.setattr(catalogue, "load_scenario", lambda name: pytest.fail(f"{name}'s script was run"))
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = catalogue.scenario_names()
    assert lines == [f"{name:<24} {catalogue.read_summary(scenarios_dir() / f'{name}.py')}" for name in names]


STATIC_SCRIPT = '''
from invpend.recipes import Hold
from invpend.scenario import Scenario

SCENARIO = Scenario(name="static", summary="read from " "the text", plant="quanser_ip01", duration=1.0,
                    controller=Hold())
'''


def test_list_loads_only_a_script_whose_summary_is_not_a_literal(tmp_path, monkeypatch, capsys):
    from invpend import catalogue

    (tmp_path / "static.py").write_text(STATIC_SCRIPT)
    (tmp_path / "computed.py").write_text(STATIC_SCRIPT.replace('name="static"', 'name="computed"').replace(
        'summary="read from " "the text"', 'summary="made " + "at run time"'))
    monkeypatch.setattr(catalogue, "scenarios_dir", lambda: tmp_path)
    assert catalogue.read_summary(tmp_path / "static.py") == "read from the text"
    with pytest.raises(catalogue.SummaryError, match=r"computed.py, line 5: summary= must be a string literal"):
        catalogue.read_summary(tmp_path / "computed.py")
    loaded, load = [], catalogue.load_scenario
    monkeypatch.setattr(catalogue, "load_scenario", lambda name: loaded.append(name) or load(name))
    assert main(["list"]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{'computed':<24} made at run time",
                                                     f"{'static':<24} read from the text"]
    assert loaded == ["computed"]


def test_run_prints_the_table_and_exits_0_on_pass(capsys, tmp_path):
    path = tmp_path / "pp.json"
    assert main(["run", "pole_placement", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "cart_rise_time" in out and "verdict: PASS" in out and "u_peak_commanded" in out
    data = json.loads(path.read_text())
    assert data["verdict"] == "pass"
    rows = {row["metric"]: row for row in data["metrics"]}
    assert rows["cart_rise_time"]["pass"] and rows["cart_rise_time"]["limit"] == 1.0


def test_a_failing_spec_exits_1(capsys):
    """The final pole set cut to 1 s: the pendulum has not settled, so the spec fails."""
    assert main(["run", "pole_placement", "--duration", "1.0"]) == 1
    assert "verdict: FAIL" in capsys.readouterr().out


def test_reproduced_failure_passes(capsys):
    assert main(["run", "pole_placement_slow"]) == 0
    out = capsys.readouterr().out
    assert "FAIL (expected)" in out and "verdict: PASS" in out


def test_run_on_a_users_plant_file(capsys, write_plant):
    """The design is made for the plant it runs on: seed 000's spec holds on the test rig too."""
    path = write_plant(GOOD_PLANT)
    code = main(["run", "pole_placement", "--plant", str(path), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert data["plant"] == "test rig" and data["plant_file"] == str(path)
    assert code == 0 and data["verdict"] == "pass"
    assert {row["metric"] for row in data["metrics"]} >= {"cart_rise_time", "pendulum_settling_time", "u_peak_applied"}


def refused(capsys, argv) -> str:
    """Run ``invpend ARGV`` in-process; it must exit 2 with one line on stderr and nothing on stdout."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's refusals
        code = exc.code
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and "Traceback" not in err and err.count("\n") == 1, (code, out, err)
    return err.rstrip("\n")


def test_bad_input_exits_2(capsys, write_plant):
    assert refused(capsys, ["run", "no_such_scenario"]).startswith("invpend: error: no scenario named 'no_such_scenario'")
    assert refused(capsys, ["run", "pole_placement", "--plant", str(write_plant("name = 1\n"))]).startswith(
        "invpend: error: ")


@pytest.mark.parametrize("option, value, message", [
    ("--duration", "inf", "argument --duration: must be a finite number, got 'inf'"),
    ("--duration", "nan", "argument --duration: must be a finite number, got 'nan'"),
    ("--duration", "0", "argument --duration: must be > 0, got '0'"),
    ("--duration", "-1", "argument --duration: must be > 0, got '-1'"),
    ("--duration", "ten", "argument --duration: expected a number, got 'ten'"),
    ("--seed", "-1", "argument --seed: must be >= 0, got '-1'"),
    ("--seed", "1.5", "argument --seed: expected a whole number, got '1.5'"),
    ("--rrd-every", "0", "argument --rrd-every: must be >= 1, got '0'"),
    ("--rrd", "", "argument --rrd: must be a path, got an empty string"),
    ("--json", " ", "argument --json: must be a path, got an empty string"),
])
def test_unusable_option_values_are_one_line(capsys, option, value, message):
    assert refused(capsys, ["run", "pole_placement", option, value]) == f"invpend run: error: {message}"


def test_a_duration_that_is_not_whole_control_periods_names_the_option(capsys):
    assert refused(capsys, ["run", "pole_placement", "--duration", "1.0005"]) == (
        "invpend: error: --duration 1.0005 s is not a whole number of 0.001 s control periods")
    # Every variant's period counts: sampling_and_delay runs down to 10 Hz.
    assert refused(capsys, ["run", "sampling_and_delay", "--duration", "0.01"]) == (
        "invpend: error: --duration 0.01 s is not a whole number of 0.02 s control periods (variant '50 Hz')")
    assert refused(capsys, ["run", "pole_placement", "--duration", "1e9"]).startswith(
        "invpend: error: --duration 1e+09 s is too long: its 1e+12 samples would need more than half of this machine's ")


def test_output_paths_are_checked_before_the_run(capsys, tmp_path):
    afile = tmp_path / "old.rrd"
    afile.write_text("precious")
    (tmp_path / "sub").mkdir()
    cases = [
        ("--rrd", tmp_path / "missing" / "x.rrd", f"folder {tmp_path / 'missing'} does not exist"),
        ("--json", tmp_path / "missing" / "x.json", f"folder {tmp_path / 'missing'} does not exist"),
        ("--rrd", afile / "x.rrd", f"{afile} is a file, not a folder"),
        ("--json", afile / "deeper" / "x.json", f"{afile} is a file, not a folder"),
        ("--json", tmp_path / "sub", "is a folder, not a file"),
        ("--rrd", afile, "exists; refusing to overwrite it (use --force)"),
        ("--rrd", tmp_path / "pp.txt", "the file must end in .rrd"),
    ]
    for option, path, what in cases:
        # A 10 s run that would print its table and then fail: the refusal comes first, stdout stays empty.
        assert refused(capsys, ["run", "pole_placement", option, str(path)]) == f"invpend: error: {option} {path}: {what}"
    assert afile.read_text() == "precious" and sorted(p.name for p in tmp_path.iterdir()) == ["old.rrd", "sub"]


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux's /proc, where even root cannot create files")
def test_an_output_path_that_cannot_be_written_is_refused_even_for_root(capsys):
    assert refused(capsys, ["run", "pole_placement", "--json", "/proc/invpend.json"]).startswith(
        "invpend: error: --json /proc/invpend.json: cannot be written (")
    assert refused(capsys, ["run", "pole_placement", "--rrd", "/proc/invpend.rrd"]).startswith(
        "invpend: error: --rrd /proc/invpend.rrd: cannot be written (")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into a 0o500 folder anyway")
def test_a_read_only_folder_is_refused(capsys, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        assert refused(capsys, ["run", "pole_placement", "--rrd", str(folder / "x.rrd")]) == (
            f"invpend: error: --rrd {folder / 'x.rrd'}: cannot be written (Permission denied)")
    finally:
        folder.chmod(0o700)


def test_every_variant_file_is_checked_before_any_is_written(capsys, tmp_path):
    """kalman_balance writes kb-Kalman.rrd and kb-derivative.rrd: an existing second one stops the run before the first."""
    (tmp_path / "kb-derivative.rrd").write_bytes(b"earlier run")
    path = tmp_path / "kb.rrd"
    assert refused(capsys, ["run", "kalman_balance", "--duration", "1", "--rrd", str(path)]) == (
        f"invpend: error: --rrd {tmp_path / 'kb-derivative.rrd'}: exists; refusing to overwrite it (use --force)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kb-derivative.rrd"]
    assert (tmp_path / "kb-derivative.rrd").read_bytes() == b"earlier run"


def test_a_scenario_script_refuses_bad_input_the_same_way(tmp_path):
    script = scenarios_dir() / "pole_placement.py"
    for args, line in [
        (["--duration", "inf"], "pole_placement.py: error: argument --duration: must be a finite number, got 'inf'"),
        (["--rrd", str(tmp_path / "no" / "x.rrd")],
         f"pole_placement.py: error: --rrd {tmp_path / 'no' / 'x.rrd'}: folder {tmp_path / 'no'} does not exist"),
    ]:
        result = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True)
        assert (result.returncode, result.stdout, result.stderr) == (2, "", line + "\n")


def test_scenario_script_runs_standalone(tmp_path):
    script = scenarios_dir() / "pole_placement_slow.py"
    result = subprocess.run([sys.executable, str(script), "--json", str(tmp_path / "s.json")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "verdict: PASS" in result.stdout
    assert json.loads((tmp_path / "s.json").read_text())["expect_fail"] == ["cart_rise_time", "pendulum_settling_time"]


def test_a_set_value_wins_over_the_scenario_s_own_change_of_that_field(capsys):
    """limit_cycle adds 0.5 N of track friction; --set cart.coulomb_friction=0.3 runs (and predicts) with 0.3 N,
    while its "no dry friction" variant keeps none."""
    main(["run", "limit_cycle", "--set", "cart.coulomb_friction=0.3", "--duration", "12", "--json", "-"])
    rig, ideal, none = json.loads(capsys.readouterr().out)["findings"][:3]
    assert rig.startswith("rig: ") and "dry friction 0.3 N" in rig
    assert ideal.startswith("friction, ideal sensors: ") and "dry friction 0.3 N" in ideal
    assert none.startswith("quantisation, no dry friction: ") and "dry friction 0 N" in none


def test_limit_cycle_findings_follow_the_swings_measured(capsys):
    """With a tenth of the friction the quantised readings alone move the cart by most of the rig's swing, which the
    describing function then misses: the findings say so instead of crediting the friction."""
    main(["run", "limit_cycle", "--set", "cart.coulomb_friction=0.05", "--json", "-"])
    text = " ".join(json.loads(capsys.readouterr().out)["findings"])
    assert "The quantised readings make the cycle as much as the dry friction" in text
    assert "The dry friction makes the cycle" not in text and "close to the prediction" not in text
    assert "; the rig's cycle is still -59 % off the prediction in its swing and -29 % in its period." in text


DESK_RIG = """\
name = "desk rig (small)"
source = "a trial's rig"
gravity = 9.81
[cart]
mass = 0.25
viscous_friction = 0.3
travel = 0.45
[pendulum]
mass = 0.03
com_distance = 0.1
inertia = 0.0001
viscous_friction = 0.00002
[motor]
torque_constant = 0.02
back_emf_constant = 0.02
resistance = 4.0
inductance = 0.0
rotor_inertia = 1e-06
gear_ratio = 1.0
pinion_radius = 0.01
voltage_limit = 5.0
"""


def test_limit_cycle_is_not_called_close_to_its_prediction_when_only_its_swing_is(write_plant, capsys):
    """A light desk rig: the swing within 1 % of the describing function's, the period +162 % (a trial's rig; the
    finding said the cycle was close to the prediction)."""
    rig = write_plant(DESK_RIG)
    main(["run", "limit_cycle", "--plant", str(rig), "--json", "-"])
    text = " ".join(json.loads(capsys.readouterr().out)["findings"])
    assert "close to the prediction" not in text and "% in its period." in text
    assert "0.4 % of the rig's swing" in text  # not "0 %"


@pytest.mark.parametrize("args, what", [
    (["view", "quanser_ip01", "--duration", "1"], "view: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set); "
     "MuJoCo's viewer needs a screen: run the scenario with --rrd, or --serve for a web viewer"),
    (["run", "pole_placement", "--spawn"], "--spawn: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set); "
     "stream to a web viewer with --serve, or record with --rrd"),
])
def test_a_viewer_window_without_a_display_is_one_line(capsys, monkeypatch, args, what):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert refused(capsys, args) == f"invpend: error: {what}"


def test_disturbance_s_finding_says_when_a_tap_knocks_the_pendulum_over(capsys):
    assert main(["run", "disturbance", "--set", "pendulum.mass=0.02", "--set", "pendulum.com_distance=0.1",
                 "--set", "pendulum.inertia=0.0001", "--json", "-"]) == 1
    finding, scale = json.loads(capsys.readouterr().out)["findings"]
    assert scale.startswith("The taps and the push are seed 000's; on this rig a 1 N·m tap is 51×")
    assert finding.startswith("Not every disturbance is absorbed: after the t = 1 s +1 N·m tap of 10 ms the pendulum is not "
                              "back within 0.01 rad in 2 s; the run stopped at t = 1.05 s: pendulum fell")


def test_a_disturbance_after_a_shortened_runs_end_is_noted_not_failed(capsys):
    main(["run", "disturbance", "--duration", "2", "--json", "-"])
    out = json.loads(capsys.readouterr().out)
    back = {r["metric"]: r for r in out["metrics"] if "back within" in r["metric"]}
    assert back["t = 1 s +1 N·m tap of 10 ms: back within 0.01 rad after"]["pass"] is True
    for late in ("t = 4 s -1 N·m tap of 10 ms", "t = 7 s +1 N·m tap of 20 ms", "t = 10 s +10 N push of 50 ms"):
        row = back[f"{late}: back within 0.01 rad after"]
        assert (row["value"], row["limit"], row["pass"]) == ("nan", None, None)
    assert "the disturbances at t = 4, 7, 10 s come at or after the run's end (2 s): they never act" in out["notes"]
    [finding] = out["findings"]
    assert finding.startswith("The one tap or push that acts within the run is absorbed: the pendulum swings out at most ")


TINY_RIG = """\
name = "tiny desk toy"
source = "trial"
gravity = 9.81
[cart]
mass = 0.08
viscous_friction = 0.05
travel = 0.25
[pendulum]
mass = 0.01
com_distance = 0.06
viscous_friction = 0.0
[motor]
torque_constant = 0.004
back_emf_constant = 0.004
resistance = 5.0
inductance = 0.0
rotor_inertia = 1e-7
gear_ratio = 10.0
pinion_radius = 0.006
voltage_limit = 5.0
"""


def test_sampling_and_delay_s_findings_are_computed_for_the_rig_run(tmp_path, capsys):
    """A desk toy (10 g at 6 cm, a ±0.125 m track): it breaks at 50 Hz and with 20 ms of delay, and the findings say
    so for it, not quanser_ip01's sentences."""
    rig = tmp_path / "tiny.toml"
    rig.write_text(TINY_RIG, encoding="utf-8")
    main(["run", "sampling_and_delay", "--plant", str(rig), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    rates, delays = data["findings"][:2]
    assert "it breaks at 50 Hz" in rates and "12.5 Hz" not in rates
    assert delays.startswith("At 1 kHz, of the delays tried, it tolerates up to 5 ms; it breaks with 20 ms delay")
    margin = next(m["value"] for m in data["metrics"] if m["metric"] == "delay_margin_measured")
    periods = round(margin / 1e-3)  # the room is the bisected margin's, not the longest delay tried
    assert delays.endswith(f"Seed 000's 1 ms sampling period is within that margin, which is only {periods} periods.")


@pytest.mark.parametrize("args, message", [
    (["pole_placement", "--rrd", "a.rrd", "--json", "a.rrd"], "--json a.rrd: is also the file of --rrd a.rrd"),
    (["pole_placement", "--csv", "same.csv", "--plot", "x.png", "--json", "same.csv"],
     "--json same.csv: is also the file of --csv same.csv"),
    (["lqr_balance", "--csv", "a.csv", "--json", "a-5deg.csv"], "--json a-5deg.csv: is also the file of --csv a-5deg.csv"),
])
def test_two_outputs_naming_one_file_are_refused_before_the_run(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(["run", *args]) == 2
    assert capsys.readouterr().err == f"invpend: error: {message}; give each output its own file\n"
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("command", [["run", "pole_placement"],
                                     ["sweep", "pole_placement", "--vary", "pendulum.mass=±10%", "--samples", "2"]])
def test_an_output_naming_the_commands_own_input_is_refused_even_with_force(tmp_path, monkeypatch, capsys, command):
    monkeypatch.chdir(tmp_path)
    rig = tmp_path / "my.toml"
    rig.write_text(GOOD_PLANT)
    assert main([*command, "--plant", "my.toml", "--json", "./my.toml", "--force"]) == 2
    assert capsys.readouterr().err == ("invpend: error: --json ./my.toml: is the plant file (--plant my.toml); "
                                       "give the output its own file\n")
    assert rig.read_text() == GOOD_PLANT and sorted(p.name for p in tmp_path.iterdir()) == ["my.toml"]


def test_plot_and_csv_are_written_with_json_on_standard_output(tmp_path, capsys):
    """`--json -` keeps standard output for the JSON, and still writes the figure and the trace it lists."""
    plot, table = tmp_path / "p.png", tmp_path / "p.csv"
    assert main(["run", "pole_placement", "--plot", str(plot), "--csv", str(table), "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["files"] == [str(plot), str(table)]
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and table.read_text().splitlines()[1].startswith("t [s],x [m]")


def test_a_slow_winding_the_designs_neglect_is_noted(write_plant, capsys):
    """L/R = 80 ms on a rig whose mechanics are ~0.2 s: the four-state designs are a poor model, and the run
    says so under the plant line; ifam_lqr's 4.9 ms winding is not noted."""
    path = write_plant(GOOD_PLANT.replace("inductance = 0.0", "inductance = 0.2"))
    main(["run", "lqr_balance", "--plant", str(path), "--duration", "1"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].startswith("  note: the designs neglect the winding's L/R = 80 ms, ")
    main(["run", "lqr_balance", "--duration", "1"])
    assert "note: the designs neglect" not in capsys.readouterr().out


def test_an_informative_rows_pass_is_null_in_json(capsys):
    """The terminal says "info" for a row without a limit; its JSON says it is judged by nothing (null)."""
    main(["run", "pole_placement", "--json", "-"])
    rows = {m["metric"]: m for m in json.loads(capsys.readouterr().out)["metrics"]}
    assert rows["u_peak_commanded"]["limit"] is None and rows["u_peak_commanded"]["pass"] is None
    assert rows["cart_rise_time"]["pass"] is True


def test_a_torque_constant_apart_from_the_back_emf_one_is_noted(capsys):
    """`run --set motor.torque_constant=...` makes Kt ≠ Ke, which MuJoCo's one-constant dcmotor cannot be: noted."""
    main(["run", "lqr_balance", "--set", "motor.torque_constant=0.02", "--duration", "1"])
    line = capsys.readouterr().out.splitlines()[2]
    assert line.startswith("  note: MuJoCo's dcmotor uses one constant K = √(Kt·Ke) = 0.01113 for torque and back-EMF")


def test_spec_bounds_the_rig_cannot_break_are_noted(write_plant, capsys):
    """pole_placement's spec is seed 000's: on a ±0.3 m track with a 3 V drive its |x| ≤ 0.45 m and |u| ≤ 3.5 V
    always pass, and its 0.30 m step sits on the end stop; the run says so (text and JSON); on the seed's own rig
    it says nothing."""
    path = write_plant(GOOD_PLANT.replace("travel = 0.8", "travel = 0.6").replace("voltage_limit = 6.0",
                                                                                 "voltage_limit = 3.0"))
    main(["run", "pole_placement", "--plant", str(path), "--duration", "1", "--json", "-"])
    assert json.loads(capsys.readouterr().out)["notes"] == [
        "x_peak ≤ 0.45 m is not reached on this rig's ±0.3 m track: the end stop decides instead",
        "u_peak_applied ≤ 3.5 V always holds here: the clamp keeps the input within ±3 V",
        "the reference reaches 0.3 m, at or beyond this rig's end stops at ±0.3 m: the cart cannot follow it there"]
    main(["run", "pole_placement", "--duration", "1", "--json", "-"])
    assert json.loads(capsys.readouterr().out)["notes"] == []


USER_SCENARIO = '''
from invpend.metrics import Spec
from invpend.recipes import LQR
from invpend.scenario import Scenario

SCENARIO = Scenario(name="my_balance", summary="my LQR from 3 degrees", plant="quanser_ip01", duration=2.0,
                    x0=(0.0, 0.05, 0.0, 0.0), controller=LQR(r=0.1), spec=Spec(final_theta=0.01))
'''


def test_a_users_own_scenario_script_runs_and_sweeps_by_its_path(tmp_path, monkeypatch, capsys):
    """A script outside scenarios/: `invpend run PATH.py` and `invpend sweep PATH.py` (batched, and on the
    process pool, whose workers load it by its absolute path) give the same rows."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_balance.py").write_text(USER_SCENARIO)
    assert main(["run", "my_balance.py"]) == 0
    assert capsys.readouterr().out.startswith("my_balance: my LQR from 3 degrees")
    rows = []
    for extra in ([], ["--no-batch", "--workers", "1"]):
        out = tmp_path / f"s{len(rows)}"
        assert main(["sweep", "my_balance.py", "--vary", "pendulum.mass=±10%", "--samples", "3", "--out", str(out),
                     *extra]) == 0
        rows.append((out / "results.csv").read_text())
    assert rows[0] == rows[1] and "my_balance on Quanser IP01" in (tmp_path / "s0" / "summary.txt").read_text()
    assert main(["run", "missing.py"]) == 2 and "missing.py: no such scenario script" in capsys.readouterr().err


def test_a_seed_that_changes_nothing_says_so(capsys):
    """pole_placement runs on ideal sensors with no campaign: --seed is accepted, with one warning line; observer's
    noisy sensors take it silently."""
    with pytest.warns(UserWarning, match=r"^--seed 5: pole_placement draws nothing at random \(ideal sensors, no "
                                         r"campaign\): the seed changes no run$"):
        main(["run", "pole_placement", "--seed", "5", "--duration", "1"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        main(["run", "observer", "--seed", "5", "--duration", "1"])


def test_an_input_delay_as_long_as_the_run_is_noted():
    from invpend.recipes import Hold
    from invpend.reports import result_notes
    from invpend.runner import run_scenario
    from invpend.scenario import Scenario

    sc = Scenario(name="late", summary="a delay as long as the run", plant="quanser_ip01", duration=0.2,
                  controller=Hold(), delay=0.2)
    notes = result_notes(run_scenario(scenario=sc))
    assert "the input delay of 0.2 s is as long as the run (0.2 s): the plant never receives a command" in notes


def test_an_expected_failure_that_is_n_a_reproduces_nothing(capsys):
    """A row a scenario exists to show failing, n/a on this run (no step to rise to): the verdict fails."""
    from invpend.metrics import Spec
    from invpend.recipes import LQR
    from invpend.reports import print_result
    from invpend.runner import run_scenario
    from invpend.scenario import Scenario

    sc = Scenario(name="vacuous", summary="an expected failure with nothing to fail", plant="quanser_ip01",
                  duration=1.0, controller=LQR(), spec=Spec(cart_rise_time=1.0), expect_fail=("cart_rise_time",))
    result = run_scenario(scenario=sc)
    assert not result.passed
    print_result(result)
    assert "FAIL (n/a: not a reproduction)" in capsys.readouterr().out


def test_an_uncertain_range_that_leaves_out_the_rigs_own_value_is_noted():
    from invpend import load_plant
    from invpend.recipes import LQR
    from invpend.reports import result_notes
    from invpend.runner import run_scenario
    from invpend.scenario import Scenario

    sc = Scenario(name="ranged", summary="reads the uncertainty", plant="quanser_ip01", duration=0.2,
                  controller=LQR(), uses_uncertainty=True)
    heavier = load_plant("quanser_ip01").with_values({"pendulum.mass": 0.3})  # its range is 0.2..0.24 kg, absolute
    notes = result_notes(run_scenario(scenario=sc, plant=heavier))
    assert "the nominal pendulum.mass = 0.3 kg lies outside its uncertain range 0.2..0.24 kg: the set leaves out the " \
           "rig's own value (a relative range, 0.9x..1.1x, follows --set)" in notes
    assert not [n for n in result_notes(run_scenario(scenario=sc)) if "outside its uncertain range" in n]


@pytest.mark.parametrize("text, message", [
    ("this is not python(\n", "line 1: SyntaxError: '(' was never closed"),
    ("import no_such_module_here\n", "line 1: ModuleNotFoundError: No module named 'no_such_module_here'"),
    ("x = 1\nraise RuntimeError('boom')\n", "line 2: RuntimeError: boom"),
    ("import sys\nsys.exit(3)\n", "line 2: SystemExit: 3"),
    ("x = 1\n", "defines no SCENARIO"),
    ("SCENARIO = 42\n", "SCENARIO is of type int; it must be an invpend.scenario.Scenario"),
])
@pytest.mark.parametrize("command", [["run"], ["sweep", "--vary", "pendulum.mass=±1%"]])
def test_a_scenario_script_that_cannot_be_loaded_is_one_line(tmp_path, capsys, text, message, command):
    script = tmp_path / "mine.py"
    script.write_text(text)
    assert main([command[0], str(script), *command[1:]]) == 2
    assert capsys.readouterr().err == f"invpend: error: {script}: {message}\n"


def test_a_tracking_run_too_short_for_any_stretch_fails_instead_of_passing_unjudged(capsys):
    assert main(["run", "tracking_integral", "--duration", "1", "--json", "-"]) == 1
    out = json.loads(capsys.readouterr().out)
    row = next(m for m in out["metrics"] if m["metric"] == "stretches of the reference long enough to judge")
    assert (row["value"], row["limit"], row["pass"]) == (0.0, 1.0, False)
    assert out["notes"] == ["the disturbances at t = 21.5 s come at or after the run's end (1 s): they never act"]
    assert out["findings"] == ["The tracking with integral action is not judged: the run is too short."]


def test_a_librarys_warning_over_several_lines_is_printed_on_one():
    """python-control's "Convergence was not reached ..." came over two lines."""
    from invpend.cli import _one_line_warning

    assert _one_line_warning("Convergence was not reached\n  after maxiter iterations.", UserWarning) == \
        "invpend: warning: Convergence was not reached after maxiter iterations.\n"


def test_json_documents_hold_no_infinity_or_nan_tokens(capsys):
    """An undetermined field's interval (inf) went out as `Infinity`, which JSON readers other than Python's refuse."""
    import math

    from invpend.cli import _write_json

    _write_json("-", "identify plant", {"fields": {"cart.mass": {"ci95": [0.1, math.inf], "value": math.nan}}})
    text = capsys.readouterr().out
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text)["fields"]["cart.mass"] == {"ci95": [0.1, "inf"], "value": "nan"}


def test_model_mismatch_names_the_reference_beyond_the_track_and_a_gear_ratio_of_1(write_plant, capsys):
    """The trial's desk rig: its runs hit the end stop because the 0.3 m step lies beyond its ±0.225 m track, not the
    clamp they never reached (the findings blamed it); with Kg = 1 the back-EMF mistake changes nothing."""
    main(["run", "model_mismatch", "--plant", str(write_plant(DESK_RIG)), "--json", "-"])
    findings = json.loads(capsys.readouterr().out)["findings"]
    pivot = next(f for f in findings if f.startswith("Inertia about the pivot"))
    assert pivot.endswith("the step's reference lies at or beyond this rig's ±0.225 m end stops (see the note).")
    assert any(f.startswith("Back-EMF with Kg (Kg = 1 on this rig: Kg and Kg² are one, so the back-EMF mistake is no "
                            "mistake here)") for f in findings)
    assert not any("take it over the edge" in f for f in findings)


BIG_RIG = """\
name = "big rig (long heavy pendulum)"
source = "a trial's rig"
gravity = 9.81
[cart]
mass = 2.5
viscous_friction = 2.0
travel = 1.8
[pendulum]
mass = 1.2
com_distance = 0.6
inertia = 0.144
viscous_friction = 0.002
[motor]
torque_constant = 0.05
back_emf_constant = 0.05
resistance = 1.5
inductance = 0.0
rotor_inertia = 5e-05
gear_ratio = 3.0
pinion_radius = 0.02
voltage_limit = 24.0
"""


def test_sampling_and_delay_does_not_credit_a_slower_rate_that_ends_in_the_band_by_chance(write_plant, capsys):
    """The big rig at 8 Hz swings as far over its last 3 s as at 12.5 Hz, where it breaks; its last 0.5 s's mean fell
    inside the band: the finding said "balances again at 8 Hz: the limit is not a single rate"."""
    main(["run", "sampling_and_delay", "--plant", str(write_plant(BIG_RIG)), "--json", "-"])
    first = json.loads(capsys.readouterr().out)["findings"][0]
    assert first.startswith("The continuous design balances at 1000 Hz, 200 Hz, 50 Hz, 20 Hz; it breaks at 12.5 Hz")
    assert "8 Hz ends within the band only by where the last 0.5 s falls: over the last 3 s it swings as far" in first
    assert "not a single rate" not in first


def test_a_scripts_plant_file_is_found_beside_the_script_wherever_it_is_run_from(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "rig.toml").write_text(GOOD_PLANT)
    (folder / "mine.py").write_text(STATIC_SCRIPT.replace('plant="quanser_ip01"', 'plant="rig.toml"'))
    monkeypatch.chdir(tmp_path)  # not the script's folder
    assert main(["run", "mine/mine.py", "--json", "-"]) in (0, 1)
    assert json.loads(capsys.readouterr().out)["plant_file"] == str(folder / "rig.toml")


def test_a_scenario_given_designed_pieces_or_sensors_of_numbers_is_refused_in_one_line(tmp_path, capsys):
    from invpend import InvpendError
    from invpend.sensors import Sensors

    with pytest.raises(InvpendError, match=r"^Sensors\(position=\.\.\.\): got float 0\.0001; give a Channel"):
        Sensors(position=1e-4, angle=1e-3)
    script = tmp_path / "designed.py"
    script.write_text(STATIC_SCRIPT.replace("from invpend.recipes import Hold", "from invpend import load_plant\n"
                                            "from invpend.recipes import LQR")
                      .replace("controller=Hold()", 'controller=LQR()(load_plant("quanser_ip01"), 1e-3, 6.0)'))
    assert main(["run", str(script)]) == 2
    assert capsys.readouterr().err == ("invpend: error: scenario static: controller= is a designed StateFeedbackControl; "
                                       "give its recipe, which designs it for each run's plant (plant, dt, limit) "
                                       "(e.g. LQR(...))\n")


@pytest.mark.parametrize("rig, sentence", [
    ("desk", "The taps and the push are seed 000's; on this rig a 1 N·m tap is 34× this pendulum's "
             "own gravity torque m·g·l = 0.0294 N·m; the 10 N push is 5.7× the largest force this drive holds at the run's ±3.5 V clamp (1.75 N)."),
    ("big", "The taps and the push are seed 000's; on this rig no tap took the pendulum out of the "
            "0.01 rad band (at most 0.00884 rad), so the recovery times judge nothing."),
])
def test_disturbance_says_when_its_taps_are_out_of_scale_for_the_rig(write_plant, capsys, rig, sentence):
    main(["run", "disturbance", "--plant", str(write_plant({"desk": DESK_RIG, "big": BIG_RIG}[rig])), "--json", "-"])
    assert json.loads(capsys.readouterr().out)["findings"][-1] == sentence


def test_mpc_step_says_on_what_a_judged_variant_misses_its_spec(write_plant, capsys):
    assert main(["run", "mpc_step", "--plant", str(write_plant(BIG_RIG)), "--json", "-"]) == 1
    findings = json.loads(capsys.readouterr().out)["findings"]
    assert "On seed 000's 0.30 m step, full state misses the spec: cart_rise_time 1.057 s, ≤ 1 s." in findings


def _delay_margins(capsys, *sets):
    main(["run", "sampling_and_delay", *(a for s in sets for a in ("--set", s)), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    return data, {m["metric"]: m for m in data["metrics"] if "margin" in m["metric"]}


def test_the_delay_margin_is_bisected_by_its_own_test_and_predicted_with_the_winding(capsys):
    """A 40 ms winding (L/R): the prediction on the five-state model meets the bisection (it was the four-state
    model's 82.9 ms against 28 ms measured, a FAIL). Dry friction: the bisection's ends are checked with the
    bisection's own test (it said 0 ms, its bracket taken from the stricter end-of-run test, while 20 ms stayed
    small), the gap is shown, not checked, and the findings say that the undelayed run fails already."""
    _, margins = _delay_margins(capsys, "motor.inductance=0.104")
    assert margins["delay_margin_measured"]["value"] == pytest.approx(0.028)
    assert margins["delay margin, |measured − predicted|"]["pass"] is True
    data, margins = _delay_margins(capsys, "cart.coulomb_friction=1.5", "cart.viscous_friction=6",
                                   "pendulum.coulomb_friction=0.002")
    assert 0.02 < margins["delay_margin_measured"]["value"] < 0.08
    assert margins["delay margin, |measured − predicted|"]["pass"] is None
    rates, delays, bisected = data["findings"]
    assert rates.startswith("The continuous design holds at none of the rates tried, 1 kHz included")
    assert "the undelayed 1 kHz run does not hold either" in delays
    assert "the rig has dry friction (1.5 N on the cart and 0.002 N·m at the pivot)" in bisected


def test_kalman_balance_says_further_when_the_filter_is_worse_and_names_a_stopped_run(capsys):
    """1.5 N of dry friction on the cart: the Kalman run hits the end stop and its errors are above the
    derivative's; the finding said "0.2× closer" (the inverse of a ratio above 1)."""
    main(["run", "kalman_balance", "--set", "cart.coulomb_friction=1.5", "--set", "cart.viscous_friction=6",
          "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    ratio = next(m["value"] for m in data["metrics"] if m["metric"] == "RMS dx/dt error, Kalman / derivative")
    assert ratio > 1 and f"cart velocity estimate is {ratio:.1f}× further from the truth" in data["findings"][0]
    assert data["findings"][1].startswith("The RMS errors cover different stretches: the Kalman run stopped at t = ")


def _limit_cycle(capsys, *sets):
    code = main(["run", "limit_cycle", *(a for s in sets for a in ("--set", s)), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    return code, data["findings"], {m["metric"]: m for m in data["metrics"]}


def test_limit_cycle_shows_not_checks_the_prediction_of_a_clamped_loop_and_names_a_stopped_run(capsys):
    """A 0.5 kg pendulum at 0.5 m: the rig run sits at the 3.5 V clamp a fifth of the time, where the describing
    function (of the unclamped loop) does not apply: its gaps are informative, with the reason (it was a FAIL on
    a 64 % gap). A 0.3 m track: the runs hit the end stop, and the findings say so (they said "no cycle of the
    cart after 10 s" of a run that stopped at 0.8 s)."""
    code, findings, rows = _limit_cycle(capsys, "pendulum.mass=0.5", "pendulum.com_distance=0.5",
                                        "pendulum.inertia=0.041667", "cart.mass=1", "cart.travel=1.5")
    assert code == 0 and rows["rig: amplitude: |measured / predicted − 1|"]["pass"] is None
    assert any(f.startswith("The describing function is of the unclamped loop; the rig run sits at its ±3.5 V "
                            "clamp ") for f in findings)
    code, findings, _ = _limit_cycle(capsys, "cart.travel=0.3", "cart.mass=0.08", "pendulum.com_distance=0.075",
                                     "pendulum.mass=0.01", "pendulum.inertia=0.00002")
    assert code == 1 and findings[0].startswith("rig: the run stopped at t = ")
    assert "so no cycle is measured" in findings[0] and not any("after 10 s" in f for f in findings)
    assert not any(f.startswith("The describing function is of the unclamped loop") for f in findings)


def test_model_mismatch_blames_only_an_unstable_mistake_and_a_clamp_that_acted(capsys):
    """A 40 ms winding: "inertia about the pivot" fails at the clamp with a stable linear loop, so only the
    back-EMF mistake explains an instability (both were named). A desk toy whose correct design fails without
    ever reaching the clamp: its clamp is not cited."""
    main(["run", "model_mismatch", "--set", "motor.inductance=0.104", "--json", "-"])
    findings = json.loads(capsys.readouterr().out)["findings"]
    assert findings[-1] == "Alone, only “back-EMF with Kg” explains the instability seed 000 met with its observer."
    main(["run", "model_mismatch", "--set", "cart.travel=0.3", "--set", "cart.mass=0.08", "--set",
          "pendulum.com_distance=0.075", "--set", "pendulum.mass=0.01", "--set", "pendulum.inertia=0.00002",
          "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    peak = next(m["value"] for m in data["metrics"] if m["metric"] == "correct model: u_peak_commanded")
    first = data["findings"][0]
    assert peak < 3.5 and first.startswith("The correct model's design fails too on this rig")
    assert "clamp" not in first


def test_open_loop_step_on_a_stiff_drive_takes_the_implicit_integrator_and_never_a_traceback(capsys):
    """A strong back-EMF (Kt = Ke = 0.1, R = 0.01 Ω) took 26 s in an explicit integrator; a far stiffer one
    (Kt = Ke = 100, R = 0.1 mΩ, each within the plant file's ranges) ran for minutes and then raised from scipy.
    Both now take the stiffness rule of `validate`, and a model solve_ivp cannot integrate is said not compared."""
    for sets in (("motor.resistance=0.01", "motor.rotor_inertia=0", "motor.torque_constant=0.1",
                  "motor.back_emf_constant=0.1"),
                 ("motor.resistance=0.0001", "motor.torque_constant=100", "motor.back_emf_constant=100")):
        code = main(["run", "open_loop_step", *(a for s in sets for a in ("--set", s)), "--json", "-"])
        data = json.loads(capsys.readouterr().out)
        assert code == 0, data["findings"]
        assert data["findings"][1].startswith("The nonlinear model stays within ")


def test_open_loop_step_is_judged_at_the_horizontal_when_the_end_stop_ends_the_run_first(tmp_path, capsys):
    """A desk toy whose cart reaches the end stop at 0.46 s, after its pendulum reached the horizontal at 0.27 s:
    the directions are read there and the models compared over the run (every row was n/a and FAIL)."""
    rig = tmp_path / "tiny.toml"
    rig.write_text(TINY_RIG, encoding="utf-8")
    sets = ("cart.travel=0.3", "motor.torque_constant=0.003", "motor.back_emf_constant=0.003", "motor.resistance=4",
            "motor.rotor_inertia=5e-8", "motor.gear_ratio=4", "motor.pinion_radius=0.005", "pendulum.com_distance=0.075")
    main(["run", "open_loop_step", "--plant", str(rig), *(a for s in sets for a in ("--set", s)), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    rows = {m["metric"]: m for m in data["metrics"]}
    assert rows["completed"]["pass"] is False  # the 0.5 s run did not complete: still a FAIL, for that alone
    assert [m["metric"] for m in data["metrics"] if m["pass"] is False] == ["completed"]
    assert data["findings"][0].startswith("By 0.271 s, when the pendulum reaches the horizontal, the pendulum has "
                                          "fallen to the left")
    assert " over the 0.463 s it ran (hit the end stop" in data["findings"][1]
    main(["run", "open_loop_step", "--plant", str(rig), *(a for s in sets for a in ("--set", s)), "--duration", "0.35",
          "--json", "-"])  # shortened, not stopped: no reason to give (it said "(None)")
    assert " over the 0.35 s it ran; the linear one" in json.loads(capsys.readouterr().out)["findings"][1]


def test_disturbance_blames_dry_friction_not_a_clamp_that_did_not_act_after_the_missed_tap(capsys):
    """1.5 N of dry friction on the cart: the first tap's recovery misses with the input never at its clamp in
    the 2 s after it; the finding blamed the clamp (held 0.36 s, but after another tap)."""
    main(["run", "disturbance", "--set", "cart.coulomb_friction=1.5", "--set", "cart.viscous_friction=6",
          "--json", "-"])
    first = json.loads(capsys.readouterr().out)["findings"][0]
    assert first.startswith("Not every disturbance is absorbed: after the t = 1 s +1 N·m tap of 10 ms")
    assert "the rig's dry friction (1.5 N on the cart), which the linear design leaves out" in first
    assert "the clamp, not the gains" not in first


def test_robust_filtering_names_the_velocity_it_costs_on_and_says_when_few_runs_balanced(capsys):
    """1.5 N of dry friction on the cart: about one plant in ten balances with either filter, and the robust
    filter is better on dx/dt, worse on dθ/dt; the finding said it "costs on average" as if on both, and compared
    the errors without saying how few runs balanced."""
    main(["run", "robust_filtering", "--set", "cart.coulomb_friction=1.5", "--set", "cart.viscous_friction=6",
          "--set", "pendulum.coulomb_friction=0.002", "--json", "-"])
    findings = json.loads(capsys.readouterr().out)["findings"]
    assert any(f.startswith("Few of the runs balanced (") for f in findings)
    why = next(f for f in findings if f.startswith("Why: "))
    assert "costs on average (dθ/dt " in why and "dx/dt" not in why


DUCK_SCRIPT = '''
from invpend.scenario import Scenario


class Mine:  # step and reset as the protocol says, but not a Controller: no describe(), mode_switches()
    def __call__(self, plant, dt, limit):
        return self

    def step(self, t, x, r):
        return 0.0

    def reset(self):
        pass


SCENARIO = Scenario(name="mine", summary="a duck", plant="quanser_ip01", duration=1.0, controller=Mine())
'''


def test_a_duck_controller_is_refused_in_one_line_before_its_recording_is_made(tmp_path, capsys):
    """It raised AttributeError ('Mine' object has no attribute 'describe') as a traceback, exit 1."""
    script = tmp_path / "mine.py"
    script.write_text(DUCK_SCRIPT)
    assert main(["run", str(script), "--rrd", str(tmp_path / "mr.rrd")]) == 2
    assert capsys.readouterr().err == ("invpend: error: controller: got Mine, not a controller: subclass "
                                       "invpend.interfaces.Controller (step, reset, describe, mode_switches)\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.py"]


def test_a_rig_with_noticeable_dry_friction_is_noted_as_the_designs_leave_it_out(capsys):
    """0.0008 N·m at the motor shaft, 0.47 N at the cart: pole_placement misses its steady-state error with no
    word of why."""
    main(["run", "pole_placement", "--set", "motor.coulomb_friction=0.0008", "--json", "-"])
    notes = json.loads(capsys.readouterr().out)["notes"]
    assert any(n.startswith("the designs leave out the rig's dry friction, 0.466 N on the cart (5 % of the drive's "
                            "largest force, 10.3 N)") for n in notes), notes
    main(["run", "pole_placement", "--json", "-"])
    assert not json.loads(capsys.readouterr().out)["notes"]


def test_tracking_integral_says_nothing_of_a_push_that_comes_after_the_run(capsys):
    """A drive of 3.2 N against the 4 N push at 21.5 s, run for 20 s: the push never acts (the note says so), and
    the finding that no controller can hold it was printed all the same."""
    main(["run", "tracking_integral", "--set", "force.command_limit=0.4", "--duration", "20", "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert any("come at or after the run's end (20 s)" in n for n in data["notes"])
    assert not any("push from" in f or "after the push" in f for f in data["findings"]), data["findings"]
    assert "meets no push in this run" in data["findings"][0]
