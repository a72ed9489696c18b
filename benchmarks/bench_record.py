"""Cost of recording a run to Rerun, measured in one process.

The run is what ``invpend run NAME`` does in-process — design from the plant,
a 10 s LQR + observer balance of quanser_ip01 at 1 kHz on noisy, quantised
sensors, and the verdict — with and without a Recorder writing the .rrd
file (interleaved, best of N; imports excluded, as they happen once).
Reports the ratio and the file size.

    .venv/bin/python benchmarks/bench_record.py [--repeats N]
"""

import argparse
import tempfile
import time
from pathlib import Path

from invpend.metrics import Spec
from invpend.record import Recorder
from invpend.recipes import LQR, Observer
from invpend.runner import run_scenario
from invpend.scenario import Scenario
from invpend.sensors import Sensors, adc

SCENARIO = Scenario(
    name="bench_lqr_observer",
    summary="10 s LQR + observer balance from 0.05 rad on 12-bit potentiometers",
    plant="quanser_ip01",
    duration=10.0,
    x0=(0.0, 0.05, 0.0, 0.0),
    controller=LQR(r=0.1),
    estimator=Observer((-20, -21, -22, -23)),
    sensors=Sensors(position=adc(12, -0.5, 0.5, noise_std=1e-4), angle=adc(12, -3.2, 3.2, noise_std=1e-3)),
    spec=Spec(final_theta=0.01),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="invpend-bench-"))
    paths = []

    def plain():
        assert run_scenario(scenario=SCENARIO).passed

    def recorded():
        path = folder / f"run{len(paths)}.rrd"
        paths.append(path)
        with Recorder(path) as recorder:
            assert run_scenario(scenario=SCENARIO, recorders=lambda label: recorder).passed

    best = {"without recording": float("inf"), "with --rrd": float("inf")}
    for _ in range(args.repeats):
        for name, fn in (("without recording", plain), ("with --rrd", recorded)):
            start = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - start)
    for name, seconds in best.items():
        print(f"{name:<20} {seconds * 1e3:8.1f} ms")
    print(f"recording overhead: {best['with --rrd'] / best['without recording']:.2f}x  (target <= 1.3x)")
    print(f"file size: {paths[-1].stat().st_size / 1e6:.2f} MB for 10 001 samples")


if __name__ == "__main__":
    main()
