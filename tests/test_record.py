"""Recordings: written while the loop runs, read back, and complete on every exit path."""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import rerun as rr

from invpend import InvpendError, load_plant
from invpend.cli import main
from invpend.record import (PANELS, SERIES, Recorder, camera_pose, ground_height, read_named_series, read_series,
                            read_summary, recorded_series)
from invpend.rigs import random_rig
from invpend.recipes import LQR, Observer
from invpend.sensors import Sensors, adc
from invpend.sim import run
from invpend.interfaces import Controller

RERUN = shutil.which("rerun", path=f"{sys.prefix}/bin")
QUIET = {**os.environ, "CI": "1"}  # rerun's CLI sends no analytics on CI


def read_rrd(path):
    """entity -> (times [s], values (n, k)) for scalar entities; events as (t, level, text)."""
    events = []
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/events":
            t = batch.column("sim_time").cast("int64").to_numpy() * 1e-9
            levels = [v[0] for v in batch.column("TextLog:level").to_pylist()]
            texts = [v[0] for v in batch.column("TextLog:text").to_pylist()]
            events += list(zip(t, levels, texts))
    return read_series(path), sorted(events)


def verify(path):
    result = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, env=QUIET)
    assert result.returncode == 0, result.stderr
    return result


@pytest.fixture(scope="module")
def plant():
    return load_plant("quanser_ip01")


def _observer_run(plant, recorder, duration=10.0, controller=None):
    controller = controller or LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    sensors = Sensors(position=adc(12, -0.5, 0.5, noise_std=1e-4), angle=adc(12, -3.2, 3.2, noise_std=1e-3))
    recorder.begin(plant, title="test", input_limit=plant.input_limit, estimated=True, about="# test")
    return run(plant, controller, x0=[0, 0.05, 0, 0], duration=duration, sensors=sensors,
               estimator=Observer((-20, -21, -22, -23))(plant, 1e-3), recorder=recorder)


def test_ten_seconds_at_1khz_every_sample_equal_to_the_trace(plant, tmp_path):
    path = tmp_path / "run.rrd"
    with Recorder(path, chunk_seconds=3.0) as recorder:  # several chunks, then the rest at the end
        trace = _observer_run(plant, recorder)
    verify(path)
    data, _ = read_rrd(path)
    # The 3D scene: a pose per 10 ms (100 Hz display rate).
    rig_rows = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path.startswith("/rig/") and not chunk.is_static:
            rig_rows[chunk.entity_path] = rig_rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rig_rows == {"/rig/cart": 1001, "/rig/cart/pendulum": 1001, "/rig/cart/force": 1001}
    entities = {s.entity for s in recorded_series(plant, estimated=True)}
    assert {"pendulum/rate", "cart/velocity", "motor/current", "estimation_error/theta"} <= entities
    for entity in entities:
        t, _ = data["/" + entity]
        assert len(t) == 10_001 and np.allclose(t, trace.t, atol=1e-9), entity
    # By name, as the one table of series names them (what fit_plant reads).
    named = read_named_series(path)
    assert np.array_equal(named[("cart/position", "x true")][1], trace.state[:, 0])
    assert np.array_equal(named[("cart/position", "x estimated")][1], trace.estimate[:, 0])
    assert np.array_equal(named[("cart/position", "x measured")][1], trace.measured[:, 0])
    assert np.all(named[("cart/position", "track end +")][1] == plant.cart.travel / 2)  # a constant series
    assert np.array_equal(named[("pendulum/angle", "θ true")][1], trace.state[:, 1])
    assert np.array_equal(named[("pendulum/angle", "θ measured")][1], trace.measured[:, 1])
    assert np.array_equal(named[("input/voltage", "u commanded")][1], trace.u_commanded)
    assert np.all(named[("input/voltage", "+limit")][1] == plant.input_limit)
    assert np.array_equal(named[("input/voltage", "u applied")][1], trace.u_applied)
    assert np.allclose(named[("estimation_error/theta", "θ error")][1], trace.estimate[:, 1] - trace.state[:, 1])
    assert np.array_equal(named[("pendulum/rate", "dθ/dt estimated")][1], trace.estimate[:, 3])
    assert {entity for entity, _ in named} == {s.entity for s in recorded_series(plant, estimated=True)}


