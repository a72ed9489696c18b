"""MPC solve time per sample, and the MPC run's wall time against the LQR's, measured in one process.

Runs ``mpc_step``'s variants with the MPC (seed 000's 0.30 m step, full state;
the 0.55 m step) and ``mpc_tracking``, collecting every QP's solve time
(OSQP's ``solve`` call, the vectors' update excluded), for each horizon
given. Then times the 10 s 0.30 m step run by the MPC and by the LQR with
the MPC's weights (interleaved, best of N; designs and imports excluded).

    .venv/bin/python benchmarks/bench_mpc.py [--repeats N] [--horizons 30 20 15]
"""

import argparse
import time
from dataclasses import replace

import numpy as np

from invpend import load_plant
from invpend.catalogue import load_scenario
from invpend.mpc import MPC
from invpend.recipes import LQR, Step
from invpend.runner import run_scenario
from invpend.seeds import SEED000_STEP, SEED000_VOLTAGE
from invpend.sim import run


def solve_times(horizon: int) -> tuple[np.ndarray, list[str]]:
    """Every QP solve time [s] over the MPC runs of mpc_step and mpc_tracking at this horizon (same 0.9 s
    span: the period is 0.9 s / horizon, rounded to whole milliseconds), and the runs that did not complete."""
    period = round(0.9 / horizon, 3)
    times, lost = [], []
    for name in ("mpc_step", "mpc_tracking"):
        sc = load_scenario(name)
        sc = replace(sc, controller=replace(sc.controller, horizon=horizon, period=period), checks=None,
                     findings=None, variants=tuple(v for v in sc.variants if "controller" not in v.changes))
        result = run_scenario(scenario=sc)
        for r in result.runs:
            if not r.trace.completed:
                lost.append(f"{name} {r.label}".strip())
            times += r.controller.solve_times
    return np.array(times), lost


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--horizons", type=int, nargs="+", default=[30, 20, 15])
    args = parser.parse_args()
    for horizon in args.horizons:
        t, lost = solve_times(horizon)
        t = t * 1e3
        print(f"horizon {horizon:>2} x {round(0.9 / horizon, 3) * 1e3:g} ms: {len(t)} QPs, solve median "
              f"{np.median(t):.3f} ms, 99th percentile {np.percentile(t, 99):.3f} ms, worst {t.max():.3f} ms"
              + (f"; not completed: {', '.join(lost)}" if lost else ""))
    plant = load_plant("quanser_ip01")
    mpc = MPC()(plant, 1e-3, SEED000_VOLTAGE)
    lqr = LQR(q=MPC().q, r=MPC().r)(plant, 1e-3, SEED000_VOLTAGE)
    best = {"MPC": float("inf"), "LQR": float("inf")}
    for _ in range(args.repeats):
        for name, controller in (("MPC", mpc), ("LQR", lqr)):
            controller.reset()
            start = time.perf_counter()
            run(plant, controller, x0=[0, 0, 0, 0], duration=10.0, reference=Step(SEED000_STEP),
                input_limit=SEED000_VOLTAGE)
            best[name] = min(best[name], time.perf_counter() - start)
    print(f"10 s 0.30 m step: MPC {best['MPC'] * 1e3:.0f} ms, LQR {best['LQR'] * 1e3:.0f} ms of wall time; "
          f"ratio {best['MPC'] / best['LQR']:.1f}")


if __name__ == "__main__":
    main()
