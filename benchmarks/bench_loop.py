"""Cost of the 1 kHz closed loop against bare MuJoCo stepping, measured in one process.

Runs a 10 s LQR + observer balance of quanser_ip01 at 1 kHz (10 000 physics
steps with the controller in the control callback) and the same number of
bare ``mj_step`` calls, interleaved, and reports the ratio of the best
times. Two baselines: ``mj_step(m, d)`` called once per step from a Python
loop (how Python code steps MuJoCo), and one ``mj_step(m, d, nstep)`` call
(MuJoCo alone, no Python per step).

    .venv/bin/python benchmarks/bench_loop.py [--repeats N]
"""

import argparse  # noqa: I001  (invpend before mujoco: it makes BLAS single-threaded before numpy loads, as the CLI does)
import time

from invpend import build_model, load_plant
from invpend.recipes import LQR, Observer
from invpend.sim import run

import mujoco

STEPS = 10_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()

    plant = load_plant("quanser_ip01")
    controller = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    observer = Observer((-20, -21, -22, -23))(plant, 1e-3)  # designed once; run() resets it
    model = build_model(plant)
    data = mujoco.MjData(model)

    def closed_loop():
        trace = run(plant, controller, x0=[0, 0.05, 0, 0], duration=STEPS * 1e-3, estimator=observer)
        assert trace.completed and len(trace) == STEPS + 1

    def bare_loop():
        mujoco.mj_resetData(model, data)
        data.qpos[model.joint("hinge").qposadr[0]] = 0.05
        for _ in range(STEPS):
            mujoco.mj_step(model, data)

    def bare_nstep():
        mujoco.mj_resetData(model, data)
        data.qpos[model.joint("hinge").qposadr[0]] = 0.05
        mujoco.mj_step(model, data, STEPS)

    cases = {"closed loop (LQR + observer)": closed_loop, "bare mj_step loop": bare_loop, "bare mj_step(nstep)": bare_nstep}
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(args.repeats):  # interleaved, so load on the machine hits all alike
        for name, fn in cases.items():
            start = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - start)

    for name, seconds in best.items():
        print(f"{name:<30} {seconds * 1e3:8.2f} ms   {seconds / STEPS * 1e6:6.2f} µs/step")
    closed = best["closed loop (LQR + observer)"]
    print(f"ratio to the bare mj_step loop:    {closed / best['bare mj_step loop']:.2f}x  (target <= 3x)")
    print(f"ratio to one mj_step(nstep) call:  {closed / best['bare mj_step(nstep)']:.2f}x")


if __name__ == "__main__":
    main()