def test_thinning_keeps_every_nth_sample(plant, tmp_path):
    path = tmp_path / "thin.rrd"
    with Recorder(path, every=10) as recorder:
        trace = _observer_run(plant, recorder, duration=2.0)
    t, x = read_named_series(path)[("cart/position", "x true")]
    assert len(t) == 201 and np.array_equal(x, trace.state[::10, 0])


class FailsAt(Controller):
    def __init__(self, t_fail, inner):
        self.t_fail, self.inner = t_fail, inner

    def reset(self):
        self.inner.reset()

    def step(self, t, x, r):
        if t >= self.t_fail:
            raise RuntimeError("encoder cable unplugged")
        return self.inner.step(t, x, r)


def test_a_run_that_raises_leaves_a_valid_file_up_to_the_failure(plant, tmp_path):
    path = tmp_path / "boom.rrd"
    inner = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    with pytest.raises(RuntimeError, match="encoder cable unplugged"):
        with Recorder(path, chunk_seconds=0.2) as recorder:
            _observer_run(plant, recorder, duration=2.0, controller=FailsAt(0.75, inner))
    verify(path)
    data, events = read_rrd(path)
    t, _ = data["/pendulum/angle"]
    assert len(t) == 750 and t[-1] == pytest.approx(0.749)
    assert events[-1][1] == "ERROR" and "encoder cable unplugged" in events[-1][2]


def test_early_stop_and_saturation_are_events(plant, tmp_path):
    path = tmp_path / "fall.rrd"

    class Push(Controller):
        def step(self, t, x, r):
            return 10.0

    with Recorder(path) as recorder:
        recorder.begin(plant, title="fall", input_limit=plant.input_limit, estimated=False)
        trace = run(plant, Push(), x0=[0, 0.0, 0, 0], duration=3.0, recorder=recorder)
    data, events = read_rrd(path)
    assert trace.stop_reason and len(data["/cart/position"][0]) == len(trace)
    texts = [text for _, _, text in events]
    assert texts[0].startswith("saturation") and texts[-1].startswith("stop: ")
    assert not any(entity.startswith("/estimation_error") for entity in data)  # full state: no estimate recorded


def test_refuses_to_overwrite_without_force(tmp_path):
    path = tmp_path / "old.rrd"
    path.write_bytes(b"precious")
    with pytest.raises(InvpendError, match="refusing to overwrite"):
        Recorder(path)
    assert path.read_bytes() == b"precious"
    with pytest.raises(InvpendError, match="does not exist"):
        Recorder(tmp_path / "no" / "such" / "dir.rrd")
    with pytest.raises(InvpendError) as refused:
        Recorder(path / "x.rrd")
    assert str(refused.value) == f"{path / 'x.rrd'}: {path} is a file, not a folder"


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux's /proc, where even root cannot create files")
def test_a_file_that_cannot_be_created_is_one_error_and_close_does_not_hide_it(plant):
    """Rerun refuses the file at begin: one InvpendError naming it, and the cleanup adds no second error."""
    recorder = Recorder("/proc/invpend-test.rrd")
    with pytest.raises(InvpendError) as refused:
        with recorder:
            recorder.begin(plant, title="t", input_limit=6.0, estimated=False)
    assert str(refused.value).startswith("/proc/invpend-test.rrd: cannot be written (")
    assert not recorder.created  # (before, close raised an AttributeError that replaced this error)


