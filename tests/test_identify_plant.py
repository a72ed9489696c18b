"""`invpend identify plant`: fit plant fields so MuJoCo reproduces a recorded trajectory."""

import importlib.util
import json
import math
import re

import numpy as np
import pytest

from invpend import InvpendError, load_plant
from invpend.cli import main
from invpend.controllers import Playback
from invpend.fit_plant import Recording, fit_plant, read_recording
from invpend.paths import models_dir
from invpend.record import Recorder
from invpend.sensors import Sensors, adc, encoder
from invpend.sim import StopRules, run

TRUTH = {"cart.viscous_friction": 1.5, "pendulum.viscous_friction": 0.002, "pendulum.com_distance": 0.29}
START = {"cart.viscous_friction": 1.15, "pendulum.viscous_friction": 0.0026, "pendulum.com_distance": 0.33}  # 13-30 % off


def _example(name):
    """A module of examples/ (the practice-rig generator), loaded by path."""
    path = models_dir().parent / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _excite(seed, samples):
    """The practice rig's ±1.5 V excitation, from another seed."""
    return _example("make_rig_trajectory").excitation(np.random.default_rng(seed), samples)


def _rig_run(seed=3, duration=4.0, recorder=None):
    rig = load_plant("quanser_ip01").with_values(TRUTH)
    half = rig.cart.travel / 2
    sensors = Sensors(position=adc(12, -half, half, noise_std=2 * half / 4096),
                      angle=encoder(4096 / (2 * math.pi), noise_std=1e-3))
    u = _excite(seed, round(duration / 1e-3) + 1)
    return run(rig, Playback(u, 1e-3), x0=[0, math.pi, 0, 0], duration=duration, sensors=sensors,
               stop=StopRules(fall_angle=None), seed=seed, recorder=recorder)


@pytest.fixture(scope="module")
def recording():
    tr = _rig_run()
    return Recording(tr.t, tr.u_applied, tr.measured[:, 0], tr.measured[:, 1], "synthetic")


def test_recovers_friction_and_com_distance_within_5_percent(recording):
    """Cart friction and centre of mass within 5 %; the pivot friction, weakly excited in 4 s, within 15 %."""
    start = load_plant("quanser_ip01").with_values(START)
    fit = fit_plant(recording, start, list(TRUTH))
    got = dict(zip(fit.fields, fit.value))
    assert got["cart.viscous_friction"] == pytest.approx(TRUTH["cart.viscous_friction"], rel=0.05)
    assert got["pendulum.com_distance"] == pytest.approx(TRUTH["pendulum.com_distance"], rel=0.05)
    assert got["pendulum.viscous_friction"] == pytest.approx(TRUTH["pendulum.viscous_friction"], rel=0.15)
    assert fit.residual_before / fit.residual_after >= 10
    assert all(lo < v < hi for v, lo, hi in zip(fit.value, fit.low, fit.high))


def test_reads_an_rrd_written_by_the_tool(tmp_path):
    path = tmp_path / "rig.rrd"
    rig = load_plant("quanser_ip01")
    with Recorder(path) as recorder:
        recorder.begin(rig, title="rig", input_limit=rig.input_limit, estimated=False)
        tr = _rig_run(seed=5, duration=2.0, recorder=recorder)
    rec = read_recording(path)
    assert np.allclose(rec.x, tr.measured[:, 0]) and np.allclose(rec.theta, tr.measured[:, 1])
    assert np.allclose(rec.u, tr.u_applied) and len(rec.t) == 2001


