"""Robustness sweeps: a scenario's controller, designed once on the nominal plant, on perturbed physics.

``invpend sweep SCENARIO --vary FIELD=SPEC ... --samples N`` draws plant
parameters by Latin hypercube (``scipy.stats.qmc``, seeded), or lays a 1-D
or 2-D ``--grid``, runs each sample through a ``concurrent.futures``
executor — a local process pool, or a Dask cluster's executor — and writes
one CSV row per sample and a summary.

SPEC forms (relative to the nominal value where marked ``x`` or ``%``):

==================  =====================================================
``0.8x..1.2x``      uniform between 0.8 and 1.2 times the nominal value
``0.1..0.3``        uniform between two absolute values
``±10%``            normal, one sigma 10 % of the nominal value
``±0.02``           normal, one sigma 0.02 (absolute)
``0.1,0.2,0.4``     one of the listed values
==================  =====================================================

Each sample gets its own noise seed, ``seed + index``, so a sweep is
reproducible and the same whether run locally or on a cluster.

A spec is refused before any sample runs when its field is unknown, given
twice, or when a range's end, a listed value or a grid point lies outside the
field's physical range. A normal distribution can reach any value: its
samples that fall outside the physical range are not run but written as
*invalid* rows (``valid = False`` with the reason) and left out of the pass
rate. Finished
samples are always written, also when a later sample fails or the sweep is
interrupted.
"""

from __future__ import annotations

import csv
import functools
import math
import re
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.stats import qmc

from invpend.errors import Interrupted, InvpendError
from invpend.params import Plant, PlantError, load_plant
from invpend.scenario import judge, load_scenario, simulate

__all__ = ["Dimension", "Sample", "parse_grid", "parse_vary", "run_sweep", "samples_for", "summarise"]

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
MAX_SAMPLES = 1_000_000
"""Largest number of samples one sweep runs (more would not fit in memory before it started)."""
OUTPUTS = ("results.csv", "summary.txt", "scatter.png", "worst.rrd")
"""The files a sweep writes into its folder."""


class SampleFailed(InvpendError):
    """A sample raised: the sweep stopped. ``rows`` holds the samples finished before."""

    def __init__(self, rows: list[dict], sample: "Sample", error: BaseException):
        self.rows, self.sample, self.error = rows, sample, error
        values = ", ".join(f"{k} = {v:g}" for k, v in sample.values.items())
        what = str(error) if isinstance(error, InvpendError) else f"{type(error).__name__}: {error}"
        super().__init__(f"sample #{sample.index} ({values}) failed: {' '.join(what.split())}")


def _reason(exc: PlantError, plant: Plant) -> str:
    """A plant error's text without the plant file in front (the file is not at fault, the value is)."""
    text = str(exc)
    where = str(plant.path) if plant.path else ""
    if where and text.startswith(where):
        text = text[len(where):]
        if text.startswith(" with "):  # "FILE with field = value: field: what"
            text = text.partition(": ")[2]
        text = text.removeprefix(": ")
    return text


def _nominal(option: str, item: str, field: str, plant: Plant) -> float:
    """The nominal value of ``field``, or a one-line refusal naming the option."""
    try:
        return plant.value(field)
    except PlantError:
        raise InvpendError(f"{option} {item!r}: no plant field {field!r} in {plant.path or plant.name}") from None


def _check_physical(option: str, item: str, plant: Plant, field: str, value: float, what: str) -> None:
    """Refuse ``value`` of ``field`` up front when the plant would refuse it."""
    try:
        plant.with_values({field: value})
    except PlantError as exc:
        raise InvpendError(f"{option} {item!r}: {what} {value:g} is outside the physical range "
                           f"({_reason(exc, plant)})") from None


