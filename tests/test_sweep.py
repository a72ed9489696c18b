"""Sweeps: sampling, the same results on a process pool and on Dask, the files written."""

import csv
import math
import re

import numpy as np
import os
import socket
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import StopAfter, interrupt_sweep

from invpend import InvpendError, load_plant, sweep
from invpend.cli import main
from invpend.params import PlantError
from invpend.sampling import grid_samples, parse_grid, parse_vary, samples_for
from invpend.sweep import local_executor, run_sweep
from invpend.sweep_stats import summarise, wilson

Q = load_plant("quanser_ip01")


def test_spec_forms():
    d = parse_vary("pendulum.mass=0.8x..1.2x", Q)
    assert d.kind == "uniform" and d.low == pytest.approx(0.168) and d.high == pytest.approx(0.252)
    assert parse_vary("cart.viscous_friction=0.1..0.3", Q).high == 0.3
    n = parse_vary("pendulum.mass=±10%", Q)
    assert n.kind == "normal" and n.sigma == pytest.approx(0.021) and n.value(0.5) == pytest.approx(0.21)
    assert parse_vary("pendulum.mass=0.1,0.2,0.4", Q).value(0.99) == 0.4
    field, values = parse_grid("pendulum.mass=0.1..0.3:3", Q)
    assert field == "pendulum.mass" and list(values) == pytest.approx([0.1, 0.2, 0.3])
    for bad in ("pendulum.mass", "pendulum.mass=heavy", "pendulum.colour=1..2", "pendulum.mass=2..1"):
        with pytest.raises(InvpendError):
            parse_vary(bad, Q)


def test_latin_hypercube_is_seeded_and_covers_the_range():
    dims = [parse_vary("pendulum.mass=0.5x..2x", Q), parse_vary("cart.mass=±5%", Q)]
    a, b, c = samples_for(dims, 20, seed=3), samples_for(dims, 20, seed=3), samples_for(dims, 20, seed=4)
    assert [s.values for s in a] == [s.values for s in b] != [s.values for s in c]
    masses = sorted(s.values["pendulum.mass"] for s in a)
    # One sample per twentieth of the range: a Latin hypercube's promise.
    edges = [0.105 + k * (0.42 - 0.105) / 20 for k in range(21)]
    assert all(lo <= m < hi for m, lo, hi in zip(masses, edges, edges[1:]))
    assert len(grid_samples([parse_grid("pendulum.mass=0.1..0.3:3", Q), parse_grid("cart.mass=0.4..0.5:2", Q)], 0)) == 6


def test_wilson_interval():
    lo, hi = wilson(48, 50)
    assert 0.86 < lo < 0.96 < hi <= 1.0


def _sweep(executor):
    dims = [parse_vary("pendulum.mass=0.5x..2x", Q)]
    rows, interrupted = run_sweep("pole_placement", "quanser_ip01", samples_for(dims, 4, seed=11), executor, duration=1.0)
    assert not interrupted
    return rows


def test_process_pool_and_dask_give_identical_samples():
    distributed = pytest.importorskip("distributed")
    with local_executor(2) as pool:
        local = _sweep(pool)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            remote = _sweep(client.get_executor())
    assert [repr(r) for r in local] == [repr(r) for r in remote]  # bit-identical, NaN included
    assert len(local) == 4 and all(r["seed"] == 11 + r["index"] for r in local)
    with ThreadPoolExecutor(2) as threads:  # as a default Dask worker runs tasks: two threads in one process
        threaded = _sweep(threads)
    assert [repr(r) for r in threaded] == [repr(r) for r in local]  # one sample at a time, not "already installed"


def test_ctrl_c_keeps_the_finished_samples():
    dims = [parse_vary("pendulum.mass=0.5x..2x", Q)]
    with ThreadPoolExecutor(max_workers=1) as one:  # one at a time: MuJoCo's control callback is process-global
        rows, interrupted = run_sweep("pole_placement", "quanser_ip01", samples_for(dims, 6, seed=1), one,
                                      duration=0.5, progress=StopAfter(2))
    assert interrupted and 2 <= len(rows) < 6


