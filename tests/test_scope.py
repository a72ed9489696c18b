"""Scope figures and CSV traces: a run to look at without Rerun."""

import json
from dataclasses import replace
from importlib.metadata import version

import numpy as np
import pytest

from invpend.catalogue import load_scenario
from invpend.cli import main
from invpend.runner import run_scenario
from invpend.scope import read_csv, read_scope_data, scope_figure


@pytest.fixture(scope="module")
def pole_placement():
    return run_scenario(scenario=replace(load_scenario("pole_placement"), duration=2.0))


def test_the_figure_has_units_on_every_axis_and_the_verdict_in_its_title(pole_placement):
    run = pole_placement.runs[0]
    fig = run.trace.plot(title="pole_placement", verdict="FAIL")
    x, th, u = fig.axes
    assert (x.get_ylabel(), th.get_ylabel(), u.get_ylabel(), u.get_xlabel()) == (
        "cart x [m]", "pendulum θ [rad]", "input u [V]", "time t [s]")
    assert fig._suptitle.get_text() == "pole_placement — FAIL\nQuanser IP01, long pendulum (seed 000)"
    drawn = {line.get_label(): line for line in x.get_lines()}
    np.testing.assert_array_equal(drawn["x"].get_ydata(), run.trace.state[:, 0])
    np.testing.assert_array_equal(drawn["reference"].get_ydata(), run.trace.reference)
    limits = [line.get_ydata()[0] for line in u.get_lines() if line.get_linestyle() == "--"]
    assert sorted(limits) == [-3.5, 3.5]  # seed 000's clamp


