"""Cost of the 1 kHz closed loop against bare MuJoCo stepping, measured in one process.

A 10 s LQR + observer balance of quanser_ip01 at 1 kHz on quantised, noisy
sensors (12-bit potentiometer-like ADCs over the track and ±π, one count of
noise), run through ``invpend.sim.run`` on the compiled path and on the
Python path, against ONE bare ``mj_step(m, d, 10000)`` call (MuJoCo alone),
interleaved, best of ``--repeats``. Also: the compiled stepping alone
(``ClosedLoop.execute``: the loop, its 0.5 s chunks and the trace, without
building the run), the same with the whole run in one ``mj_step`` call (what
the chunks cost), and, each in a fresh subprocess, the first compiled run's
compile time with an empty numba cache and its load time with a warm one.

Two references. The bare call as any Python code makes it times itself with
MuJoCo's built-in profiler, which the bindings switch on and which costs
about 40 % of a step of this small model; invpend's runs step with it off
(:mod:`invpend.profiler`). So each figure is also given against the bare
call with the profiler off too: that ratio is what the loop itself costs.

Last, what each piece of the per-step work costs inside MuJoCo's stepping:
the compiled stepping (one ``mj_step`` call, trace and set-up included) of
an open loop on ideal sensors, the LQR on ideal then on the noisy sensors,
and the LQR with the observer, each as ns per step above the profiler-free
bare call, beside the seeded noise draw that every noisy run makes first.

    .venv/bin/python benchmarks/bench_loop.py [--repeats N]
"""

import argparse  # noqa: I001  (invpend before mujoco: it makes BLAS single-threaded before numpy loads, as the CLI does)
import math
import os
import subprocess
import sys
import tempfile
import time
import timeit

import numpy as np

from invpend import load_plant, profiler, sim
from invpend.controllers import OpenLoop
from invpend.recipes import LQR, Observer
from invpend.sensors import Sensors, adc
from invpend.sim import ClosedLoop, LoopSettings, StopRules, control_callback, run

import mujoco

STEPS = 10_000

FIRST_RUN = """
import sys, time
t0 = time.perf_counter()
from invpend import kernels
t1 = time.perf_counter()
kernels.kernel(tuple(int(v) for v in sys.argv[1:]))
print(time.perf_counter() - t1, t1 - t0)
"""


