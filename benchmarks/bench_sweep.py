"""Sweep throughput against the physics limit: batched on rollout threads, on 1 thread, on the process pool.

Each sample is a 10 s LQR balance at 1 kHz (seed 001's LQR on ifam_lqr from
2°, ``lqr_balance``'s first variant; 10 000 physics steps) with the pendulum
mass varied ±10 %. All in this one process:

- the samples batched (``invpend.batch``: ``mujoco.rollout`` threads, the
  compiled callback) on 2 threads, then on 1;
- the same samples on the local process pool of 2 workers (one by one in
  each worker, the compiled path);
- the physics limit: cores × bare ``mj_step`` steps per second ÷ steps per
  sample, the bare figure being one ``mujoco.mj_step(m, d, 10000)`` call on
  the nominal model, timed (best of 3) just before and just after each
  batched run, the quicker of the two taken, so that the ratio is taken
  against the machine as it was at its least loaded.
  The sweep steps with MuJoCo's profiler off (:mod:`invpend.profiler`), so
  the limit is taken with it off too; the limit with the profiler on, as a
  plain ``mj_step`` call from Python runs, is printed beside it;
- the physics alone on the rollout threads (the nominal model, no callback,
  no Python per sample): how close to the limit the cores get when nothing
  else runs, the ceiling of any sweep on this machine.

The batched rows must equal the pool's, sample for sample (``repr``, NaN
included). Each configuration runs ``--repeat`` times, interleaved; the
figures printed are each run's, then the range.

    .venv/bin/python benchmarks/bench_sweep.py [--samples N] [--repeat R] [--no-pool]
"""

import argparse  # noqa: I001  (invpend before mujoco: it makes BLAS single-threaded before numpy loads)
import contextlib
import os
import time

from invpend import load_plant  # first: it makes BLAS single-threaded, here and in the workers

import mujoco
import mujoco.rollout
import numpy as np
from invpend import profiler
from invpend.batch import batched_sweep
from invpend.sampling import parse_vary, samples_for
from invpend.sim import loop_model
from invpend.sweep import local_executor, run_sweep

SCENARIO, PLANT, DURATION, CORES = "lqr_balance", "ifam_lqr", 10.0, 2


def bare_seconds(model, *, profiler_on: bool) -> float:
    """One bare ``mj_step(m, d, 10000)`` call, best of 3 [s], with the bindings' profiler on or off."""
    data = mujoco.MjData(model)
    best = float("inf")
    with contextlib.nullcontext() if profiler_on else profiler.off():
        for _ in range(3):
            start = time.perf_counter()
            mujoco.mj_step(model, data, 10_000)
            best = min(best, time.perf_counter() - start)
    return best