def test_cli_run_with_rrd_writes_a_verified_file_with_summary(tmp_path, capsys):
    path = tmp_path / "pp.rrd"
    assert main(["run", "pole_placement", "--rrd", str(path)]) == 0
    verify(path)
    assert main(["run", "pole_placement", "--rrd", str(path)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert main(["run", "pole_placement", "--rrd", str(path), "--force", "--rrd-every", "5"]) == 0
    data, _ = read_rrd(path)
    assert len(data["/cart/position"][0]) == 2001
    assert main(["run", "pole_placement", "--rrd", str(path), "--force", "--rrd-every", "7"]) == 0
    times = read_rrd(path)[0]["/cart/position"][0]
    assert len(times) == 1429 + 1 and times[-2:].tolist() == [9.996, 10.0]  # every 7th, and the run's last sample
    docs = [row[0] for c in rr.chunk.RrdReader(path).stream() if c.entity_path == "/run/summary"
            for row in c.to_record_batch().column("TextDocument:text").to_pylist()]
    text = docs[-1]  # static: the last one written is what the viewer shows
    assert "verdict: PASS" in text and "cart_rise_time" in text and "torque_constant" in text
    names = [row[0] for c in rr.chunk.RrdReader(path).stream() if c.entity_path == "/__properties"
             and "RecordingInfo:name" in c.to_record_batch().schema.names
             for row in c.to_record_batch().column("RecordingInfo:name").to_pylist()]
    assert names == ["pole_placement"]  # the recording's name in the viewer


def test_without_rrd_rerun_is_never_imported():
    code = ("import sys; from invpend.cli import main; main(['run', 'pole_placement', '--duration', '1']) ; "
            "print('rerun' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.stdout.strip().splitlines()[-1] == "False"


def test_swingup_recording_shows_modes_and_energy(tmp_path):
    """The mode switches are events; the pendulum energy is a series (−2·m·g·l hanging, 0 upright)."""
    from dataclasses import replace

    from invpend.catalogue import load_scenario
    from invpend.runner import run_scenario

    scenario = load_scenario("swingup")
    scenario = replace(scenario, duration=5.0, checks=replace(scenario.checks, campaign=0))
    path = tmp_path / "swing.rrd"
    with Recorder(path) as recorder:
        result = run_scenario(scenario=scenario, recorders=lambda label: recorder)
    verify(path)
    data, events = read_rrd(path)
    t, energy = read_named_series(path)[("pendulum/energy", "E true")]
    p = result.plant.pendulum
    assert energy[0] == pytest.approx(-2 * p.mass * result.plant.gravity * p.com_distance)
    assert abs(energy[-1]) < 0.01 and len(t) == len(result.trace)
    assert [text for _, _, text in events if text.startswith("mode:")] == ["mode: swing -> balance"]
    # The summary keeps every row of the verdict, the scenario's own checks too, and every plant value's unit.
    summary = read_summary(path)
    assert len(result.rows) > len(result.runs[0].rows)
    for row in result.rows:
        assert f"| {row.name.replace('|', chr(92) + '|')} |" in summary, row.name
    assert "| pendulum.mass | 0.21 kg |" in summary and "| motor.resistance | 2.6 Ω |" in summary


def test_layout_one_unit_per_panel_truth_drawn_last_every_entity_shown():
    """Each entity is one quantity in one unit (a panel of its own), the truth is its last series (drawn
    on top of the measurement), and every entity a motor plant with an estimator records has a panel."""
    units = {}
    for s in SERIES:
        units.setdefault(s.entity, set()).add(s.unit)
    assert all(len(u) == 1 for u in units.values()), units
    for entity in units:
        names = [s.name for s in SERIES if s.entity == entity]
        if any(name.endswith(" true") for name in names):
            assert names[-1].endswith(" true"), entity
    panels = {entity for entity, _ in PANELS}
    assert {s.entity for s in recorded_series(load_plant("quanser_ip01"), estimated=True)} == panels
    assert "motor/current" not in {s.entity for s in recorded_series(load_plant("usp_lasi"), estimated=False)}


@pytest.mark.parametrize("rig", [load_plant(n) for n in ("quanser_ip01", "usp_lasi", "ifam_lqr")]
                         + [random_rig(seed) for seed in range(10)], ids=lambda p: p.name)
def test_camera_frames_the_whole_track_and_the_pendulum_up_and_down(rig):
    """Seen from the fixed eye, the end stops, the upright tip and the hanging tip all lie inside the
    view with a margin (Rerun's 3D view: vertical field of 55°, measured on a screenshot; the layout's panel
    about 1.3 times wider than tall),
    and the floor grid is below the hanging pendulum."""
    eye, target = (np.array(v) for v in camera_pose(rig))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half, reach = rig.cart.travel / 2 + 0.06, 2 * rig.pendulum.com_distance
    for point in ([-half, 0, 0], [half, 0, 0], [0, 0, reach], [0, 0, -reach], [half, 0, reach], [-half, 0, -reach]):
        d = np.array(point) - eye
        depth = d @ forward
        assert abs(d @ up) / depth < np.tan(np.radians(27.5)) * 0.95, point
        assert abs(d @ right) / depth < 1.3 * np.tan(np.radians(27.5)) * 0.95, point
    assert ground_height(rig) < -reach


def test_ctrl_c_in_the_loop_keeps_a_valid_file_and_the_samples(plant, tmp_path):
    """Python API: RunInterrupted (an Interrupted and a KeyboardInterrupt) carries the partial trace; the
    file has every sample taken, in series of one length, and the interruption as its last event."""
    import signal

    import mujoco

    from invpend.errors import Interrupted
    from invpend.sim import RunInterrupted

    class CtrlCAt(Controller):
        def __init__(self, t, inner):
            self.t, self.inner = t, inner

        def reset(self):
            self.inner.reset()

        def step(self, t, x, r):
            if abs(t - self.t) < 1e-9:
                os.kill(os.getpid(), signal.SIGINT)  # a real SIGINT, raised by Python's handler right here
            return self.inner.step(t, x, r)

    path = tmp_path / "ctrl-c.rrd"
    inner = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    with pytest.raises(RunInterrupted) as stopped:
        with Recorder(path, chunk_seconds=0.5) as recorder:
            _observer_run(plant, recorder, duration=3.0, controller=CtrlCAt(1.234, inner))
    exc = stopped.value
    assert isinstance(exc, Interrupted) and isinstance(exc, KeyboardInterrupt)
    assert str(exc) == "interrupted at t = 1.233 s" and exc.t == pytest.approx(1.233)
    assert len(exc.trace) == 1234 and not exc.trace.completed and mujoco.get_mjcb_control() is None
    verify(path)
    data, events = read_rrd(path)
    assert {len(t) for t, _ in data.values()} == {1234}
    assert events[-1][2] == "interrupted: the run was stopped by Ctrl-C" and events[-1][0] == pytest.approx(1.233)
    assert sum("interrupted" in text for _, _, text in events) == 1


def test_a_recorder_given_straight_to_run_begins_itself(plant, tmp_path):
    """Python API: ``run(..., recorder=Recorder(path))`` with no begin() records the run, the estimate's
    panels only when an estimator ran."""
    controller = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    with Recorder(tmp_path / "full.rrd") as recorder:
        trace = run(plant, controller, x0=[0, 0.05, 0, 0], duration=1.0, recorder=recorder)
    data = read_series(tmp_path / "full.rrd")
    assert len(data["/pendulum/angle"][0]) == len(trace) and not any("estimation" in e for e in data)
    with Recorder(tmp_path / "observed.rrd") as recorder:
        run(plant, controller, x0=[0, 0.05, 0, 0], duration=1.0, recorder=recorder,
            estimator=Observer((-20, -21, -22, -23))(plant, 1e-3))
    assert "/estimation_error/theta" in read_series(tmp_path / "observed.rrd")


def test_a_long_run_opens_whole_with_its_peaks_kept(plant, tmp_path):
    """Every time-series panel of a closed recording spans the run (Rerun's default is a minute around the
    cursor), and every series aggregates min-max, so a zoomed-out panel keeps a saturation's extremes."""
    from invpend.record import _blueprint

    def views(container):
        for item in getattr(container, "contents", []):
            yield from ([item] if hasattr(item, "properties") else views(item))

    series = [v for v in views(_blueprint(plant, True, None, False, 100.0).root_container)
              if type(v).__name__ == "TimeSeriesView"]
    assert len(series) == len(PANELS)
    assert all(v.properties["TimeAxis"].view_range.as_arrow_array().to_pylist() == [{"start": 0, "end": 100 * 10**9}]
               for v in series)
    path = tmp_path / "r.rrd"
    with Recorder(path) as rec:
        _observer_run(plant, rec, duration=0.2)
    policies = {chunk.entity_path: chunk.to_record_batch().column("SeriesLines:aggregation_policy").to_pylist()[-1]
                for chunk in rr.chunk.RrdReader(path).stream()
                if "SeriesLines:aggregation_policy" in chunk.to_record_batch().schema.names}
    assert set(policies) == {f"/{s.entity}" for s in recorded_series(plant, estimated=True)}
    assert all(p == [rr.components.AggregationPolicy.MinMax.value] for p in policies.values())


def test_a_recorder_takes_one_run_and_none_after_its_with_block(tmp_path):
    """A second run into the same recorder was silently lost from the plotted series; a run after the block
    recorded a file without a summary."""
    from invpend import InvpendError, load_plant, sim
    from invpend.recipes import LQR
    from invpend.record import Recorder

    plant = load_plant("quanser_ip01")
    controller = LQR()(plant, 1e-3, plant.input_limit)
    with Recorder(tmp_path / "one.rrd") as rec:
        sim.run(plant, controller, x0=[0, 0.05, 0, 0], duration=0.5, recorder=rec)
        with pytest.raises(InvpendError, match=r"it holds a whole run already \(to t = 0.5 s\); give each run a "
                                               r"Recorder of its own"):
            sim.run(plant, controller, x0=[0, 0.1, 0, 0], duration=0.5, recorder=rec)
    with pytest.raises(InvpendError, match=r"closed \(its `with` block has ended\): record inside it"):
        sim.run(plant, controller, x0=[0, 0.1, 0, 0], duration=0.5, recorder=rec)


def test_the_layout_opens_on_the_tab_the_run_calls_for(plant):
    """A run with an estimator opens on its θ estimation error, one without on its summary, one that stopped on
    its event log (every run opened on the motor current)."""
    from invpend.record import _blueprint

    def shown(*args):
        def tabs(container):
            for item in getattr(container, "contents", []):
                yield from ([item] if type(item).__name__ == "Tabs" else tabs(item))

        [t] = tabs(_blueprint(plant, *args).root_container)
        return t.contents[t.active_tab].name

    assert shown(True, None, False, 10.0) == "θ est. error"
    assert shown(False, None, False, 10.0) == "summary"
    assert shown(True, None, True, 10.0) == "events"


def test_a_recorder_streaming_to_no_viewer_is_refused_before_the_run():
    """Recorder(None, stream_to=URL) with nothing listening took about 10 s, printed Rust's gRPC errors and lost
    the run; a URL that is not a Rerun one raised RuntimeError after the whole run."""
    import socket

    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(InvpendError, match=rf"^stream_to=rerun\+http://127\.0\.0\.1:{port}/proxy: no Rerun viewer or "
                                           rf"server is listening at 127\.0\.0\.1:{port} "):
        Recorder(None, stream_to=f"rerun+http://127.0.0.1:{port}/proxy")
    with pytest.raises(InvpendError, match=r"^stream_to=http://127\.0\.0\.1:9876: expected a Rerun gRPC URL"):
        Recorder(None, stream_to="http://127.0.0.1:9876")


def test_a_recorder_given_to_run_directly_has_what_ran_in_its_summary(plant, tmp_path):
    """From Python, sim.run(..., recorder=Recorder(path)) began the file with an empty description: no settings,
    no design. Now the summary has both, and the physics step that identify plant replays at."""
    from invpend.fit_plant import read_recording

    path = tmp_path / "api.rrd"
    controller = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    with Recorder(path) as recorder:
        run(plant, controller, x0=[0, 0.05, 0, 0], duration=1.0, timestep=5e-4,
            estimator=Observer((-20, -21, -22, -23))(plant, 1e-3), recorder=recorder)
    summary = read_summary(path)
    assert f"- run: 1 s at 1000 Hz, |u| ≤ {plant.input_limit:g} V, seed 0, physics step 0.0005 s" in summary
    assert f"- {controller.describe()[0]}" in summary and "- estimator poles (s-plane): -23, -22, -21, -20" in summary
    assert read_recording(path).timestep == 5e-4