def first_run(cache_dir: str, shape: tuple[int, ...]) -> float:
    """Seconds to get the kernel of ``shape`` in a fresh process (numba's import included) with this cache."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", FIRST_RUN, *map(str, shape)], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()

    plant = load_plant("quanser_ip01")
    controller = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    observer = Observer((-20, -21, -22, -23))(plant, 1e-3)  # designed once; run() resets it
    half = plant.cart.travel / 2
    sensors = Sensors(position=adc(12, -half, half, noise_std=2 * half / 4096),
                      angle=adc(12, -math.pi, math.pi, noise_std=2 * math.pi / 4096))
    model = sim.loop_model(plant, 1e-3)
    data = mujoco.MjData(model)
    settings = LoopSettings.checked(plant, duration=STEPS * 1e-3, control_period=1e-3, timestep=None,
                                    input_limit=None, delay=0.0, disturbances=(), stop=StopRules())
    x0 = [0, 0.05, 0, 0]

    def closed_loop(compiled):
        trace = run(plant, controller, x0=x0, duration=STEPS * 1e-3, estimator=observer, sensors=sensors,
                    compiled=compiled)
        assert trace.completed and len(trace) == STEPS + 1

    def stepping(poll):
        loop = ClosedLoop(plant, controller, observer, sensors, None, settings, x0=x0, seed=0)
        sim.POLL_SECONDS = poll
        start = time.perf_counter()
        loop.execute()
        elapsed = time.perf_counter() - start
        sim.POLL_SECONDS = 0.5
        assert loop.path == "compiled"
        return elapsed

    def bare_nstep():
        mujoco.mj_resetData(model, data)
        data.qpos[model.joint("hinge").qposadr[0]] = 0.05
        mujoco.mj_step(model, data, STEPS)

    def bare_quiet():
        with profiler.off():
            bare_nstep()

    closed_loop(True)  # compile (or load) the callback first: its cost is measured apart, below
    cases = {"compiled run()": lambda: closed_loop(True), "Python run()": lambda: closed_loop(False),
             "compiled stepping (execute)": lambda: stepping(0.5), "  the same, one mj_step call": lambda: stepping(1e9),
             "bare mj_step(m, d, 10000)": bare_nstep, "  the same, profiler off": bare_quiet}
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(args.repeats):  # interleaved, so load on the machine hits all alike
        for name, fn in cases.items():
            start = time.perf_counter()
            inner = fn()
            best[name] = min(best[name], inner if inner is not None else time.perf_counter() - start)

    bare, quiet = best["bare mj_step(m, d, 10000)"], best["  the same, profiler off"]
    for name, seconds in best.items():
        print(f"{name:<32} {seconds * 1e3:8.2f} ms   {seconds / STEPS * 1e6:6.2f} µs/step   {seconds / bare:5.2f}x bare"
              f"   {seconds / quiet:5.2f}x bare without the profiler")
    print(f"compiled run() against one mj_step(nstep) call: {best['compiled run()'] / bare:.2f}x (target <= 1.1x); "
          f"Python run(): {best['Python run()'] / bare:.2f}x")
    print(f"like for like, both without MuJoCo's profiler: compiled run() {best['compiled run()'] / quiet:.2f}x, "
          f"its stepping {best['compiled stepping (execute)'] / quiet:.2f}x, Python run() {best['Python run()'] / quiet:.2f}x")
    print(f"0.5 s chunks against one call: {best['compiled stepping (execute)'] / best['  the same, one mj_step call']:.3f}x")
    pieces = {"open loop, ideal sensors": (OpenLoop(0.0), None, Sensors()), "LQR, ideal sensors": (controller, None, Sensors()),
              "LQR, noisy 12-bit sensors": (controller, None, sensors), "LQR + observer, noisy": (controller, observer, sensors)}

    def piece(ctrl, est, sens):
        """Seconds of one mj_step(m, d, 10000) call with the piece's kernel installed (set-up and trace outside)."""
        loop = ClosedLoop(plant, ctrl, est, sens, None, settings, x0=x0, seed=0, compiled=True)
        engine = loop._compiled_run()
        assert engine is not None
        with control_callback(engine.callback), profiler.off():
            start = time.perf_counter()
            mujoco.mj_step(loop.model, loop.data, STEPS)
            elapsed = time.perf_counter() - start
        engine.detach()
        return elapsed

    cost = dict.fromkeys(pieces, float("inf"))
    quiet = float("inf")
    for _ in range(args.repeats):
        start = time.perf_counter()
        bare_quiet()
        quiet = min(quiet, time.perf_counter() - start)
        for name, parts in pieces.items():
            cost[name] = min(cost[name], piece(*parts))
    draw = min(timeit.repeat(lambda: sensors.start(np.random.default_rng(0), STEPS + 1), number=20, repeat=5)) / 20
    print("each piece inside MuJoCo's stepping (one mj_step call with its kernel installed; set-up and trace outside), "
          f"above the bare call without the profiler ({quiet * 1e3:.2f} ms, {quiet / STEPS * 1e9:.0f} ns/step):")
    for name, seconds in cost.items():
        print(f"  {name:<28} {(seconds - quiet) / STEPS * 1e9:6.1f} ns/step  ({seconds / quiet:.3f}x)")
    print(f"  the seeded noise draw of a noisy run: {draw * 1e3:.2f} ms ({draw / quiet * 100:.1f} % of the bare call)")
    outside = best["compiled run()"] - cost["LQR + observer, noisy"]
    print(f"compiled run() outside MuJoCo's stepping (set-up, noise draw, 0.5 s chunks, trace; about the same for "
          "any duration): "
          f"{outside * 1e3:.2f} ms ({outside / best['  the same, profiler off'] * 100:.1f} % of the bare call)")
    with tempfile.TemporaryDirectory() as empty:
        shape = ClosedLoop(plant, controller, observer, sensors, None, settings, x0=x0, seed=0)._compiled_run().shape
        cold = first_run(empty, shape)
        warm = first_run(empty, shape)
    print(f"first compiled run of a process: compile {cold:.2f} s with an empty cache, load {warm:.2f} s with a warm one "
          "(numba's import and target set-up included)")


if __name__ == "__main__":
    main()
