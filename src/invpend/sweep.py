"""Robustness sweeps: a scenario's controller, designed once on the nominal plant, on perturbed physics.

``invpend sweep SCENARIO --vary FIELD=SPEC ... --samples N`` draws plant
parameters by Latin hypercube (``scipy.stats.qmc``, seeded), or lays a 1-D
or 2-D ``--grid``, runs each sample through a ``concurrent.futures``
executor — a local process pool, or a Dask cluster's executor — and writes
one CSV row per sample and a summary.

Samples are drawn by :mod:`invpend.sampling` (the SPEC forms are there),
judged with the scenario's spec, summarised by :mod:`invpend.sweep_stats`.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import math
import signal
import threading
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path

from invpend.errors import InvpendError
from invpend.params import Plant, PlantError, load_plant, plant_reason
from invpend.sampling import Sample
from invpend.catalogue import load_scenario
from invpend.runner import holds, judge, simulate

__all__ = ["OUTPUTS", "SampleFailed", "check_out_folder", "dask_executor", "evaluate", "evaluate_on", "invalid_row", "judged_row",
           "local_executor", "make_out_folder", "record_worst", "run_sweep", "write_rows"]

OUTPUTS = ("results.csv", "summary.txt", "scatter.png", "worst.rrd")
"""The files a sweep writes into its folder."""


class SampleFailed(InvpendError):
    """A sample raised: the sweep stopped. ``rows`` holds the samples finished before."""

    def __init__(self, rows: list[dict], sample: "Sample", error: BaseException):
        self.rows, self.sample, self.error = rows, sample, error
        values = ", ".join(f"{k} = {v:g}" for k, v in sample.values.items())
        what = str(error) if isinstance(error, InvpendError) else f"{type(error).__name__}: {error}"
        super().__init__(f"sample #{sample.index} ({values}) failed: {' '.join(what.split())}")


@functools.lru_cache(maxsize=8)
def scenario_for_samples(name: str, duration: float | None):
    """The scenario as a sweep runs it: its first variant, without checks, findings or reports (cached per process)."""
    sc = load_scenario(name)
    if sc.variants:  # a sweep runs the first variant
        sc = replace(sc, **dict(sc.variants[0].changes), variants=())
    sc = replace(sc, checks=None, findings=None, report=None)
    return sc if duration is None else replace(sc, duration=duration)


def judged_on(sc) -> list[str]:
    """The spec's bounded figures a sweep judges each sample on, besides completion (the ``sample_checks``' rows
    come on top, known only from a run)."""
    from invpend.metrics import FIGURES

    return [r.name for r in sc.spec.check(dict.fromkeys(FIGURES, 0.0)) if r.limit is not None and r.name != "completed"]


def _plant(plant: str | Plant) -> Plant:
    """The nominal plant: given, or loaded from a shipped name or file (once per process)."""
    return plant if isinstance(plant, Plant) else _load_plant(plant)


@functools.lru_cache(maxsize=8)
def _load_plant(name_or_path: str) -> Plant:
    return load_plant(name_or_path)


_ONE_AT_A_TIME = threading.Lock()
"""A process steps one sample at a time: MuJoCo's control callback is process-wide, and a design's
linearisation steps MuJoCo too (a Dask worker runs tasks on several threads)."""


def evaluate(scenario: str, plant: str | Plant, sample: Sample, duration: float | None = None) -> dict:
    """Run one sample (in a worker): the scenario designed on the nominal plant, run on the perturbed one.

    Returns the sample's row: index, seed, the varied values, pass/fail, valid and why not, and every
    figure. A sample the plant refuses (a value outside its physical range) is not run: its row has
    ``valid = False`` and the reason. The loop takes the compiled path when it can (numba is loaded
    once per process for it): the same trace as the Python path, about three times faster.
    """
    from invpend import kernels

    kernels.preload()  # every sample's loop can then take it
    with _ONE_AT_A_TIME:
        return evaluate_on(scenario_for_samples(scenario, duration), _plant(plant), sample)


def evaluate_on(sc, nominal: Plant, sample: Sample) -> dict:
    """One sample's row, as :func:`evaluate`, for a scenario object as a sweep runs it and its nominal plant."""
    sc = replace(sc, seed=sample.seed)
    try:
        perturbed = nominal.with_values(sample.values)
    except PlantError as exc:
        return invalid_row(sample, plant_reason(exc, nominal))
    trace, *_ = simulate(sc, perturbed, design_plant=nominal)
    return judged_row(sc, sample, trace)