def test_cli_writes_results_summary_scatter_and_worst(tmp_path, capsys):
    out = tmp_path / "sw"
    code = main(["sweep", "pole_placement", "--grid", "pendulum.mass=0.04..0.3:4", "--duration", "6",
                 "--workers", "2", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 1 and "of 4 samples pass" in text and "95 % interval" in text and "worst sample" in text
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and rows[0]["passed"] == "False" and rows[-1]["passed"] == "True"  # 0.04 kg is too light
    assert (out / "scatter.png").stat().st_size > 1000 and (out / "worst.rrd").stat().st_size > 1000
    summary = summarise([{**r, "passed": r["passed"] == "True", "pendulum.mass": float(r["pendulum.mass"])}
                         for r in rows], ["pendulum.mass"])
    assert summary["influence"][0][0] == "pendulum.mass" and summary["influence"][0][1] == 1.0  # 0 % → 100 %
    assert "worst sample #0: pendulum.mass = 0.04; failed: hit the end stop" in text


def test_a_sweep_of_a_scenario_that_reproduces_a_failure_judges_samples_as_run_does(tmp_path, capsys):
    """pole_placement_slow passes `invpend run` by missing its rise and settling times: so does each sample
    whose run misses them, its margin how far beyond the limit the nearest of them lands."""
    out = tmp_path / "slow"
    assert main(["sweep", "pole_placement_slow", "--grid", "pendulum.mass=0.21..0.25:3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "3 of 3 samples pass" in text
    assert "(pole_placement_slow reproduces a failure: a sample passes when cart_rise_time, pendulum_settling_time " \
           "fail" in text
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    for row in rows:
        assert float(row["cart_rise_time"]) > 1.0 and row["failed_on"] == ""
        assert row["margin_on"] == "pendulum_settling_time"
        assert float(row["margin"]) == pytest.approx((float(row["pendulum_settling_time"]) - 5.0) / 5.0)


def _rows(grid, passes):
    return [{"index": i, **point, "passed": passes(point), "valid": True, "margin": 0.0, "failed_on": "",
             "stop_reason": ""} for i, point in enumerate(grid)]


def test_the_influence_sees_failure_at_both_ends_of_a_range():
    """A 1-D grid failing at its lightest and heaviest ends (a correlation reads ~0 there) and a 2-D grid where
    only the first parameter matters: the summary names the parameter that decides, with its pass rates."""
    masses = np.linspace(0.05, 0.6, 12)
    one = summarise(_rows([{"pendulum.mass": m} for m in masses], lambda p: 0.15 < p["pendulum.mass"] < 0.5),
                    ["pendulum.mass"])
    assert one["influence"][0][0] == "pendulum.mass" and one["influence"][0][1] == 1.0
    rates = one["influence"][0][2]
    assert rates[0] < 1 and rates[-1] < 1 and rates.max() == 1.0  # failing at both ends, passing between
    grid = [{"pendulum.mass": m, "cart.viscous_friction": c} for m in masses for c in np.linspace(0, 5, 6)]
    two = summarise(_rows(grid, lambda p: 0.15 < p["pendulum.mass"] < 0.5), ["cart.viscous_friction", "pendulum.mass"])
    assert [f for f, *_ in two["influence"]] == ["pendulum.mass", "cart.viscous_friction"]
    assert two["influence"][1][1] == 0.0  # friction: the same pass rate everywhere


def test_the_worst_sample_is_the_one_with_the_smallest_spec_margin():
    rows = [{"index": 0, "passed": True, "valid": True, "margin": 0.4, "final_theta": 1e-12},
            {"index": 1, "passed": True, "valid": True, "margin": 0.01, "final_theta": 1e-3},
            {"index": 2, "passed": True, "valid": True, "margin": 0.2, "final_theta": 1e-10}]
    assert summarise(rows, [])["worst"]["index"] == 1
    rows.append({"index": 3, "passed": False, "valid": True, "margin": -0.1, "final_theta": 1e-12})
    assert summarise(rows, [])["worst"]["index"] == 3


def test_the_worst_sample_names_the_row_of_its_margin_and_completion_has_none(capsys, tmp_path, monkeypatch):
    """A completed run's yes/no row (margin 0 by definition) is not what the worst sample is closest on."""
    _threads(monkeypatch)
    out = tmp_path / "sw"
    main(["sweep", "pole_placement", "--grid", "pendulum.mass=0.2..0.25:3", "--no-batch", "--out", str(out)])
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert "completed" not in {r["margin_on"] for r in rows} and all(float(r["margin"]) != 0 for r in rows)
    worst = min(rows, key=lambda r: float(r["margin"]))
    line = next(s for s in (out / "summary.txt").read_text().splitlines() if s.startswith("worst sample"))
    assert line.startswith(f"worst sample #{worst['index']}:") and f"on {worst['margin_on']})" in line


def test_samples_as_bad_as_the_worst_are_counted():
    rows = [{"index": i, "passed": True, "valid": True, "margin": 0.1} for i in range(3)]
    assert summarise(rows, [])["worst_ties"] == 3 and summarise(rows[:1], [])["worst_ties"] == 1


def test_cli_bad_input_exits_2(capsys):
    assert main(["sweep", "pole_placement", "--vary", "pendulum.mass=heavy"]) == 2
    assert main(["sweep", "pole_placement"]) == 2
    assert main(["sweep", "pole_placement", "--vary", "pendulum.mass=±10%", "--grid", "cart.mass=0.4..0.5:3"]) == 2
    assert main(["sweep", "pole_placement", "--grid", "cart.mass=0.4..0.5:3", "--samples", "7"]) == 2
    assert main(["sweep", "pole_placement", "--grid", "pendulum.mass=0.3..0.1:3"]) == 2
    assert capsys.readouterr().err == (
        "invpend: error: --vary 'pendulum.mass=heavy': SPEC must be a..b, 0.8x..1.2x, ±10%, ±0.02 or a list a,b,c\n"
        "invpend: error: sweep: give --vary FIELD=SPEC ... (random samples) or --grid FIELD=a..b:n (a grid)\n"
        "invpend: error: sweep: --vary (random samples) and --grid (a grid) do not mix; give one or the other\n"
        "invpend: error: --samples 7: a --grid makes its own samples (the product of its counts); "
        "give --samples with --vary\n"
        "invpend: error: --grid 'pendulum.mass=0.3..0.1:3': the range must run from low to high\n")


@pytest.mark.parametrize("option, value, expected", [
    ("--workers", "0", "argument --workers: must be >= 1, got '0'"),
    ("--workers", "-2", "argument --workers: must be >= 1, got '-2'"),
    ("--samples", "0", "argument --samples: must be >= 1, got '0'"),
    ("--seed", "-1", "argument --seed: must be >= 0, got '-1'"),
    ("--duration", "inf", "argument --duration: must be a finite number, got 'inf'"),
    ("--dask-timeout", "0", "argument --dask-timeout: must be > 0, got '0'"),
])
def test_unusable_numbers_are_refused(capsys, option, value, expected):
    with pytest.raises(SystemExit) as stop:  # argparse's own errors exit from inside parse_args
        main(["sweep", "pole_placement", "--vary", "pendulum.mass=±10%", option, value])
    assert stop.value.code == 2
    assert capsys.readouterr().err == f"invpend sweep: error: {expected}\n"


def _plant_says(field, value):
    """What the plant itself says about ``field = value`` (its wording and range, after the file name)."""
    with pytest.raises(PlantError) as refused:
        Q.with_values({field: value})
    return field + ": " + str(refused.value).rpartition(f"{field}: ")[2]


@pytest.mark.parametrize("args, expected", [
    (["--vary", "pendulum.mass=±10%", "--vary", "pendulum.mass=0.1..0.3"],
     "--vary 'pendulum.mass=0.1..0.3': pendulum.mass is already varied by --vary 'pendulum.mass=±10%'; "
     "give each field once"),
    (["--grid", "pendulum.mass=0.1..0.3:3", "--grid", "pendulum.mass=0.2..0.4:3"],
     "--grid 'pendulum.mass=0.2..0.4:3': pendulum.mass is already varied by --grid 'pendulum.mass=0.1..0.3:3'; "
     "give each field once"),
    (["--vary", "cart.mass=±5%", "--grid", " cart.mass=0.4..0.5:2"],
     "--grid ' cart.mass=0.4..0.5:2': cart.mass is already varied by --vary 'cart.mass=±5%'; give each field once"),
    (["--vary", "pendulum.colour=1..2"], "--vary 'pendulum.colour=1..2': no plant field 'pendulum.colour' in {path}"),
    (["--grid", "motor.colour=1..2:3"], "--grid 'motor.colour=1..2:3': no plant field 'motor.colour' in {path}"),
    (["--vary", "pendulum.mass=-0.5x..2x"],
     "--vary 'pendulum.mass=-0.5x..2x': the low end -0.105 is outside the physical range ({m1})"),
    (["--vary", "pendulum.mass=0.1,0.2,-0.3"],
     "--vary 'pendulum.mass=0.1,0.2,-0.3': the value -0.3 is outside the physical range ({m2})"),
    (["--grid", "pendulum.mass=-0.1..0.3:5"],
     "--grid 'pendulum.mass=-0.1..0.3:5': the grid point -0.1 is outside the physical range ({m3})"),
    (["--vary", "cart.viscous_friction=0.5x..2x"],
     "--vary 'cart.viscous_friction=0.5x..2x': the nominal cart.viscous_friction is 0, so a relative range is "
     "empty; give an absolute one, e.g. 0.1..0.3"),
    (["--vary", "pendulum.mass=±5%", "--dask-timeout", "2"],
     "--dask-timeout 2: waits for a Dask scheduler; give --dask ADDRESS with it"),
    (["--vary", "pendulum.mass=±5%", "--dask", "tcp://127.0.0.1:1", "--workers", "7"],
     "--workers 7: with --dask the scheduler's workers run the samples (as many as were started); give --workers "
     "without --dask"),
])
def test_bad_specs_are_refused_before_any_sample_runs(tmp_path, capsys, args, expected):
    out = tmp_path / "sw"
    assert main(["sweep", "pole_placement", *args, "--out", str(out)]) == 2
    expected = expected.format(path=Q.path, m1=_plant_says("pendulum.mass", -0.105),
                               m2=_plant_says("pendulum.mass", -0.3), m3=_plant_says("pendulum.mass", -0.1))
    assert capsys.readouterr().err == f"invpend: error: {expected}\n"
    assert not out.exists()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address, expected", [
    ("tcp://127.0.0.1:{port}", "--dask tcp://127.0.0.1:{port}: no Dask scheduler reached within 1 s (--dask-timeout): "
                               "Connection refused"),
    ("nonsense::", "--dask 'nonsense::': not a scheduler address (invalid address 'nonsense::'; maybe: ipv6 needs "
                   "brackets like [::1]); expected e.g. tcp://scheduler:8786"),
    ("tcp://127.0.0.1:99999", "--dask 'tcp://127.0.0.1:99999': not a scheduler address (port 99999 is not in "
                              "1..65535); expected e.g. tcp://scheduler:8786"),
])
def test_unreachable_or_malformed_dask_address_is_one_line(tmp_path, capsys, address, expected):
    pytest.importorskip("distributed")
    port = _free_port()  # nothing listens on it
    out = tmp_path / "sw"
    start = time.monotonic()
    assert main(["sweep", "pole_placement", "--vary", "pendulum.mass=±10%", "--dask", address.format(port=port),
                 "--dask-timeout", "1", "--out", str(out)]) == 2
    assert time.monotonic() - start < 10
    assert capsys.readouterr().err == f"invpend: error: {expected.format(port=port)}\n"
    assert not out.exists()


def _threads(monkeypatch):
    """Samples one at a time in this process when on the pool (fast; MuJoCo's control callback is process-global)."""
    monkeypatch.setattr(sweep, "local_executor", lambda workers: ThreadPoolExecutor(max_workers=1))


def test_earlier_results_are_kept_unless_forced(tmp_path, capsys, monkeypatch):
    _threads(monkeypatch)
    out = tmp_path / "sw"
    out.mkdir()
    (out / "results.csv").write_text("earlier\n")
    args = ["sweep", "pole_placement", "--grid", "pendulum.mass=0.2..0.3:2", "--duration", "0.5", "--out", str(out)]
    assert main(args) == 2
    assert capsys.readouterr().err == (f"invpend: error: {out}: holds an earlier sweep's results (results.csv); "
                                       "refusing to overwrite them (use --force, or --out for another folder)\n")
    assert (out / "results.csv").read_text() == "earlier\n"
    assert main(args + ["--force"]) == 1  # 0.5 s is too short for the spec: every sample fails
    assert (out / "results.csv").read_text().startswith("index,seed,pendulum.mass,passed,valid,invalid_reason")


def test_help_names_the_default_folder_and_force(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default sweep-SCENARIO); a folder holding an earlier sweep's results is refused unless --force" in text


def test_an_output_folder_that_cannot_be_written_is_refused_first(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    cases = [(tmp_path / "file", f"--out {tmp_path / 'file'}: is a file, not a folder"),
             (tmp_path / "file" / "sw", f"--out {tmp_path / 'file' / 'sw'}: cannot create the folder: "
                                        f"{tmp_path / 'file'} is a file")]
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        cases.append((locked, f"--out {locked}: cannot write in the folder: Permission denied"))
    elif os.path.isdir("/sys"):
        try:  # root writes everywhere but in pseudo file systems
            tempfile.TemporaryFile(dir="/sys").close()
        except OSError:
            cases.append((Path("/sys"), "--out /sys: cannot write in the folder: Permission denied"))
    for out, expected in cases:
        assert main(["sweep", "pole_placement", "--vary", "pendulum.mass=±10%", "--out", str(out)]) == 2
        assert capsys.readouterr().err == f"invpend: error: {expected}\n"


def test_samples_outside_the_physical_range_are_counted_invalid(tmp_path, capsys):
    """±100 %: one sample in eight has a negative mass. It is not run, and the others are (batched, on 1 thread)."""
    out = tmp_path / "sw"
    assert main(["sweep", "pole_placement", "--vary", "pendulum.mass=±100%", "--samples", "8", "--duration", "0.5",
                 "--workers", "1", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    lines = captured.out.splitlines()
    assert lines[0].startswith("pole_placement on Quanser IP01, long pendulum (seed 000): 0 of 7 valid samples pass")
    assert lines[1] == ("invalid: 1 sample outside the plant's physical range, not run and not counted in the pass "
                        "rate (valid = False in results.csv, with the reason)")
    assert "verdict: FAIL (0 of 7 valid samples pass; 1 invalid, not counted)" in lines  # one total, as the first line
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    bad = [r for r in rows if r["valid"] == "False"]
    assert len(bad) == 1 and float(bad[0]["pendulum.mass"]) < 0 and bad[0]["completed"] == ""
    assert bad[0]["invalid_reason"] == _plant_says("pendulum.mass", float(bad[0]["pendulum.mass"]))
    assert (out / "worst.rrd").exists()


def test_a_failing_sample_keeps_the_finished_ones(tmp_path, capsys, monkeypatch):
    _threads(monkeypatch)
    real = sweep.evaluate

    def evaluate(scenario, plant, sample, duration=None):
        if sample.index == 3:  # the last: an earlier one would race the samples after it (they may finish first)
            raise RuntimeError("the solver fell over")
        return real(scenario, plant, sample, duration)

    monkeypatch.setattr(sweep, "evaluate", evaluate)
    out = tmp_path / "sw"
    assert main(["sweep", "pole_placement", "--grid", "pendulum.mass=0.1..0.4:4", "--duration", "0.5", "--no-batch",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == (
        "invpend: error: sample #3 (pendulum.mass = 0.4) failed: RuntimeError: the solver fell over; the sweep "
        f"stopped, 3 finished samples written to {out / 'results.csv'}")
    assert "Traceback" not in err
    with (out / "results.csv").open() as fh:
        assert [r["index"] for r in csv.DictReader(fh)] == ["0", "1", "2"]
    assert (out / "summary.txt").exists() and not (out / "worst.rrd").exists()


@pytest.mark.parametrize("again", [(), (0.01, 0.04, 0.1)], ids=["once", "four times"])
def test_ctrl_c_writes_what_finished_and_exits_130(tmp_path, again):
    """SIGINT to a sweep on the pool (a subprocess, as from a terminal): exit 130, one line, the finished rows written.
    Ctrl-C pressed again while it stops (or `timeout`, which signals the process, then its group) changes nothing:
    it cut the writing short, and every finished sample was lost.

    The batched sweep's Ctrl-C is tested in test_batch.py.
    """
    out = tmp_path / "sw"
    code, stdout, err, finished = interrupt_sweep(["pole_placement", "--vary", "pendulum.mass=0.5x..2x", "--duration", "5",
                                                   "--workers", "1", "--no-batch"], 200, rb"\b([3-9]|\d\d+)", out, again)
    assert code == 130 and "Traceback" not in err
    assert 3 <= finished < 200
    with (out / "results.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == finished
    assert f"stopped: {finished} of 200 samples finished (written)" in stdout
    assert f"verdict: INCOMPLETE ({finished} of {finished} samples pass; {finished} of 200 ran)" in stdout


def test_the_summary_names_the_variant_a_sweep_runs(tmp_path, capsys):
    """lqr_balance has variants (2°, 5°, ...): a sweep runs the first, and says so."""
    main(["sweep", "lqr_balance", "--grid", "pendulum.mass=0.07..0.09:2", "--duration", "0.5", "--out", str(tmp_path / "s")])
    lines = (tmp_path / "s" / "summary.txt").read_text(encoding="utf-8").splitlines()
    assert lines[1] == "(its first variant, '2°': a sweep runs one variant of a scenario)"


def test_a_sweep_judges_the_checks_one_run_decides_and_records_the_worst(tmp_path):
    """tracking_integral's verdict is its checks (its spec is informative): a sample is judged on |x − r| at the end
    of each stretch; 12 s end one second into the square wave, a stretch left 45 % of its step off."""
    out = tmp_path / "tracking"
    assert main(["sweep", "tracking_integral", "--vary", "pendulum.mass=±5%", "--samples", "2", "--duration", "12",
                 "--out", str(out), "-q"]) == 1
    with (out / "results.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    stretch = "r = +0.25 m until t = 12.0 s: |x − r| / step"
    for row in rows:
        assert row["passed"] == "False" and row["margin_on"] == stretch and float(row[stretch]) > 0.4
        assert row["failed_on"].split("; ") == [stretch]
    assert (out / "worst.rrd").stat().st_size > 0  # re-run from the varied fields alone, not the check columns
    worst = next(line for line in (out / "summary.txt").read_text(encoding="utf-8").splitlines()
                 if line.startswith("worst sample"))
    assert worst.startswith("worst sample #") and worst.split(": ", 1)[1].startswith("pendulum.mass = ")
    assert worst.split("; ", 1)[0].count(" = ") == 1  # the varied field alone, not the check columns with a dot


def test_samples_that_share_an_unmeasured_worst_margin_are_counted(tmp_path):
    from invpend.reports import sweep_summary_lines

    rows = [{"index": i, "seed": i, "pendulum.mass": 0.2 + i / 100, "passed": False, "valid": True, "stop_reason": "",
             "margin": -math.inf, "margin_on": "caught", "failed_on": "caught"} for i in range(3)]
    *_, line, how = sweep_summary_lines("swingup", Q, summarise(rows, ["pendulum.mass"]), False, 3)
    assert line == "worst sample #0: pendulum.mass = 0.2; failed: on caught (3 samples share it, this is the first)"
    assert how.startswith("  (its run is worst.rrd: each sample runs the design made for the nominal plant")


def test_a_swingup_sample_that_is_not_caught_fails():
    row = sweep.evaluate("swingup", "quanser_ip01", samples_for([parse_vary("pendulum.mass=±1%", Q)], 1, 0)[0], 3.0)
    assert row["completed"] == 1.0 and row["passed"] is False
    assert row["caught (last switch to balance) at"] == float("inf")
    assert row["failed_on"].startswith("caught (last switch to balance) at; max |θ| from 5 s after the catch")


def test_a_sweep_of_a_scenario_with_nothing_to_judge_says_so(tmp_path):
    with pytest.warns(UserWarning, match="^sweep: open_loop_step bounds none of a run's figures and has no per-sample "
                      r"checks \(its verdict needs whole campaigns\): a sample passes when its run completes$"):
        assert main(["sweep", "open_loop_step", "--vary", "pendulum.mass=±5%", "--samples", "2", "--out",
                     str(tmp_path / "o"), "-q"]) == 0


def test_a_balance_window_past_the_runs_end_is_not_measured_and_a_late_catch_says_so():
    from dataclasses import replace

    from invpend.catalogue import load_scenario
    from invpend.runner import simulate

    sc = sweep.scenario_for_samples("swingup", None)
    check = load_scenario("swingup").checks
    trace, controller, *_ = simulate(sc, Q)
    caught = check.catch_time(trace)
    short, controller, *_ = simulate(replace(sc, duration=round(caught + 2.0, 3)), Q)
    rows = {r.name: r for r in check.margins(Q, short)}
    assert rows["caught (last switch to balance) at"].passed
    late = [rows[f"max |{v}| from 5 s after the catch"] for v in ("θ", "x")]
    assert all(np.isnan(r.value) and not r.passed for r in late)  # not measured: the window begins after the end
    strict = replace(check, deadline=caught - 0.5)
    assert f"caught late, at {caught:.2f} s (the deadline is {caught - 0.5:g} s)" in strict.budget(Q, short, controller)


def test_a_sweep_stopped_before_any_sample_finished_writes_a_header_and_no_dangling_line(tmp_path):
    from invpend.reports import sweep_summary_lines
    from invpend.sweep import write_rows

    write_rows([], tmp_path / "results.csv", ["pendulum.mass"])
    assert (tmp_path / "results.csv").read_text(encoding="utf-8") == "index,seed,pendulum.mass,passed,valid\n"
    lines = sweep_summary_lines("pole_placement", Q, summarise([], ["pendulum.mass"]), True, 40)
    assert lines == ["pole_placement on Quanser IP01, long pendulum (seed 000): no valid samples",
                     "stopped: 0 of 40 samples finished (written)"]


def test_a_json_naming_one_of_the_sweeps_files_is_refused(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", "pole_placement", "--vary", "pendulum.mass=0.9x..1.1x", "--samples", "3", "--out", str(out),
                 "--json", str(out / "results.csv")]) == 2
    assert capsys.readouterr().err == (f"invpend: error: --json {out / 'results.csv'}: is also the file of the "
                                       f"sweep's {out / 'results.csv'}; give each output its own file\n")
    assert not out.exists()


def test_the_summary_gives_units_and_says_when_a_parameter_has_fewer_bins(tmp_path, capsys):
    """A grid of 4 values has 4 bins, and says so; the spreads carry their units."""
    out = tmp_path / "g"
    main(["sweep", "pole_placement", "--grid", "cart.viscous_friction=0..10:4", "--duration", "2", "--out", str(out)])
    text = (out / "summary.txt").read_text()
    assert re.search(r"cart\.viscous_friction( \d+%){4} \(4 bins\)", text)
    assert re.search(r"x_peak +min \S+ m  median \S+ m  max \S+ m", text)
    assert re.search(r"u_peak_commanded +min \S+ V  median", text)


def test_a_row_the_clamp_guarantees_is_not_the_worst_samples_margin():
    """swingup's "largest |u| applied / limit" is 1 whenever the input saturates: it ranks nothing."""
    from dataclasses import replace

    from invpend import sim
    from invpend.catalogue import load_scenario
    from invpend.metrics import Row
    from invpend.recipes import LQR
    from invpend.sampling import Sample

    plant = load_plant("quanser_ip01")
    trace = sim.run(plant, LQR()(plant, 1e-3, 6.0), x0=[0, 0.05, 0, 0], duration=0.1)
    clamp = Row.bound("largest |u| applied / limit", 1.0, 1.0, guaranteed=True)
    track = Row.bound("largest |x| / (travel/2)", 0.5, 0.9)
    sc = replace(load_scenario("pole_placement"), sample_checks=lambda plant, tr: [clamp, track])
    row = sweep.judged_row(sc, Sample(0, {}, 0), trace)
    assert row["margin_on"] != clamp.name


def test_a_sweep_of_kt_alone_says_mujoco_runs_one_motor_constant(tmp_path, capsys):
    """MuJoCo's dcmotor has one K = √(Kt·Ke): a sweep varying Kt alone runs other motors than its rows name, and
    says so in one warning line."""
    with pytest.warns(UserWarning, match=r"sweep: MuJoCo's dcmotor uses one motor constant K = √\(Kt·Ke\)"):
        main(["sweep", "lqr_balance", "--vary", "motor.torque_constant=0.8x..1.2x", "--samples", "2",
              "--duration", "1", "--out", str(tmp_path / "kt")])


def test_the_worst_samples_recording_carries_its_verdict(tmp_path):
    """worst.rrd's summary holds the sample's rows and verdict: its figure (plot worst.rrd) says FAIL as its row."""
    from invpend.scope import read_scope_data

    out = tmp_path / "w"
    main(["sweep", "pole_placement", "--grid", "pendulum.mass=0.04..0.3:2", "--duration", "3", "--out", str(out)])
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    worst = min(rows, key=lambda r: float(r["margin"]))
    _, title, verdict = read_scope_data(out / "worst.rrd")
    assert title.endswith(f"worst #{worst['index']}") and verdict == ("PASS" if worst["passed"] == "True" else "FAIL")


def test_a_sweep_that_finishes_no_sample_leaves_an_earlier_sweeps_results_alone(tmp_path, capsys, monkeypatch):
    """--force into a folder of results, then a bad --duration (refused up front) or a sample that fails at once:
    the earlier files stay as they were, and a folder the failed sweep made is removed again."""
    out = tmp_path / "sw"
    grid = ["--grid", "pendulum.mass=0.2..0.22:2"]
    assert main(["sweep", "pole_placement", *grid, "--duration", "1", "--out", str(out)]) == 1  # too short to settle
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["sweep", "pole_placement", *grid, "--duration", "1.0005", "--force", "--out", str(out)]) == 2
    assert capsys.readouterr().err.endswith("invpend: error: --duration 1.0005 s is not a whole number of 0.001 s "
                                            "control periods\n")
    _threads(monkeypatch)

    def evaluate(scenario, plant, sample, duration=None):
        raise RuntimeError("the solver fell over")

    monkeypatch.setattr(sweep, "evaluate", evaluate)
    assert main(["sweep", "pole_placement", *grid, "--no-batch", "--force", "--out", str(out)]) == 2
    assert capsys.readouterr().err.endswith("failed: RuntimeError: the solver fell over; the sweep stopped before any "
                                            f"sample finished: nothing written; {out} is as it was\n")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    fresh = tmp_path / "fresh"
    assert main(["sweep", "pole_placement", *grid, "--no-batch", "--out", str(fresh)]) == 2
    assert not fresh.exists()


def test_the_scatter_labels_a_force_drives_input_as_a_command(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from invpend.plots import scatter_png

    drawn = []
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: drawn.append(self))
    rows = [{"index": i, "valid": True, "passed": True, "pendulum.mass": m, "u_peak_applied": 2.0 + i}
            for i, m in enumerate((0.2, 0.3))]
    for unit, label in (("", "u_peak_applied [command]"), ("V", "u_peak_applied [V]")):
        scatter_png(rows, "pendulum.mass", None, tmp_path / "s.png", limits={"u_peak_applied": (5.0, False)},
                    input_unit=unit)
        assert drawn[-1].axes[0].get_ylabel() == label


def test_a_sweep_whose_every_vary_is_a_list_warns_that_its_samples_repeat(tmp_path, capsys):
    """--vary pendulum.mass=0.1,0.2,0.3 with 10 samples: three plants, each run three or four times, counted as
    ten by the pass rate's interval; said, once."""
    from invpend.cli import main

    args = ["sweep", "pole_placement", "--vary", "pendulum.mass=0.1,0.2,0.3", "--duration", "1"]
    with pytest.warns(UserWarning) as caught:
        main(args + ["--samples", "10", "--out", str(tmp_path / "s")])
    said = [str(w.message) for w in caught if "every --vary is a list" in str(w.message)]
    assert len(said) == 1 and "3 combinations in all: the 10 samples repeat them" in said[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        main(args + ["--samples", "3", "--out", str(tmp_path / "t")])
    assert not [w for w in caught if "every --vary is a list" in str(w.message)]