def test_cli_writes_a_usable_fitted_plant(tmp_path, capsys):
    csv = models_dir().parent / "examples" / "rig_trajectory.csv"
    out = tmp_path / "fitted.toml"
    assert main(["identify", "plant", str(csv), "--plant", "quanser_ip01", "--fit", "cart.viscous_friction=1.0",
                 "--fit", "pendulum.viscous_friction=0.001", "--fit", "pendulum.com_distance=0.28",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "× smaller" in text and out.exists()
    fitted = load_plant(out)
    assert fitted.cart.viscous_friction == pytest.approx(2.0, rel=0.05)
    assert fitted.pendulum.com_distance == pytest.approx(0.33, rel=0.05)
    # each interval's ends written with the digits that keep them apart (0.33 … 0.33 said nothing)
    com = next(line for line in out.read_text().splitlines() if line.startswith("com_distance ="))
    low, high = (float(v) for v in re.search(r"95 % (\S+) … (\S+)$", com).groups())
    assert low < fitted.pendulum.com_distance < high and (high - low) / high < 1e-3
    assert main(["identify", "plant", str(csv), "--plant", "quanser_ip01", "--fit", "cart.viscous_friction=1",
                 "--out", str(out)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err


def _rows(n, bad=None):
    """n evenly spaced zero samples, one line each; ``bad`` replaces the line of sample k: {k: "text"}."""
    return "".join((bad or {}).get(k, f"{k / 1000},0,0,0") + "\n" for k in range(n))


BAD = {  # text of the file, the message after "invpend: error: FILE: "
    "missing column": ("t,voltage,x\n" + "".join(f"{k / 1000},0,0\n" for k in range(20)),
                       "missing column theta (header has: t, voltage, x)"),
    "non-numeric": ("t,voltage,x,theta\n" + _rows(20, {1: "0.001,zero,0,0"}),
                    "line 3, column voltage: not a number: 'zero'"),
    # Comments and blank lines count: the message names the line of the file.
    "non-numeric after comments": ("# rig, 2026\n\n# t [s]\nt,voltage,x,theta\n" + _rows(20, {2: "0.002,0,0,nan"}),
                                   "line 7, column theta: not finite: 'nan'"),
    "underscore": ("t,voltage,x,theta\n" + _rows(20, {3: "0.003,1_5,0,0"}), "line 5, column voltage: not a number: '1_5'"),
    # An absurd cell overflowed the misfit and made MuJoCo's rollout unstable: five raw warnings, then "the starting
    # plant's rollout is not finite", naming neither the line nor the column.
    "absurd value": ("# rig\nt,voltage,x,theta\n" + _rows(20, {7: "0.007,0,1e300,0"}),
                     "line 10, column x: must be in [-100, 100] m, got 1e+300"),
    "absurd voltage": ("t,voltage,x,theta\n" + _rows(20, {3: "0.003,-2e5,0,0"}),
                       "line 5, column voltage: must be in [-100000, 100000] V, got -200000"),
    "absurd command in a trace": ("t,u_applied [-],x_measured,theta_measured\n" + _rows(20, {3: "0.003,1e9,0,0"}),
                                  "line 5, column u_applied: must be in [-1e+07, 1e+07], got 1e+09"),
    # Without --timestep the sample period is the physics step, held to the same range as --timestep.
    "sample period too long": ("t,voltage,x,theta\n" + "".join(f"{k},0,0,0\n" for k in range(20)),
                               "the sample period, 1 s, is longer than the longest physics step, 0.01 s; give "
                               "--timestep S, a step that divides it (e.g. 0.001)"),
    "sample period too short": ("t,voltage,x,theta\n" + "".join(f"{k}e-7,0,0,0\n" for k in range(20)),
                                "the sample period, 1e-07 s, is shorter than the shortest physics step, 1e-06 s; "
                                "check that column t is in seconds"),
    "too few rows": ("t,voltage,x,theta\n0,0,0,0\n0.001,0,0,0\n", "2 samples; a fit needs at least 10"),
    "uneven time": ("# comment\nt,voltage,x,theta\n" + _rows(20, {5: "0.0057,0,0,0"}),
                    "line 8: samples must be evenly spaced in t (t = 0.004, then 0.0057 s)"),
    "time backwards": ("t,voltage,x,theta\n" + _rows(20, {0: "0.5,0,0,0"}),
                       "line 3: samples must be evenly spaced in t (t = 0.5, then 0.001 s)"),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "line 3: a NUL byte; not a text (CSV) file"),
    "not UTF-8": (b"t,voltage,x,theta\n0,0,0,0\n# R\xe9sum\xe9\n", "line 3: not UTF-8 text (byte 0xe9); expected a CSV file"),
}


def _identify(path, out, *more):
    return main(["identify", "plant", str(path), "--plant", "quanser_ip01", "--fit", "cart.viscous_friction=1",
                 "--out", str(out), *more])


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_recordings_exit_2(kind, tmp_path, capsys):
    text, expected = BAD[kind]
    path = tmp_path / "rec.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert _identify(path, tmp_path / "o.toml") == 2
    err = capsys.readouterr().err
    assert err == f"invpend: error: {path}: {expected}\n"
    assert not (tmp_path / "o.toml").exists()


def test_a_long_sample_period_with_a_timestep_fits_without_raw_warnings(tmp_path, capsys):
    """1 s samples stepped at 0.01 s: the fit runs; an undetermined field's interval ends at inf, with no numpy
    "overflow encountered in exp" on the way."""
    rows = [line.split(",") for line in CSV.read_text().splitlines()[2:32]]
    path = tmp_path / "slow.csv"
    path.write_text("t,voltage,x,theta\n" + "".join(f"{k},{u},{x},{th}\n" for k, (_, u, x, th) in enumerate(rows)))
    assert _identify(path, tmp_path / "o.toml", "--timestep", "0.01") in (0, 1)
    out, err = capsys.readouterr()
    assert err == "" and "0.01 s physics step" in out


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    """A real recording, as ``invpend run pole_placement --rrd x.rrd`` writes it (1 s: the spec fails, exit 1)."""
    path = tmp_path_factory.mktemp("rrd") / "x.rrd"
    assert main(["run", "pole_placement", "--rrd", str(path), "--duration", "1"]) == 1
    return path


def test_the_real_recording_is_read(rrd):
    rec = read_recording(rrd)
    assert len(rec.t) == 1001 and rec.period == pytest.approx(1e-3)


def _damaged(rrd, tmp_path, kind):
    data = rrd.read_bytes()
    path = tmp_path / f"{kind}.rrd"
    path.write_bytes({"truncated": data[: len(data) // 2], "empty": b"", "csv": b"t,voltage,x,theta\n0,0,0,0\n",
                      "png": b"\x89PNG\r\n\x1a\n" + bytes(range(256))}[kind])
    return path, len(data) // 2


def test_truncated_rrd_one_line_exit_2(rrd, tmp_path, capsys):
    path, size = _damaged(rrd, tmp_path, "truncated")
    assert _identify(path, tmp_path / "o.toml") == 2
    err = capsys.readouterr().err
    assert err.startswith(f"invpend: error: {path}: a damaged or truncated Rerun recording (Failed to decode frame: "
                          "Message payload (start ")
    assert err.endswith(f") exceeds file size ({size}))\n") and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("kind, why", [
    ("empty", "Failed to decode frame: file too small to be an RRD"),
    ("csv", 'Not an RRD file: expected FourCC header "RRF2", got "t,vo"'),
    ("png", 'Not an RRD file: expected FourCC header "RRF2", got "0x89504E47"'),
])
def test_empty_or_non_rerun_rrd_one_line_exit_2(rrd, tmp_path, capsys, kind, why):
    path, _ = _damaged(rrd, tmp_path, kind)
    assert _identify(path, tmp_path / "o.toml") == 2
    assert capsys.readouterr().err == f"invpend: error: {path}: not a Rerun recording ({why})\n"


CSV = models_dir().parent / "examples" / "rig_trajectory.csv"


@pytest.mark.parametrize("fits, expected", [
    (["cart.viscous_friction=1", "pendulum.mass", "cart.viscous_friction=2"],
     "--fit 'cart.viscous_friction=2': cart.viscous_friction is already given by --fit 'cart.viscous_friction=1'; "
     "give each field once"),
    (["cart.colour=1"], "--fit 'cart.colour=1': no plant field 'cart.colour' in {path}"),
    (["cart.viscous_friction=1_0"], "--fit 'cart.viscous_friction=1_0': expected FIELD or FIELD=START, "
                                    "e.g. cart.viscous_friction=1.0"),
    (["cart.viscous_friction=abc"], "--fit 'cart.viscous_friction=abc': expected FIELD or FIELD=START, "
                                    "e.g. cart.viscous_friction=1.0"),
])
def test_bad_fit_options_one_line_exit_2(tmp_path, capsys, fits, expected):
    args = ["identify", "plant", str(CSV), "--plant", "quanser_ip01", "--out", str(tmp_path / "o.toml")]
    assert main(args + [a for f in fits for a in ("--fit", f)]) == 2
    path = load_plant("quanser_ip01").path
    assert capsys.readouterr().err == "invpend: error: " + expected.format(path=path) + "\n"


def test_output_path_is_checked_before_the_fit(tmp_path, capsys):
    (tmp_path / "file").write_text("not a folder")
    cases = [(tmp_path / "file" / "o.toml", f"--out {tmp_path / 'file' / 'o.toml'}: folder {tmp_path / 'file'} is a file"),
             (tmp_path / "none" / "o.toml", f"--out {tmp_path / 'none' / 'o.toml'}: folder {tmp_path / 'none'} does not exist"),
             (tmp_path, f"--out {tmp_path}: is a folder; give the path of the plant file to write")]
    for out, expected in cases:
        # The recording does not exist: had the fit run first, the message would be about it.
        assert _identify(tmp_path / "missing.csv", out) == 2
        assert capsys.readouterr().err == f"invpend: error: {expected}\n"


def test_out_dash_is_refused_not_written_as_a_file_named_dash(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _identify(CSV, "-") == 2
    assert capsys.readouterr() == ("", "invpend: error: --out -: the fitted plant is written to a file, not to "
                                       "standard output; give its path, e.g. --out fitted.toml\n")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option, target, what", [
    ("--out", "rec", "the input recording"), ("--json", "rec", "the input recording"),
    ("--out", "plant", "the starting plant file"), ("--json", "plant", "the starting plant file"),
])
def test_force_does_not_let_an_output_overwrite_an_input(tmp_path, capsys, option, target, what):
    rec, plant = tmp_path / "rt.csv", tmp_path / "rig.toml"
    rec.write_bytes(CSV.read_bytes())
    plant.write_bytes(load_plant("quanser_ip01").path.read_bytes())
    before = {p: p.read_bytes() for p in (rec, plant)}
    path = {"rec": rec, "plant": plant}[target]
    more = ["--out", str(tmp_path / "fit.toml")] if option == "--json" else []
    code = main(["identify", "plant", str(rec), "--plant", str(plant), "--fit", "cart.viscous_friction=1", option,
                 str(path), *more, "--force"])
    assert code == 2
    assert capsys.readouterr() == ("", f"invpend: error: {option} {path}: is {what}; give the output its own file\n")
    assert {p: p.read_bytes() for p in before} == before and sorted(tmp_path.iterdir()) == sorted(before)


def test_out_and_json_on_one_file_are_refused(tmp_path, capsys):
    both = tmp_path / "x.toml"
    assert _identify(CSV, both, "--json", str(both)) == 2
    assert capsys.readouterr().err == f"invpend: error: --json {both}: is also the file of --out {both}; give each " \
                                      "output its own file\n"
    assert not both.exists()


def test_a_fit_that_did_not_converge_is_not_written_unless_forced(tmp_path, capsys):
    out = tmp_path / "fitted.toml"
    args = ["identify", "plant", str(CSV), "--plant", "quanser_ip01", "--fit", "cart.viscous_friction=1.0",
            "--max-evaluations", "2", "--out", str(out)]
    assert main(args) == 1
    text = capsys.readouterr().out
    assert ("warning: the fit is not one to trust: least_squares spent its budget of 2 evaluations (--max-evaluations) "
            "before meeting its tolerances") in text
    assert f"not written: {out} (use --force to write it anyway)" in text and not out.exists()
    assert main(args + ["--force"]) == 0
    assert "warning: the fit is not one to trust" in capsys.readouterr().out and load_plant(out)
    out.unlink()
    assert main(args + ["-q"]) == 1  # -q keeps the verdict: it printed nothing at all
    quiet = capsys.readouterr().out
    assert quiet.startswith("verdict: not converged (least_squares spent its budget of 2 evaluations "
                            "(--max-evaluations) before meeting its tolerances") and quiet.count("\n") == 1


def test_a_value_on_its_bound_is_not_converged(recording):
    # the other fields true: only the fitted one is off (the truth is 1.3 times the start)
    start = load_plant("quanser_ip01").with_values({**TRUTH, "cart.viscous_friction": START["cart.viscous_friction"]})
    fit = fit_plant(recording, start, ["cart.viscous_friction"], max_factor=1.05)
    assert not fit.converged
    assert fit.problems[0] == "cart.viscous_friction ended on its bound, 1.05 times above its start"
    assert fit_plant(recording, start, ["cart.viscous_friction"]).converged


def test_intervals_hold_the_truth_over_generated_rigs():
    """20 rigs (frictions and centre of mass drawn within plausible ranges), each excited by its own seeded
    ±1.5 V input and read by 12-bit and encoder sensors with noise: the 95 % intervals hold the true value in at
    least 85 % of the fits, field by field."""
    rng = np.random.default_rng(11)
    base = load_plant("quanser_ip01")
    fields = list(TRUTH)
    held = np.zeros(len(fields))
    rigs = 20
    for i in range(rigs):
        truth = {"cart.viscous_friction": rng.uniform(0.5, 6.0), "pendulum.viscous_friction": rng.uniform(0.001, 0.005),
                 "pendulum.com_distance": rng.uniform(0.25, 0.36)}
        rig = base.with_values(truth)
        half = rig.cart.travel / 2
        sensors = Sensors(position=adc(12, -half, half, noise_std=2 * half / 4096),
                          angle=encoder(4096 / (2 * math.pi), noise_std=1e-3))
        tr = run(rig, Playback(_excite(100 + i, 4001), 1e-3), x0=[0, math.pi, 0, 0], duration=4.0, sensors=sensors,
                 stop=StopRules(fall_angle=None), seed=i)
        recording = Recording(tr.t, tr.u_applied, tr.measured[:, 0], tr.measured[:, 1], f"rig {i}")
        start = base.with_values({k: v * rng.uniform(0.75, 1.3) for k, v in truth.items()})
        fit = fit_plant(recording, start, fields)
        assert fit.converged, fit.problems
        true = np.array([truth[f] for f in fields])
        held += (fit.low <= true) & (true <= fit.high)
    assert np.all(held / rigs >= 0.85), dict(zip(fields, held / rigs))


def test_fits_the_dry_frictions_with_the_viscous_one():
    """Dry friction on the track (0.4 N) and at the pivot (3e-3 N·m) beside the cart's viscous friction, from
    starts 25–33 % off: each within 2 %, its interval holding the truth."""
    truth = {"cart.viscous_friction": 1.5, "cart.coulomb_friction": 0.4, "pendulum.coulomb_friction": 0.003}
    rig = load_plant("quanser_ip01").with_values(truth)
    half = rig.cart.travel / 2
    sensors = Sensors(position=adc(12, -half, half, noise_std=2 * half / 4096),
                      angle=encoder(4096 / (2 * math.pi), noise_std=1e-3))
    tr = run(rig, Playback(_excite(3, 4001), 1e-3), x0=[0, math.pi, 0, 0], duration=4.0, sensors=sensors,
             stop=StopRules(fall_angle=None), seed=3)
    recording = Recording(tr.t, tr.u_applied, tr.measured[:, 0], tr.measured[:, 1], "synthetic")
    start = {"cart.viscous_friction": 1.2, "cart.coulomb_friction": 0.3, "pendulum.coulomb_friction": 0.002}
    fit = fit_plant(recording, load_plant("quanser_ip01").with_values(start), list(truth))
    for field, value, low, high in zip(fit.fields, fit.value, fit.low, fit.high):
        assert value == pytest.approx(truth[field], rel=0.02) and low < truth[field] < high


def test_a_fit_that_does_not_reproduce_its_recording_is_not_converged():
    """A balanced run replayed open loop from a wrong start: least_squares settles on a mass of 0.78 kg for 0.42,
    whose rollout misses the (noise-free) readings by 8 % of their spread. Not a fit: said, and not converged."""
    from invpend.recipes import PolePlacement

    rig = load_plant("quanser_ip01").with_values({"pendulum.mass": 0.42, "pendulum.com_distance": 0.4575,
                                                  "pendulum.inertia": 0.0293, "cart.coulomb_friction": 0.2})
    ctrl = PolePlacement((-2.5 + 1.65j, -2.5 - 1.65j, -10, -9))(rig, 1e-3, rig.input_limit)
    tr = run(rig, ctrl, x0=[0, 0.05, 0, 0], duration=3.0)
    recording = Recording(tr.t, tr.u_applied, tr.measured[:, 0], tr.measured[:, 1], "a balance")
    fields = ["cart.viscous_friction", "pendulum.mass"]
    fit = fit_plant(recording, rig.with_values({"pendulum.mass": 0.3, "cart.viscous_friction": 1.0}), fields)
    assert not fit.converged and fit.residual_after > 0.05
    assert any(p.startswith("the fitted model does not reproduce the recording: its RMS misfit (x ")
               and f"is {fit.residual_after:.3g} times the readings' own spread" in p for p in fit.problems)


def test_a_zero_start_asks_for_one(recording):
    with pytest.raises(InvpendError, match=r"^--fit cart.viscous_friction: its starting value is 0; give a positive one, "
                                           r"e.g. --fit cart.viscous_friction=START$"):
        fit_plant(recording, load_plant("quanser_ip01"), ["cart.viscous_friction"])


def test_a_trace_csv_written_by_run_is_a_recording(tmp_path, capsys):
    """`invpend run --csv`'s trace (t, the applied input, the measured x and θ by name and unit) feeds the fit."""
    trace = tmp_path / "ol.csv"
    main(["run", "open_loop_step", "--csv", str(trace), "-q"])
    recording = read_recording(trace)
    assert recording.t[0] == 0 and len(recording.t) == 501  # the 0.5 s open-loop step
    truth = load_plant("quanser_ip01").pendulum.com_distance
    fit = fit_plant(recording, load_plant("quanser_ip01").with_values({"pendulum.com_distance": 0.3}),
                    ["pendulum.com_distance"])
    assert fit.converged and abs(fit.value[0] - truth) < 1e-3 * truth


def test_a_force_drives_trace_csv_is_a_recording_too(tmp_path):
    """A force drive's trace writes its command as ``u_applied [-]``, not in V: the fit reads it all the same."""
    trace = tmp_path / "ol.csv"
    assert main(["run", "open_loop_step", "--plant", "usp_lasi", "--csv", str(trace), "-q"]) in (0, 1)
    assert "u_applied [-]" in trace.read_text().splitlines()[1]  # under the line naming the physics step
    recording = read_recording(trace)
    assert len(recording.t) > 1 and recording.u.max() > 0


@pytest.mark.parametrize("kind", ["csv", "rrd"])
def test_a_trace_replays_exactly_at_the_physics_step_of_its_run(tmp_path, capsys, kind):
    """open_loop_step steps at 0.1 ms, which its trace CSV's first line and its recording's summary name: the fit
    of its own trace replays at that step by default and lands on the truth (it replayed at the 1 ms sample period
    and said "fitted" on intervals that could leave out the truth)."""
    trace = tmp_path / f"ol.{kind}"
    main(["run", "open_loop_step", f"--{kind}", str(trace), "-q"])
    if kind == "csv":
        assert trace.read_text().splitlines()[0] == "# invpend trace; physics step 0.0001 s"
    out = tmp_path / "fit.toml"
    args = ["identify", "plant", str(trace), "--plant", "quanser_ip01", "--fit", "pendulum.com_distance=0.3",
            "--out", str(out), "--json", "-"]
    capsys.readouterr()
    assert main(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["fields"]["pendulum.com_distance"]["value"] == pytest.approx(0.305, rel=1e-9)
    assert data["rms_x"] < 1e-10 and data["rms_theta"] < 1e-10
    if kind == "rrd":
        return
    assert main([*args, "--timestep", "3e-4", "--force"]) == 2
    assert "--timestep 0.0003: must divide the recording's sample period, 0.001 s" in capsys.readouterr().err


def test_fields_the_recording_cannot_tell_apart_are_not_a_converged_fit(tmp_path, capsys):
    """Cart mass, pendulum mass, centre and inertia act only through M + m, m·l and I + m·l²: the replay fits
    exactly with wrong values, and the fit says it is not one to trust (exit 1, nothing written)."""
    trace = tmp_path / "ol.csv"
    main(["run", "open_loop_step", "--csv", str(trace), "-q"])
    out = tmp_path / "fit.toml"
    capsys.readouterr()
    assert main(["identify", "plant", str(trace), "--plant", "quanser_ip01", "--timestep", "1e-4", "--out", str(out),
                 "--fit", "pendulum.mass=0.2", "--fit", "pendulum.inertia=0.002", "--fit", "pendulum.com_distance=0.25",
                 "--fit", "cart.mass=0.6", "--json", "-"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert not data["converged"] and not out.exists()
    assert any(p.startswith("the recording does not tell pendulum.mass, pendulum.inertia, pendulum.com_distance, "
                            "cart.mass apart") for p in data["problems"])