def physics_alone(model, threads: int, count: int = 64) -> float:
    """Samples per second of ``mujoco.rollout`` stepping the nominal model alone on ``threads`` threads: no callback,
    no Python per sample, the profiler off. What the machine's cores give the physics when nothing else runs."""
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    state0, control = np.tile(state, (count, 1)), np.zeros((count, 10_000, model.nu))
    with mujoco.rollout.Rollout(nthread=threads if threads > 1 else 0) as pool, profiler.off():
        start = time.perf_counter()
        pool.rollout([model] * count, [mujoco.MjData(model) for _ in range(threads)], state0, control, nstep=10_000,
                     skip_checks=True, chunk_size=1)
        return count / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--no-pool", action="store_true", help="skip the process pool")
    args = parser.parse_args()
    plant = load_plant(PLANT)
    samples = samples_for([parse_vary("pendulum.mass=±10%", plant)], args.samples, seed=0)
    model = loop_model(plant, 1e-3)
    steps = round(DURATION / model.opt.timestep)  # physics steps per sample
    runners = {n: batched_sweep(SCENARIO, PLANT, DURATION, n) for n in (CORES, 1)}
    assert not isinstance(runners[CORES], str), runners[CORES]
    runners[CORES].run(samples[:4])  # compile/load the callback, design, warm the caches

    pool = None if args.no_pool else local_executor(CORES)
    if pool is not None:
        run_sweep(SCENARIO, PLANT, samples[:CORES], pool, duration=DURATION)  # start the workers
    figures: dict[str, list[float]] = {"2 threads": [], "1 thread": [], "pool": [], "fraction": [], "1 vs 2": [],
                                     "fraction, profiler on": [], "physics alone": []}
    reference = None
    print(f"{args.samples} samples of a 10 s LQR balance at 1 kHz ({steps} physics steps each), "
          f"{os.cpu_count()} CPUs")
    for rep in range(args.repeat):
        rates = {}
        for threads in (CORES, 1):
            before = [bare_seconds(model, profiler_on=on) for on in (False, True)]
            start = time.perf_counter()
            rows, interrupted = runners[threads].run(samples)
            seconds = time.perf_counter() - start
            after = [bare_seconds(model, profiler_on=on) for on in (False, True)]
            assert not interrupted and runners[threads].batched == len(samples), runners[threads].one_by_one
            reference = reference or [repr(r) for r in rows]
            assert [repr(r) for r in rows] == reference, "batched rows differ between runs"
            limit, limit_on = (CORES * (10_000 / min(b, a)) / steps for b, a in zip(before, after))  # the quicker: strict
            rates[threads] = args.samples / seconds
            print(f"  batched, {threads} thread{'s' if threads > 1 else ' '}: {seconds:6.2f} s  "
                  f"{rates[threads]:6.1f} samples/s   bare mj_step(10000) {before[0] * 1e3:.1f}/{after[0] * 1e3:.1f} "
                  f"ms: limit {limit:6.1f} samples/s, fraction {rates[threads] / limit:.3f} "
                  f"(with the bindings' profiler: limit {limit_on:6.1f}, fraction {rates[threads] / limit_on:.3f})")
            if threads == CORES:
                figures["fraction"].append(rates[threads] / limit)
                figures["fraction, profiler on"].append(rates[threads] / limit_on)
                alone = physics_alone(model, CORES)
                figures["physics alone"].append(alone / limit)
                print(f"  the physics alone on {CORES} rollout threads (no callback, no Python): {alone:6.1f} samples/s, "
                      f"fraction {alone / limit:.3f}")
        figures["2 threads"].append(rates[CORES])
        figures["1 thread"].append(rates[1])
        figures["1 vs 2"].append(rates[CORES] / rates[1])
        if pool is not None:
            start = time.perf_counter()
            pooled, _ = run_sweep(SCENARIO, PLANT, samples, pool, duration=DURATION)
            seconds = time.perf_counter() - start
            assert [repr(r) for r in pooled] == reference, "the pool's rows differ from the batched rows"
            figures["pool"].append(args.samples / seconds)
            print(f"  process pool, {CORES} workers: {seconds:6.2f} s  {args.samples / seconds:6.1f} samples/s")
    if pool is not None:
        pool.shutdown()

    def span(name, fmt="{:.1f}"):
        values = figures[name]
        return fmt.format(min(values)) + ("" if len(values) == 1 else "–" + fmt.format(max(values)))

    print(f"batched on {CORES} threads: {span('2 threads')} samples/s, {span('fraction', '{:.2f}')} of the physics "
          f"limit (target >= 0.75); {span('fraction, profiler on', '{:.2f}')} of the limit that bare mj_step "
          "gives with the bindings' profiler on")
    print(f"the physics alone on {CORES} rollout threads: {span('physics alone', '{:.2f}')} of the limit "
          "(what this machine's cores give when nothing else runs)")
    print(f"batched on 1 thread: {span('1 thread')} samples/s; {CORES} threads against 1: {span('1 vs 2', '{:.2f}')}x")
    if figures["pool"]:
        print(f"process pool ({CORES} workers): {span('pool')} samples/s; rows identical to the batched ones")


if __name__ == "__main__":
    main()
