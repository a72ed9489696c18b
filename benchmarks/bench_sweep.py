"""Sweep throughput: samples per second in one process and on the local process pool.

Each sample is a 10 s LQR balance at 1 kHz (seed 001's LQR on ifam_lqr from
2°, ``lqr_balance``'s first variant) with the pendulum mass varied ±10 %.
The same samples run one after another in this process, then on a pool
of 2 workers (the machine's cores); the ratio is the pool's scaling.

    .venv/bin/python benchmarks/bench_sweep.py [--samples N] [--workers K]
"""

import argparse
import time

from invpend import load_plant  # first: it makes BLAS single-threaded, here and in the workers
from invpend.sampling import parse_vary, samples_for
from invpend.sweep import evaluate, local_executor, run_sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    plant = load_plant("ifam_lqr")
    samples = samples_for([parse_vary("pendulum.mass=±10%", plant)], args.samples, seed=0)

    start = time.perf_counter()
    single = [evaluate("lqr_balance", "ifam_lqr", s, 10.0) for s in samples]
    t_single = time.perf_counter() - start

    with local_executor(args.workers) as pool:
        run_sweep("lqr_balance", "ifam_lqr", samples[: args.workers], pool, duration=10.0)  # start the workers
        start = time.perf_counter()
        pooled, _ = run_sweep("lqr_balance", "ifam_lqr", samples, pool, duration=10.0)
        t_pool = time.perf_counter() - start

    assert [repr(r) for r in single] == [repr(r) for r in pooled]
    print(f"{args.samples} samples of a 10 s LQR balance at 1 kHz")
    print(f"one process:     {t_single:7.1f} s   {args.samples / t_single:6.1f} samples/s")
    print(f"{args.workers} workers:       {t_pool:7.1f} s   {args.samples / t_pool:6.1f} samples/s")
    print(f"scaling: {t_single / t_pool:.2f}x on {args.workers} workers (target >= 1.7x)")


if __name__ == "__main__":
    main()