def invalid_row(sample: Sample, reason: str) -> dict:
    """The row of a sample that is not run (a value outside the plant's physical range)."""
    return {"index": sample.index, "seed": sample.seed, **sample.values, "passed": False, "valid": False,
            "invalid_reason": reason, "stop_reason": ""}


def spec_margin(row, expected_to_fail=()) -> float:
    """How far a judged row is inside its limit, relative to the limit [-]: > 0 passes, < 0 fails (−inf: unmeasured).
    A row in ``expected_to_fail`` (a scenario that reproduces a failure) has its margin beyond the limit instead."""
    value, limit = row.value, row.limit
    if not math.isfinite(value):
        reproduced = row.name in expected_to_fail and math.isinf(value) and not row.passed  # "never" settles
        return math.inf if reproduced else -math.inf
    scale = abs(limit) if limit else 1.0
    inside = (value - limit) / scale if row.at_least else (limit - value) / scale
    return -inside if row.name in expected_to_fail else inside


def _has_margin(row, trace, expected_to_fail=()) -> bool:
    """False for a row that holds by construction when it passes: completion (yes or no; a failure is −100 %),
    the applied input's peak against a limit the clamp already keeps (0 % whenever the input saturates), and a
    row marked ``guaranteed``."""
    if not row.passed or row.name in expected_to_fail:
        return True
    return not row.guaranteed and row.name != "completed" and not (row.name == "u_peak_applied"
                                                                   and row.limit >= trace.input_limit)


def sample_judged(sc, trace) -> tuple[dict[str, float], list]:
    """A sample's figures and rows: the spec's (:func:`invpend.runner.judge`) and its ``sample_checks``', with the
    checks' values among the figures."""
    values, rows = judge(sc, trace)
    if sc.sample_checks is None:
        return values, rows
    checked = sc.sample_checks(trace.plant, trace)
    return {**values, **{r.name: r.value for r in checked}}, rows + checked


def judged_row(sc, sample: Sample, trace) -> dict:
    """The row of a sample that ran: its trace judged with the scenario's spec (every figure) and its
    ``sample_checks`` (their values too), its smallest margin (:func:`spec_margin`) and the row it is on,
    and the rows it fails ("; " between them)."""
    values, rows = sample_judged(sc, trace)
    bounded, expected = [r for r in rows if r.limit is not None], set(sc.expect_fail)

    def margin(row):
        return spec_margin(row, expected)

    closest = min((r for r in bounded if _has_margin(r, trace, expected)), key=margin, default=None)
    return {"index": sample.index, "seed": sample.seed, **sample.values,
            "passed": all(holds(r, expected) for r in rows),
            "valid": True, "invalid_reason": "", "stop_reason": trace.stop_reason or "",
            "margin": math.inf if closest is None else margin(closest),
            "margin_on": "" if closest is None else closest.name,
            "failed_on": "; ".join(r.name for r in bounded if not holds(r, expected)), **values}


def run_sweep(scenario: str, plant: str | Plant, samples: list[Sample], executor: Executor, *, duration: float | None = None,
              progress=None) -> tuple[list[dict], bool]:
    """Run every sample on ``executor``; returns (rows in sample order, interrupted).

    Ctrl-C stops the sweep: the samples finished so far are returned.

    Raises:
        SampleFailed: a sample raised; the sweep stopped, and the samples finished so far are its ``rows``.
    """
    futures = {executor.submit(evaluate, scenario, plant, s, duration): s for s in samples}
    interrupted = False
    try:
        for future in as_completed(futures):
            if future.exception() is not None:
                _cancel(futures)
                raise SampleFailed(_finished(futures), futures[future], future.exception())
            if progress is not None:
                progress.update(1)
    except KeyboardInterrupt:
        interrupted = True
        _cancel(futures)
    return _finished(futures), interrupted


