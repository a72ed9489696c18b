"""`invpend identify plant`: fit plant fields so MuJoCo reproduces a recorded trajectory."""

import importlib.util
import math

import numpy as np
import pytest

from invpend import load_plant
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
    assert main(["identify", "plant", str(csv), "--plant", "quanser_ip01", "--fit", "cart.viscous_friction=1",
                 "--out", str(out)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err


BAD = {
    "missing column": ("t,voltage,x\n" + "".join(f"{k / 1000},0,0\n" for k in range(20)), "missing column theta"),
    "non-numeric": ("t,voltage,x,theta\n0,0,0,0\n0.001,zero,0,0\n" + "".join(f"{k / 1000},0,0,0\n" for k in range(2, 20)),
                    "row 3, column voltage: not a number"),
    "too few rows": ("t,voltage,x,theta\n0,0,0,0\n0.001,0,0,0\n", "2 samples; a fit needs at least 10"),
    "uneven time": ("t,voltage,x,theta\n" + "".join(f"{k / 1000 if k != 5 else 0.0057},0,0,0\n" for k in range(20)),
                    "samples must be evenly spaced"),
}


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_recordings_exit_2(kind, tmp_path, capsys):
    text, expected = BAD[kind]
    path = tmp_path / "rec.csv"
    path.write_text(text)
    assert main(["identify", "plant", str(path), "--plant", "quanser_ip01", "--fit", "cart.viscous_friction=1",
                 "--out", str(tmp_path / "o.toml")]) == 2
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1