@dataclass(frozen=True)
class Dimension:
    """One varied plant field.

    Attributes:
        field: dotted plant field ("pendulum.mass").
        kind: "uniform", "normal" or "choice".
        low, high: bounds of a uniform range (absolute).
        mean, sigma: a normal's centre and spread (absolute).
        values: the choices.
    """

    field: str
    kind: str
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    sigma: float = math.nan
    values: tuple[float, ...] = ()

    def value(self, u: float) -> float:
        """The value at quantile ``u`` in [0, 1)."""
        if self.kind == "uniform":
            return self.low + u * (self.high - self.low)
        if self.kind == "normal":
            return self.mean + self.sigma * float(stats.norm.ppf(min(max(u, 1e-12), 1 - 1e-12)))
        return self.values[min(int(u * len(self.values)), len(self.values) - 1)]


def parse_vary(item: str, plant: Plant) -> Dimension:
    """``FIELD=SPEC`` (see module docstring) as a :class:`Dimension`."""
    field, sep, spec = item.partition("=")
    field, spec = field.strip(), spec.strip().replace(" ", "")
    if not sep or not spec:
        raise InvpendError(f"--vary {item!r}: expected FIELD=SPEC, e.g. pendulum.mass=0.8x..1.2x")
    nominal = _nominal("--vary", item, field, plant)
    m = re.fullmatch(rf"({_NUMBER})(x?)\.\.({_NUMBER})(x?)", spec)
    if m:
        lo, rel_lo, hi, rel_hi = float(m[1]), m[2], float(m[3]), m[4]
        if (rel_lo or rel_hi) and nominal == 0:
            raise InvpendError(f"--vary {item!r}: the nominal {field} is 0, so a relative range is empty; "
                               "give an absolute one, e.g. 0.1..0.3")
        lo, hi = lo * nominal if rel_lo else lo, hi * nominal if rel_hi else hi
        if not lo < hi:
            raise InvpendError(f"--vary {item!r}: the range must run from low to high")
        _check_physical("--vary", item, plant, field, lo, "the low end")
        _check_physical("--vary", item, plant, field, hi, "the high end")
        return Dimension(field, "uniform", low=lo, high=hi)
    m = re.fullmatch(rf"(?:±|\+-)({_NUMBER})(%?)", spec)
    if m:
        sigma = float(m[1]) * (abs(nominal) / 100 if m[2] else 1.0)
        if not sigma > 0:
            zero = f"the nominal {field} is 0, so a relative spread is 0; give an absolute one, e.g. ±0.02" \
                if m[2] and nominal == 0 else "the spread must be > 0"
            raise InvpendError(f"--vary {item!r}: {zero}")
        return Dimension(field, "normal", mean=nominal, sigma=sigma)
    try:
        values = tuple(float(v) for v in spec.split(","))
    except ValueError:
        raise InvpendError(f"--vary {item!r}: SPEC must be a..b, 0.8x..1.2x, ±10%, ±0.02 or a list a,b,c") from None
    for v in values:
        _check_physical("--vary", item, plant, field, v, "the value")
    return Dimension(field, "choice", values=values)


def parse_grid(item: str, plant: Plant) -> tuple[str, np.ndarray]:
    """``FIELD=a..b:n`` (a, b absolute or with ``x``) as the grid's values."""
    field, _, spec = item.partition("=")
    field = field.strip()
    m = re.fullmatch(rf"({_NUMBER})(x?)\.\.({_NUMBER})(x?):(\d+)", spec.strip())
    if not m or not 2 <= int(m[5]) <= MAX_SAMPLES:
        raise InvpendError(f"--grid {item!r}: expected FIELD=a..b:n with 2 <= n <= {MAX_SAMPLES}, "
                           "e.g. pendulum.mass=0.1..0.6:11")
    nominal = _nominal("--grid", item, field, plant)
    lo = float(m[1]) * (nominal if m[2] else 1.0)
    hi = float(m[3]) * (nominal if m[4] else 1.0)
    values = np.linspace(lo, hi, int(m[5]))
    for v in (lo, hi):  # the ends; a field's physical range is an interval
        _check_physical("--grid", item, plant, field, v, "the grid point")
    return field, values


@dataclass(frozen=True)
class Sample:
    """One sweep sample: plant field values and the noise seed."""

    index: int
    values: dict[str, float]
    seed: int