def test_run_plot_and_csv_write_one_file_per_variant_and_say_so(tmp_path, capsys):
    assert main(["run", "kalman_balance", "--duration", "1", "--plot", str(tmp_path / "kb.png"),
                 "--csv", str(tmp_path / "kb.csv")]) == 0
    out = capsys.readouterr().out
    names = ["kb-Kalman.png", "kb-derivative.png", "kb-Kalman.csv", "kb-derivative.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
    assert all(f"wrote {tmp_path / name}" in out for name in names)
    assert (tmp_path / "kb-Kalman.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["run", "pole_placement", "--plot", str(tmp_path / "x.gif")]) == 2
    assert "--plot" in capsys.readouterr().err


def test_csv_round_trips_the_trace(pole_placement, tmp_path):
    trace = pole_placement.runs[0].trace
    back = read_csv(trace.to_csv(tmp_path / "pp.csv"))
    first, header = open(tmp_path / "pp.csv", encoding="utf-8").read().splitlines()[:2]
    assert first == f"# invpend trace; physics step {trace.timestep!r} s"
    assert header.startswith("t [s],x [m],theta [rad],x_dot [m/s]")
    for name, column in (("t", trace.t), ("x", trace.state[:, 0]), ("theta_dot", trace.state[:, 3]),
                         ("x_measured", trace.measured[:, 0]), ("u_applied", trace.u_applied),
                         ("x_dot_estimate", trace.estimate[:, 2])):
        np.testing.assert_allclose(back[name], column, rtol=1e-12, atol=0)


def test_the_csv_carries_the_estimators_state_beside_the_true_one(tmp_path):
    """With an observer the _estimate columns are the observer's (they start from its zero initial estimate),
    not the true state's."""
    from invpend import load_plant, sim
    from invpend.recipes import LQR, Observer

    plant = load_plant("quanser_ip01")
    trace = sim.run(plant, LQR()(plant, 1e-3, plant.input_limit), x0=[0, 0.05, 0, 0], duration=0.5,
                    estimator=Observer((-20, -21, -22, -23))(plant, 1e-3))
    back = read_csv(trace.to_csv(tmp_path / "obs.csv"))
    assert back["theta_estimate"][0] == trace.estimate[0, 1] != trace.state[0, 1]
    np.testing.assert_array_equal(back["theta_dot_estimate"], trace.estimate[:, 3])


def test_the_linear_prediction_follows_a_run_that_stays_linear(pole_placement):
    """pole_placement's step: the linear closed loop of its design, from the same start, within 2 mm of MuJoCo
    (the clamp acts for 5 ms)."""
    from invpend.recipes import design_model
    from invpend.scope import linear_prediction

    run = pole_placement.runs[0]
    A, B = design_model(pole_placement.plant)
    t, states = linear_prediction(run.trace, A, B, run.controller.gain.K)
    assert np.abs(states[:, 0] - run.trace.state[:, 0]).max() < 2e-3


def test_version_is_the_package_metadata(capsys):
    import invpend

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"invpend {version('invpend')}"
    assert invpend.__version__ == version("invpend")


def test_variant_files_are_named_by_a_slug_of_the_label():
    from invpend.cli import slug

    assert [slug(s) for s in ("10°", "friction, ideal sensors", "robust Kalman", "Kalman", "°")] == [
        "10deg", "friction-ideal-sensors", "robust-Kalman", "Kalman", "deg"]


def test_run_takes_set_as_validate_does(capsys):
    """--set changes the plant the run uses; a bad field or value is one line, exit 2."""
    assert main(["run", "pole_placement", "--duration", "1", "--set", "pendulum.mass=0.25", "--json", "-"]) == 1
    import json

    heavy = json.loads(capsys.readouterr().out)
    assert main(["run", "pole_placement", "--duration", "1", "--json", "-"]) == 1  # 1 s: not settled yet
    assert heavy["metrics"] != json.loads(capsys.readouterr().out)["metrics"]
    assert main(["run", "pole_placement", "--set", "pendulum.colour=1"]) == 2
    assert capsys.readouterr().err.strip().endswith("no field 'pendulum.colour' to change")


def test_plot_of_a_recording_draws_what_run_plot_draws(tmp_path, capsys):
    """`invpend plot RUN.rrd` reads the series back by name: the same lines, the same title and verdict."""
    assert main(["run", "pole_placement", "--duration", "2", "--rrd", str(tmp_path / "pp.rrd")]) == 1
    assert main(["plot", str(tmp_path / "pp.rrd"), "--out", str(tmp_path / "pp.svg")]) == 0
    assert f"wrote {tmp_path / 'pp.svg'}" in capsys.readouterr().out
    from invpend.scope import read_scope_data, scope_figure

    data, title, verdict = read_scope_data(tmp_path / "pp.rrd")
    trace = run_scenario(scenario=replace(load_scenario("pole_placement"), duration=2.0)).runs[0].trace
    from_file, from_run = scope_figure(data, title=title, verdict=verdict), trace.plot(title="pole_placement",
                                                                                        verdict="FAIL")
    assert from_file._suptitle.get_text() == from_run._suptitle.get_text() == \
        "pole_placement — FAIL\nQuanser IP01, long pendulum (seed 000)"
    for a, b in zip(from_file.axes, from_run.axes):
        assert a.get_ylabel() == b.get_ylabel()
        for la, lb in zip(a.get_lines(), b.get_lines()):
            assert la.get_label() == lb.get_label()
            np.testing.assert_allclose(la.get_ydata(), lb.get_ydata(), rtol=0, atol=1e-12)
    assert main(["plot", str(tmp_path / "pp.svg"), "--out", str(tmp_path / "x.png")]) == 2
    assert capsys.readouterr().err.startswith(f"invpend: error: {tmp_path / 'pp.svg'}: not a Rerun recording (")


def _document(capsys, command):
    """The --json document on standard output, checked for the shape every command shares."""
    import json

    def strict(constant):  # NaN, Infinity: Python's, not JSON's (other readers refuse them)
        raise AssertionError(f"{command}: {constant} in the JSON")

    data = json.loads(capsys.readouterr().out, parse_constant=strict)
    assert data["command"] == command and data["version"] == version("invpend")
    assert data["verdict"] in ("pass", "fail", None) and isinstance(data["files"], list)
    return data


def test_json_of_every_command_parses_has_one_shape_and_carries_numbers(tmp_path, capsys):
    """--json [PATH] on every command: to stdout with no PATH or '-', to a file (its path printed) with one;
    one top-level shape (command, version, verdict, files); gains, poles and metrics as numbers."""
    import json

    assert main(["validate", "quanser_ip01", "--json", str(tmp_path / "v.json")]) == 0
    assert f"wrote {tmp_path / 'v.json'}" in capsys.readouterr().out
    report = json.loads((tmp_path / "v.json").read_text())
    assert report["command"] == "validate" and report["verdict"] == "pass"
    assert isinstance(report["max_rel_error"], float) and isinstance(report["A_analytic"][2][1], float)
    assert main(["identify", "motor", "examples/seed001_quadro1.csv", "--json"]) == 0
    motor = _document(capsys, "identify motor")
    assert isinstance(motor["back_emf_constant"]["value"], float) and motor["toml"].startswith("[motor]")
    assert motor["verdict"] == "pass"
    out = tmp_path / "fitted.toml"
    assert main(["identify", "plant", "examples/rig_trajectory.csv", "--plant", "quanser_ip01", "--fit",
                 "cart.viscous_friction=1.0", "--out", str(out), "--force", "--json", "-"]) == 0  # one field: no fit
    fit = _document(capsys, "identify plant")
    assert fit["files"] == [str(out)] and isinstance(fit["fields"]["cart.viscous_friction"]["value"], float)
    rrd = tmp_path / "ti.rrd"
    assert main(["run", "tracking_integral", "--duration", "1", "--rrd", str(rrd), "--json"]) == 1  # too short to judge
    run = _document(capsys, "run")
    assert run["verdict"] == "fail" and run["files"] == [str(tmp_path / "ti-integral.rrd"),
                                                         str(tmp_path / "ti-no-integral.rrd")]
    gains = run["runs"][0]["controller"]
    assert len(gains["K"]) == 4 and all(isinstance(k, float) for k in gains["K"]) and len(gains["ki"]) == 1
    assert all(len(z) == 2 and isinstance(z[0], float) for z in gains["poles"])
    assert all(isinstance(m["value"], (float, int, str)) and "unit" in m for m in run["metrics"])
    assert main(["plot", run["files"][0], "--out", str(tmp_path / "ti.png"), "--json"]) == 0
    plotted = _document(capsys, "plot")
    assert plotted["files"] == [str(tmp_path / "ti.png")] and plotted["verdict"] is None  # plot judges nothing
    assert plotted["recorded_verdict"] == run["verdict"].upper()  # the run's, as the figure's title says
    assert main(["sweep", "pole_placement", "--grid", "pendulum.mass=0.04..0.3:3", "--duration", "3",
                 "--out", str(tmp_path / "sw"), "--json", "-"]) == 1
    sweep = _document(capsys, "sweep")
    assert sweep["verdict"] == "fail" and str(tmp_path / "sw" / "results.csv") in sweep["files"]
    assert sweep["samples"] == 3 and isinstance(sweep["rate"], float)
    assert sweep["influence"][0]["field"] == "pendulum.mass" and sweep["influence"][0]["pass_rates"][0] == 0.0
    assert main(["list", "--json"]) == 0
    assert "pole_placement" in {sc["name"] for sc in _document(capsys, "list")["scenarios"]}
    assert main(["plants", "--json"]) == 0
    assert "quanser_ip01" in {p["name"] for p in _document(capsys, "plants")["plants"]}
    assert main(["show", "quanser_ip01", "--json"]) == 0
    show = _document(capsys, "show")
    assert show["fields"]["pendulum.mass"] == {"value": 0.21, "unit": "kg", "low": 1e-4, "high": 1e4}
    assert all(len(z) == 2 and isinstance(z[0], float) for z in show["open_loop_poles_upright"])


def test_quiet_prints_only_the_verdict_and_the_files_verbose_says_which_loop_ran(tmp_path, capsys):
    assert main(["-q", "run", "pole_placement", "--rrd", str(tmp_path / "pp.rrd")]) == 0
    assert capsys.readouterr().out.splitlines() == ["verdict: PASS", f"wrote {tmp_path / 'pp.rrd'}"]
    assert main(["run", "pole_placement", "--duration", "1", "-q"]) == 1  # after the sub-command too
    assert capsys.readouterr().out.splitlines() == ["verdict: FAIL"]
    assert main(["validate", "quanser_ip01", "-q"]) == 0
    assert capsys.readouterr().out.startswith("verdict: analytic model and MuJoCo agree")
    assert main(["-v", "run", "pole_placement", "--duration", "1"]) == 1
    captured = capsys.readouterr()
    assert "verdict: FAIL" in captured.out
    assert "invpend: 1 s simulated in" in captured.err and " loop" in captured.err
    with pytest.raises(SystemExit) as refused:  # one or the other
        main(["-q", "-v", "list"])
    assert refused.value.code == 2


def test_every_command_and_option_has_help_and_every_command_its_exit_codes():
    import argparse

    from invpend.cli import _parser

    def commands(parser, prefix=""):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from commands(sub, f"{prefix}{name} ")
        yield prefix.strip() or "invpend", parser

    for name, parser in commands(_parser()):
        parser.format_help()  # adds a sub-command's lazily built options
        has_kinds = any(isinstance(a, argparse._SubParsersAction) for a in parser._actions)
        assert has_kinds or "Exit codes" in (parser.epilog or ""), name
        for action in parser._actions:
            if action.option_strings:
                assert action.help, f"{name} {action.option_strings[0]}"


def test_sweep_takes_set_as_run_does(tmp_path):
    """--set changes the nominal plant the sweep designs on and perturbs: a relative range is around it."""
    import csv

    assert main(["sweep", "pole_placement", "--set", "pendulum.mass=0.25", "--vary", "pendulum.mass=0.9x..1.1x",
                 "--samples", "4", "--duration", "3", "--out", str(tmp_path / "sw"), "-q"]) in (0, 1)
    with open(tmp_path / "sw" / "results.csv") as f:
        masses = [float(row["pendulum.mass"]) for row in csv.DictReader(f)]
    assert len(masses) == 4 and all(0.225 <= m <= 0.275 for m in masses)


def test_plot_of_a_truncated_recording_is_one_line(tmp_path, capsys):
    rrd = tmp_path / "pp.rrd"
    assert main(["run", "pole_placement", "--duration", "2", "--rrd", str(rrd), "-q"]) in (0, 1)
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])
    capsys.readouterr()
    assert main(["plot", str(cut), "--out", str(tmp_path / "cut.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"invpend: error: {cut}: a damaged or truncated Rerun recording (") and err.count("\n") == 1


def test_an_informative_variant_s_figure_is_titled_so_not_with_the_verdict():
    from invpend.scope import run_figures

    result = run_scenario(scenario=replace(load_scenario("tracking_integral"), duration=2.0))
    titles = {label: fig._suptitle.get_text().splitlines()[0] for label, fig in run_figures(result).items()}
    verdict = "PASS" if result.passed else "FAIL"
    assert titles == {"integral": f"tracking_integral — integral — {verdict}",
                      "no integral": "tracking_integral — no integral — informative"}


def test_plot_of_an_informative_variant_s_recording_is_titled_so(tmp_path, capsys):
    from invpend.scope import read_scope_data

    rrd = tmp_path / "ti.rrd"
    assert main(["run", "tracking_integral", "--duration", "2", "--rrd", str(rrd), "-q"]) in (0, 1)
    verdicts = {label: read_scope_data(tmp_path / f"ti-{label}.rrd")[2] for label in ("integral", "no-integral")}
    assert verdicts["no-integral"] == "informative" and verdicts["integral"] in ("PASS", "FAIL")


def test_the_csv_gives_theta_from_upright_and_a_fit_reads_it_back_continuous(tmp_path):
    """A pendulum that turns over: the CSV's θ stays in [−π, π) (as the figure's), and the recording the fit
    reads from it is the continuous angle again."""
    from invpend import load_plant, sim
    from invpend.controllers import OpenLoop
    from invpend.fit_plant import read_recording

    plant = load_plant("quanser_ip01")
    trace = sim.run(plant, OpenLoop(0.0), x0=[0, 3.0, 0, 12.0], duration=1.0, stop=sim.StopRules(fall_angle=None))
    assert trace.state[:, 1].max() > 3 * np.pi  # over the top more than once
    columns = read_csv(trace.to_csv(tmp_path / "spin.csv"))
    assert columns["theta"].min() >= -np.pi and columns["theta"].max() < np.pi
    assert np.allclose(read_recording(tmp_path / "spin.csv").theta, trace.measured[:, 1], atol=1e-12)


def test_plot_of_a_recording_says_how_its_run_ended(tmp_path, capsys):
    """A stopped run's recording: `plot` names the stop in the title and in its JSON, as `run --plot` does."""
    rrd = tmp_path / "l.rrd"
    main(["run", "lqr_balance", "--rrd", str(rrd), "-q"])
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "l-15deg.rrd"), "--out", str(tmp_path / "l.png"), "--json", "-"]) == 0
    plotted = json.loads(capsys.readouterr().out)
    assert plotted["stop_reason"].startswith("hit the end stop at x = ")
    data, _, _ = read_scope_data(tmp_path / "l-15deg.rrd")
    assert scope_figure(data)._suptitle.get_text().endswith(f"stopped at t = {data.t[-1]:.3f} s: {plotted['stop_reason']}")
    assert main(["plot", str(tmp_path / "l-2deg.rrd"), "--out", str(tmp_path / "l2.png"), "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["stop_reason"] is None