@contextlib.contextmanager
def later_interrupts_ignored():
    """A block in which the first Ctrl-C raises KeyboardInterrupt as usual and every later one is ignored: the
    sweep stops on the first and then writes what finished without a second (a user's, or ``timeout``'s, which
    signals the process and then its group) cutting that short. The old handler is back after the block."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGINT)

    def first(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, first if old is signal.default_int_handler else old)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _cancel(futures) -> None:
    for f in futures:
        f.cancel()


def _finished(futures) -> list[dict]:
    """The rows of the samples that finished, in sample order."""
    rows = [f.result() for f in futures if f.done() and not f.cancelled() and f.exception() is None]
    return sorted(rows, key=lambda r: r["index"])


def local_executor(workers: int | None) -> ProcessPoolExecutor:
    """One process per core by default; each loads MuJoCo and the scenario once.

    The workers' BLAS runs single-threaded (as Dask's workers do; the
    setting is made when ``invpend`` is imported, and inherited): the matrices
    here are 4×4, and a BLAS thread pool per worker only makes the workers
    fight over the cores.
    """
    import multiprocessing

    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_ignore_interrupts)


def _ignore_interrupts() -> None:
    """Workers leave Ctrl-C to the parent, which stops the sweep and keeps what finished."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def write_rows(rows: list[dict], path: Path, fields: list[str]) -> None:
    """One CSV row per sample (an invalid sample's figures are left empty); with no rows, the header of the
    columns every row begins with (``fields``: the varied plant fields)."""
    keys = list(dict.fromkeys(k for r in rows for k in r)) or ["index", "seed", *fields, "passed", "valid"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys, restval="")
        writer.writeheader()
        writer.writerows(rows)


def check_out_folder(out: Path, force: bool) -> None:
    """Refuse an output folder that is a file, or that holds an earlier sweep's results (unless ``force``)."""
    if out.exists() and not out.is_dir():
        raise InvpendError(f"--out {out}: is a file, not a folder")
    earlier = [f for f in OUTPUTS if (out / f).exists()]
    if earlier and not force:
        raise InvpendError(f"{out}: holds an earlier sweep's results ({', '.join(earlier)}); "
                           "refusing to overwrite them (use --force, or --out for another folder)")
    parent = next((p for p in (out, *out.parents) if p.exists()), Path("."))
    if not parent.is_dir():
        raise InvpendError(f"--out {out}: cannot create the folder: {parent} is a file")


def make_out_folder(out: Path) -> None:
    """Create the output folder and prove it can be written, before any sample runs."""
    import tempfile

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvpendError(f"--out {out}: cannot create the folder: {exc.strerror}") from None
    try:
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise InvpendError(f"--out {out}: cannot write in the folder: {exc.strerror}") from None


def dask_executor(address: str, timeout: float):
    """An executor on the Dask scheduler at ``address`` and its ``close``; one line when it cannot be reached."""
    import socket

    try:
        from distributed import Client
        from distributed.comm.addressing import get_address_host_port
    except ImportError:
        raise InvpendError("--dask needs the distributed package: pip install 'invpend[dask]'") from None
    try:
        host, port = get_address_host_port(address)
        if not 0 < port < 65536:
            raise ValueError(f"port {port} is not in 1..65535")
    except ValueError as exc:
        raise InvpendError(f"--dask {address!r}: not a scheduler address ({exc}); expected e.g. tcp://scheduler:8786") \
            from None
    try:  # a plain connection first: fails at once when nothing listens, and leaves no half-made client
        socket.create_connection((host, port), timeout=timeout).close()
        client = Client(address, timeout=timeout)
    except OSError as exc:  # refused, unknown host, timed out (TimeoutError is an OSError)
        why = exc.strerror or str(exc) or type(exc).__name__
        raise InvpendError(f"--dask {address}: no Dask scheduler reached within {timeout:g} s "
                           f"(--dask-timeout): {why}") from None
    return client.get_executor(), client.close


def record_worst(scenario: str, duration: float | None, plant_ref: str | Plant, worst: dict, fields: list[str],
                 path: Path) -> None:
    """Re-run the worst sample (its row; ``fields``: the varied plant fields) here, recorded (the same seed gives
    the same run), with its rows and verdict in the recording's summary."""
    from invpend.record import Recorder  # rerun is imported only here
    from invpend.reports import verdict_markdown

    sc = replace(scenario_for_samples(scenario, duration), seed=worst["seed"])
    nominal = _plant(plant_ref)
    values = {k: worst[k] for k in fields}
    plant = nominal.with_values(values)
    with Recorder(path, overwrite=True) as recorder:
        trace, *_ = simulate(sc, plant, design_plant=nominal, recorder=recorder, label=f"worst #{worst['index']}")
        rows = sample_judged(sc, trace)[1]
        where = ", ".join(f"{k} = {v:.6g}" for k, v in values.items())
        verdict = "PASS" if worst["passed"] else "FAIL"
        recorder.summary(verdict_markdown(rows, trace) + f"\n\n## scenario verdict: {verdict}\n\n"
                         f"- the sweep's worst sample, #{worst['index']}: {where}")