def samples_for(dimensions: list[Dimension], n: int, seed: int) -> list[Sample]:
    """``n`` Latin hypercube samples of the dimensions (seeded)."""
    if not 1 <= n <= MAX_SAMPLES:
        raise InvpendError(f"--samples must be in 1..{MAX_SAMPLES}, got {n}")
    u = qmc.LatinHypercube(d=len(dimensions), seed=seed).random(n)
    return [Sample(k, {d.field: d.value(u[k, j]) for j, d in enumerate(dimensions)}, seed + k) for k in range(n)]


def grid_samples(axes: list[tuple[str, np.ndarray]], seed: int) -> list[Sample]:
    """Every combination of the grid axes (1-D or 2-D)."""
    if not 1 <= len(axes) <= 2:
        raise InvpendError("--grid takes one or two fields")
    if math.prod(len(v) for _, v in axes) > MAX_SAMPLES:
        raise InvpendError(f"--grid: {' × '.join(str(len(v)) for _, v in axes)} points; at most {MAX_SAMPLES}")
    mesh = np.meshgrid(*(v for _, v in axes), indexing="ij")
    points = np.column_stack([m.ravel() for m in mesh])
    return [Sample(k, {f: float(points[k, j]) for j, (f, _) in enumerate(axes)}, seed + k) for k in range(len(points))]


@functools.lru_cache(maxsize=8)
def _scenario(name: str, duration: float | None):
    sc = load_scenario(name)
    if sc.variants:  # a sweep runs the first variant
        sc = replace(sc, **dict(sc.variants[0].changes), variants=())
    sc = replace(sc, checks=None, findings=None, report=None)
    return sc if duration is None else replace(sc, duration=duration)


@functools.lru_cache(maxsize=8)
def _plant(name_or_path: str) -> Plant:
    return load_plant(name_or_path)


def evaluate(scenario: str, plant: str, sample: Sample, duration: float | None = None) -> dict:
    """Run one sample (in a worker): the scenario designed on the nominal plant, run on the perturbed one.

    Returns the sample's row: index, seed, the varied values, pass/fail, valid and why not, and every
    figure. A sample the plant refuses (a value outside its physical range) is not run: its row has
    ``valid = False`` and the reason.
    """
    sc = replace(_scenario(scenario, duration), seed=sample.seed)
    nominal = _plant(plant)
    row = {"index": sample.index, "seed": sample.seed, **sample.values}
    try:
        perturbed = nominal.with_values(sample.values)
    except PlantError as exc:
        return {**row, "passed": False, "valid": False, "invalid_reason": _reason(exc, nominal), "stop_reason": ""}
    trace, *_ = simulate(sc, perturbed, design_plant=nominal)
    values, rows = judge(sc, trace)
    return {**row, "passed": all(r.passed for r in rows), "valid": True, "invalid_reason": "",
            "stop_reason": trace.stop_reason or "", **values}


def run_sweep(scenario: str, plant: str, samples: list[Sample], executor: Executor, *, duration: float | None = None,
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


def write_rows(rows: list[dict], path: Path) -> None:
    """One CSV row per sample (an invalid sample's figures are left empty)."""
    if not rows:
        path.write_text("", encoding="utf-8")
        return
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys, restval="")
        writer.writeheader()
        writer.writerows(rows)


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a success rate."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _valid(row: dict) -> bool:
    return row.get("valid", True) not in (False, "False")


