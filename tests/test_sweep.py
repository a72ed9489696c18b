"""Sweeps: sampling, the same results on a process pool and on Dask, the files written."""

import csv
from concurrent.futures import ThreadPoolExecutor

import pytest

from invpend import InvpendError, load_plant
from invpend.cli import main
from invpend.sweep import grid_samples, local_executor, parse_grid, parse_vary, run_sweep, samples_for, summarise, wilson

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


class StopAfter:
    """A progress bar whose user presses Ctrl-C after n samples."""

    def __init__(self, n):
        self.n = n

    def update(self, k):
        self.n -= k
        if self.n <= 0:
            raise KeyboardInterrupt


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
    assert summary["influence"][0][0] == "pendulum.mass" and summary["influence"][0][1] > 0


def test_cli_bad_input_exits_2(capsys):
    assert main(["sweep", "pole_placement", "--vary", "pendulum.mass=heavy"]) == 2
    assert main(["sweep", "pole_placement"]) == 2
    assert capsys.readouterr().err.count("invpend: error:") == 2
