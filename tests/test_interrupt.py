"""Ctrl-C during `invpend run ... --rrd F`: exit 130, one line, and a verified recording that says so.

Two halves. In-process, a real SIGINT is raised at chosen points of the
recording — each call into Rerun of a short run (its start, every chunk, the
final flush of samples and events), the summary and the final flush to disk
in close, a second Ctrl-C while closing — so every point is hit for sure.
Across processes, SIGINT is sent to `invpend run` subprocesses at times
spread over their run (measured from the moment the recording file
appears), two at a time; a signal that lands after the recording is closed
finds it complete, and the test counts only the runs truly cut short
(at least 10 of them).
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
import rerun as rr

import invpend.record as record
from invpend.cli import main
from invpend.record import read_series

RERUN = shutil.which("rerun", path=f"{sys.prefix}/bin")
INVPEND = shutil.which("invpend", path=f"{sys.prefix}/bin")
QUIET = {**os.environ, "CI": "1"}  # rerun's CLI sends no analytics on CI (it reads CI; there is no opt-out variable)
LINE = re.compile(r"^invpend: interrupted at t = (\d+\.\d{3}) s; recording (kept|complete): (.+)$")


def events_in_order(path):
    """(t [s], text) of every event, by time (ties in file order)."""
    events = []
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        if chunk.entity_path == "/events":
            batch = chunk.to_record_batch()
            t = batch.column("sim_time").cast("int64").to_numpy() * 1e-9
            events += zip(t, (v[0] for v in batch.column("TextLog:text").to_pylist()))
    return sorted(events, key=lambda e: e[0])


def check_recording(path, *, cut: bool, samples: int | None = None) -> None:
    """`rerun rrd verify` accepts it, every scalar series has the same length, and it says how it ended.

    cut: it must end with the "interrupted" event; else it must have none and ``samples`` samples.
    """
    result = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, env=QUIET)
    assert result.returncode == 0, result.stderr
    lengths = {entity: len(t) for entity, (t, _) in read_series(path).items()}
    assert len(set(lengths.values())) <= 1, lengths
    events = events_in_order(path)
    interrupted = [text for _, text in events if text.startswith("interrupted:")]
    if cut:
        assert events and events[-1][1].startswith("interrupted:"), events[-3:]
        assert len(interrupted) == 1
    else:
        assert not interrupted and set(lengths.values()) == {samples}


# ---- in-process: a SIGINT at each point of a 12 s run (chunks at 5 s and 10 s)

RUN12 = ["run", "pole_placement", "--duration", "12"]


def sigint_at(fn, *calls, counts=lambda *args: True):
    """``fn`` wrapped so that its n-th calls (1-based; only those ``counts`` accepts) first send a real
    SIGINT to this process. Works for methods too."""
    count = [0]

    def wrapper(*args, **kwargs):
        if counts(*args):
            count[0] += 1
            if count[0] in calls:
                os.kill(os.getpid(), signal.SIGINT)
        return fn(*args, **kwargs)

    return wrapper


# (what, patches: target name -> calls that get a SIGINT, expected t [s], how the recording ends)
POINTS = [
    ("creating the file", {"batch": [1]}, 0.0, "kept"),
    ("sending the first chunk's scalars", {"batch": [2]}, 5.0, "kept"),
    ("sending the first chunk's 3D scene", {"batch": [3]}, 5.0, "kept"),
    ("sending the second chunk", {"batch": [4]}, 10.0, "kept"),
    ("the final flush of samples", {"batch": [6]}, 12.0, "kept"),
    ("the final flush of the scene", {"batch": [7]}, 12.0, "kept"),
    ("the final flush of events", {"batch": [8]}, 12.0, "kept"),
    ("writing the summary in close", {"log": [1]}, 12.0, "kept"),  # the first log of run/summary
    ("the flush to disk in close", {"disconnect": [1]}, 12.0, "complete"),
    ("mid-run, and again while closing", {"batch": [2], "log": [1], "disconnect": [1]}, 5.0, "kept"),
]


@pytest.mark.parametrize("what, patches, t, ends", POINTS, ids=[p[0] for p in POINTS])
def test_sigint_at_each_point_of_the_recording(what, patches, t, ends, tmp_path, capsys, monkeypatch):
    def summary(stream, entity, *args, **kwargs):
        return entity == "run/summary"

    targets = {"batch": (record, "_send_batch", None), "log": (rr.RecordingStream, "log", summary),
               "disconnect": (rr.RecordingStream, "disconnect", None)}
    for name, calls in patches.items():
        owner, attr, counts = targets[name]
        monkeypatch.setattr(owner, attr, sigint_at(getattr(owner, attr), *calls, counts=counts or (lambda *a: True)))
    path = tmp_path / "pp.rrd"
    assert main([*RUN12, "--rrd", str(path)]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    m = LINE.match(err.strip())
    assert m, err
    assert abs(float(m[1]) - t) < 0.01 and m[2] == ends and m[3] == str(path)
    check_recording(path, cut=ends == "kept", samples=12001)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # every hold was released


def test_interrupting_one_variant_keeps_every_recording_begun(tmp_path, capsys, monkeypatch):
    """kalman_balance runs two variants; Ctrl-C in the second keeps both files, the second cut at its time."""
    # Per variant: begin 1 call, chunk at 5 s 2, final 3: the second variant's first chunk is call 8.
    monkeypatch.setattr(record, "_send_batch", sigint_at(record._send_batch, 8))
    path = tmp_path / "kb.rrd"
    assert main(["run", "kalman_balance", "--duration", "6", "--rrd", str(path)]) == 130
    err = capsys.readouterr().err
    first, second = tmp_path / "kb-Kalman.rrd", tmp_path / "kb-derivative.rrd"
    assert err == f"invpend: interrupted at t = 4.999 s of variant 'derivative'; recordings kept: {first}, {second}\n"
    check_recording(first, cut=True)  # run complete, but the scenario was stopped before its verdict
    check_recording(second, cut=True)
    assert len(read_series(first)["/pendulum/angle"][0]) == 6001


def test_a_scenario_script_reports_an_interruption_the_same_way(tmp_path, capsys, monkeypatch):
    from invpend.catalogue import load_scenario
    from invpend.scenario import main as script_main

    monkeypatch.setattr(record, "_send_batch", sigint_at(record._send_batch, 2))
    path = tmp_path / "pp.rrd"
    with pytest.raises(SystemExit) as exit_:
        script_main(load_scenario("pole_placement"), ["--duration", "12", "--rrd", str(path)])
    assert exit_.value.code == 130
    assert capsys.readouterr().err == f"pole_placement.py: interrupted at t = 4.999 s; recording kept: {path}\n"
    check_recording(path, cut=True)


def sigint_at_sample(monkeypatch, n: int) -> None:
    """A SIGINT before the control callback's n-th call: at n = 3000 (t = 2.999 s), 2.998 s is the last sample."""
    import invpend.sim as sim

    set_cb = sim.mujoco.set_mjcb_control

    def install(fn):
        if fn is None:
            return set_cb(None)
        steps = [0]

        def cb(m, d):
            steps[0] += 1
            if steps[0] == n:
                os.kill(os.getpid(), signal.SIGINT)
            fn(m, d)

        return set_cb(cb)

    monkeypatch.setattr(sim.mujoco, "set_mjcb_control", install)