def summarise(rows: list[dict], fields: list[str], worst_by: str = "final_theta") -> dict:
    """Success rate and its interval, the worst sample, the metrics' spread, and the parameters
    failures correlate with (|correlation| between pass and each parameter), strongest first.

    Invalid samples (outside the physical range) are counted in ``invalid`` and left out of
    everything else: the rate is over the valid samples.
    """
    invalid = sum(not _valid(r) for r in rows)
    rows = [r for r in rows if _valid(r)]
    n = len(rows)
    ok = sum(bool(r["passed"]) for r in rows)
    lo, hi = wilson(ok, n)
    passed = np.array([float(bool(r["passed"])) for r in rows])
    influence = []
    for f in fields:
        x = np.array([r[f] for r in rows], float)
        c = float(np.corrcoef(x, passed)[0, 1]) if n > 2 and np.ptp(x) > 0 and np.ptp(passed) > 0 else 0.0
        influence.append((f, c))
    influence.sort(key=lambda fc: -abs(fc[1]))

    def badness(r):
        v = r.get(worst_by, math.nan)
        return (not r["passed"], v if isinstance(v, float) and math.isfinite(v) else math.inf)

    worst = max(rows, key=badness) if rows else None
    spread = {}
    for key in ("final_theta", "x_peak", "u_peak_commanded", "pendulum_peak", "cart_settling_time"):
        vals = np.array([r[key] for r in rows if isinstance(r.get(key), float) and math.isfinite(r[key])])
        if vals.size:
            spread[key] = (float(vals.min()), float(np.median(vals)), float(vals.max()))
    return {"samples": n, "passed": ok, "rate": ok / n if n else math.nan, "rate_ci95": (lo, hi),
            "worst": worst, "spread": spread, "influence": influence, "invalid": invalid}


def scatter_png(rows: list[dict], fx: str, fy: str | None, path: Path) -> None:
    """Pass (o) / fail (x) over the one or two most influential parameters."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
    kinds = ((True, "o", "tab:green", "pass"), (False, "x", "tab:red", "fail"), (None, ".", "tab:gray", "invalid"))
    for passed, marker, color, label in kinds:
        pts = [r for r in rows if (bool(r["passed"]) == passed if _valid(r) else passed is None)]
        if passed is None and not pts:
            continue
        xs = [r[fx] for r in pts]
        ys = [r[fy] for r in pts] if fy else [0.0] * len(pts)
        ax.scatter(xs, ys, marker=marker, c=color, label=f"{label} ({len(pts)})", s=18)
    ax.set_xlabel(fx)
    ax.set_ylabel(fy or "")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def command(args) -> int:
    """``invpend sweep``: run, write ``results.csv``, ``summary.txt``, ``scatter.png``, ``worst.rrd``.

    Returns 0 when every sample is valid and passes, 1 otherwise. Every input and the output folder are
    checked before any sample runs; the samples finished are written also when a later one fails
    (one line, exit 2) or Ctrl-C stops the sweep (exit 130).
    """
    from tqdm import tqdm

    scenario = load_scenario(args.scenario)
    plant_ref = args.plant or scenario.plant
    nominal = load_plant(plant_ref)
    plant_ref = str(nominal.path) if nominal.path else plant_ref
    _refuse_repeated_fields(args.vary, args.grid)
    if bool(args.vary) == bool(args.grid):
        raise InvpendError("sweep: give --vary FIELD=SPEC ... (random samples) or --grid FIELD=a..b:n (a grid)")
    if args.grid:
        axes = [parse_grid(g, nominal) for g in args.grid]
        samples, fields = grid_samples(axes, args.seed), [f for f, _ in axes]
    else:
        dims = [parse_vary(v, nominal) for v in args.vary]
        samples, fields = samples_for(dims, args.samples, args.seed), [d.field for d in dims]
    out = Path(args.out or f"sweep-{args.scenario}")
    _check_out(out, args.force)
    _scenario(args.scenario, args.duration)  # bad scenario input fails here, before any worker starts

    if args.dask:
        executor, close = _dask_executor(args.dask, args.dask_timeout)
    else:
        executor = local_executor(args.workers)
        close = functools.partial(executor.shutdown, cancel_futures=True)
    rows, interrupted, failure = [], False, None
    try:
        _make_out(out)
        with tqdm(total=len(samples), desc=f"sweep {args.scenario}", unit="sample") as bar:
            rows, interrupted = run_sweep(args.scenario, plant_ref, samples, executor, duration=args.duration,
                                          progress=bar)
    except SampleFailed as exc:
        rows, failure = exc.rows, exc
    finally:
        try:
            close()
        except KeyboardInterrupt:  # a second Ctrl-C while the running samples finish: keep what we have
            interrupted = True
    write_rows(rows, out / "results.csv")
    summary = summarise(rows, fields)
    lines = _summary_lines(args.scenario, nominal, summary, interrupted or failure is not None, len(samples))
    valid = [r for r in rows if _valid(r)]
    record = valid and not interrupted and failure is None
    written = [out / "results.csv", out / "summary.txt"] + ([out / "scatter.png"] if rows else []) \
        + ([out / "worst.rrd"] if record else [])
    lines.append("files: " + ", ".join(str(f) for f in written))
    (out / "summary.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    for stale in set(out / f for f in OUTPUTS) - set(written):  # left by an earlier sweep (--force)
        stale.unlink(missing_ok=True)
    print("\n".join(lines))
    if rows:
        top = [f for f, _ in summary["influence"][:2]] or fields[:2]
        scatter_png(rows, top[0], top[1] if len(top) > 1 else None, out / "scatter.png")
    if failure is not None:
        raise InvpendError(f"{failure}; the sweep stopped, {len(rows)} finished sample{'s' if len(rows) != 1 else ''} "
                           f"written to {out / 'results.csv'}")
    if interrupted:
        raise Interrupted(f"interrupted: {len(rows)} of {len(samples)} samples finished, written to {out / 'results.csv'}")
    if record:
        _record_worst(args, plant_ref, summary["worst"], out / "worst.rrd")
    return 0 if rows and summary["passed"] == len(rows) else 1


def _refuse_repeated_fields(vary: list[str], grid: list[str]) -> None:
    """One field varied twice (in --vary, in --grid, or in both) is refused."""
    seen: dict[str, str] = {}
    for option, items in (("--vary", vary), ("--grid", grid)):
        for item in items:
            field = item.partition("=")[0].strip()
            if field in seen:
                raise InvpendError(f"{option} {item!r}: {field} is already varied by {seen[field]}; "
                                   "give each field once")
            seen[field] = f"{option} {item!r}"


def _check_out(out: Path, force: bool) -> None:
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


def _make_out(out: Path) -> None:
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


def _dask_executor(address: str, timeout: float):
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


def _summary_lines(name, nominal, s, stopped, planned) -> list[str]:
    lo, hi = s["rate_ci95"]
    valid = "valid " if s["invalid"] else ""
    if s["samples"]:
        lines = [f"{name} on {nominal.name}: {s['passed']} of {s['samples']} {valid}samples pass "
                 f"({100 * s['rate']:.1f} %, 95 % interval {100 * lo:.1f}–{100 * hi:.1f} %)"]
    else:
        lines = [f"{name} on {nominal.name}: no valid samples"]
    if s["invalid"]:
        lines.append(f"invalid: {s['invalid']} sample{'s' if s['invalid'] > 1 else ''} outside the plant's physical "
                     "range, not run and not counted "
                     "in the pass rate (valid = False in results.csv, with the reason)")
    if stopped:
        lines.append(f"stopped: {s['samples'] + s['invalid']} of {planned} samples finished (written)")
    if s["influence"]:
        lines.append("pass/fail correlates with: " + ", ".join(f"{f} ({c:+.2f})" for f, c in s["influence"]))
    for key, (lo_v, med, hi_v) in s["spread"].items():
        lines.append(f"  {key:<20} min {lo_v:.4g}  median {med:.4g}  max {hi_v:.4g}")
    if s["worst"] is not None:
        w = s["worst"]
        params = ", ".join(f"{k} = {v:.4g}" for k, v in w.items() if "." in k)
        lines.append(f"worst sample #{w['index']}: {params}; "
                     f"{'passed' if w['passed'] else 'failed'}{': ' + w['stop_reason'] if w['stop_reason'] else ''}")
    return lines


def _record_worst(args, plant_ref, worst, path: Path) -> None:
    """Re-run the worst sample here, recorded (the same seed gives the same run)."""
    from invpend.record import Recorder  # rerun is imported only here

    sc = replace(_scenario(args.scenario, args.duration), seed=worst["seed"])
    nominal = _plant(plant_ref)
    values = {k: v for k, v in worst.items() if "." in k}
    with Recorder(path, overwrite=True) as recorder:
        simulate(sc, nominal.with_values(values), design_plant=nominal, recorder=recorder, label=f"worst #{worst['index']}")