def test_without_a_recording_the_line_gives_the_time_reached(capsys, monkeypatch):
    sigint_at_sample(monkeypatch, 3000)
    assert main(RUN12) == 130
    assert capsys.readouterr().err == "invpend: interrupted at t = 2.998 s\n"


def test_an_interrupted_run_writes_its_figure_and_csv_of_the_samples_taken(tmp_path, capsys, monkeypatch):
    from invpend.scope import read_csv

    sigint_at_sample(monkeypatch, 3000)
    csv, png = tmp_path / "pp.csv", tmp_path / "pp.png"
    assert main([*RUN12, "--csv", str(csv), "--plot", str(png)]) == 130
    assert capsys.readouterr().err == f"invpend: interrupted at t = 2.998 s; the samples taken, to the Ctrl-C: {csv}, {png}\n"
    t = read_csv(csv)["t"]
    assert len(t) == 2999 and t[-1] == pytest.approx(2.998)
    assert png.read_bytes()[:4] == b"\x89PNG"


# ---- across processes: SIGINT sent at times spread over a run

RUN = ["run", "pole_placement", "--duration", "100", "--rrd-every", "10"]  # 20 chunks, ~0.3 s of loop
SAMPLES = 10_001  # 100 s at 1 kHz, every 10th kept


def _start(path):
    return subprocess.Popen([INVPEND, *RUN, "--rrd", str(path)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=QUIET)


def _wait_for_file(proc, path) -> float:
    """When the recording starts: the file exists and has its first bytes (the output check's probe is empty)."""
    while proc.poll() is None:
        try:
            if path.stat().st_size > 0:
                break
        except FileNotFoundError:
            pass
        time.sleep(0.0005)
    return time.perf_counter()


def _interrupt_after(path, delay):
    """Start a run, send SIGINT ``delay`` s after its recording file appears; (exit code, stderr)."""
    t0 = time.perf_counter()
    proc = _start(path)
    t1 = _wait_for_file(proc, path)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    print(f"file after {t1 - t0:.2f} s, SIGINT {delay:.3f} s later, exit {proc.returncode} "
          f"{time.perf_counter() - t1:.2f} s after the file: {err.strip()}")
    return proc.returncode, err


def test_sigint_sent_at_points_spread_over_a_run(tmp_path):
    # How long a run lasts once its file exists: its loop, judging, closing, printing and exit.
    calibration = tmp_path / "whole.rrd"
    proc = _start(calibration)
    appeared = _wait_for_file(proc, calibration)
    _, err = proc.communicate(timeout=60)
    span = time.perf_counter() - appeared
    assert proc.returncode == 0 and err == ""
    check_recording(calibration, cut=False, samples=SAMPLES)

    # Early (as the file appears), through the loop, to the end (judging, the final flush, closing), two
    # at a time, until 10 runs were cut short; the rest only if earlier points landed after the end.
    fractions = [0, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.75, 0.9, 1.0, 0.15, 0.4, 0.5, 0.65, 0.7, 0.8, 0.25, 0.35, 0.55, 0.85]
    cut = complete = tried = 0
    with ThreadPoolExecutor(2) as pool:
        while cut < 10 and tried < len(fractions):
            batch = fractions[tried:tried + max(2, 10 - cut)]
            paths = [tmp_path / f"run{tried + i}.rrd" for i in range(len(batch))]
            outcomes = pool.map(_interrupt_after, paths, [f * span for f in batch])
            tried += len(batch)
            for path, (code, err) in zip(paths, outcomes):
                assert "Traceback" not in err and err.count("\n") <= 1, err
                if (code, err) in ((0, ""), (-signal.SIGINT, ""), (130, "invpend: interrupted\n")):
                    # After the command's work: finished, killed while exiting, or as cli.main returned.
                    check_recording(path, cut=False, samples=SAMPLES)
                    complete += 1
                    continue
                assert code == 130, (code, err)
                m = LINE.match(err.strip())
                assert m and m[3] == str(path), err
                check_recording(path, cut=m[2] == "kept", samples=SAMPLES)
                cut += m[2] == "kept"
                complete += m[2] == "complete"
    print(f"{cut} of {tried} runs cut short, {complete} complete (span {span:.2f} s)")
    assert cut >= 10 and cut + complete == tried


def test_ctrl_c_while_the_outputs_are_written_leaves_no_truncated_file(tmp_path, capsys, monkeypatch):
    """The runs have finished; Ctrl-C comes while the second CSV is written: the first is whole (a header, 501
    samples) and named, the second and the rest are not written (no part of them left), and the line says so."""
    from invpend.trace import Trace

    write = Trace.to_csv
    calls = []

    def interrupted_midway(self, path):
        calls.append(path)
        if len(calls) == 2:
            from invpend.paths import written_whole

            with written_whole(path) as part:
                part.write_text("t [s],x [m]\n")  # a header, then the Ctrl-C
                raise KeyboardInterrupt
        return write(self, path)

    monkeypatch.setattr(Trace, "to_csv", interrupted_midway)
    csv = tmp_path / "v.csv"
    assert main(["run", "lqr_balance", "--duration", "0.5", "--csv", str(csv), "-q"]) == 130
    first, second, third, fourth = (tmp_path / f"v-{d}deg.csv" for d in (2, 5, 10, 15))
    assert capsys.readouterr().err == (f"invpend: interrupted while writing the outputs, after the run had finished; "
                                       f"written: {first}; not written: {second}, {third}, {fourth}\n")
    assert first.read_text().count("\n") == 503 and sorted(p.name for p in tmp_path.iterdir()) == ["v-2deg.csv"]
