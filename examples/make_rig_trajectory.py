"""Make examples/rig_trajectory.csv: a "rig" to practise `invpend identify plant` on.

The rig is quanser_ip01 with parameters the plant file does not know —
cart friction 2.0 N·s/m, pivot friction 0.003 N·m·s/rad, centre of mass
0.33 m from the pivot — driven from hanging at rest by a seeded random
sequence of ±1.5 V steps for 8 s, read by a 12-bit potentiometer on the
cart and a 4096-count encoder on the pendulum, with noise.

    .venv/bin/python examples/make_rig_trajectory.py [OUT.csv]
"""

import math
import sys
from pathlib import Path

import numpy as np

from invpend import load_plant
from invpend.controllers import Playback
from invpend.sensors import Sensors, adc, encoder
from invpend.sim import StopRules, run

HIDDEN = {"cart.viscous_friction": 2.0, "pendulum.viscous_friction": 0.003, "pendulum.com_distance": 0.33}
PERIOD, DURATION, SEED = 1e-3, 8.0, 7


def excitation(rng: np.random.Generator, samples: int) -> np.ndarray:
    """±1.5 V, switching after 0.2-0.6 s holds."""
    u, k, level = np.zeros(samples), 0, 1.5
    while k < samples:
        hold = int(rng.uniform(0.2, 0.6) / PERIOD)
        u[k:k + hold] = level
        level, k = -level, k + hold
    return u


def make(path: Path) -> None:
    rig = load_plant("quanser_ip01").with_values(HIDDEN)
    samples = round(DURATION / PERIOD) + 1
    u = excitation(np.random.default_rng(SEED), samples)
    half = rig.cart.travel / 2
    sensors = Sensors(position=adc(12, -half, half, noise_std=2 * half / 4096),
                      angle=encoder(4096 / (2 * math.pi), noise_std=1e-3))
    trace = run(rig, Playback(u, PERIOD), x0=[0.0, math.pi, 0.0, 0.0], duration=DURATION, sensors=sensors,
                stop=StopRules(fall_angle=None), seed=SEED)
    rows = ["# Made by examples/make_rig_trajectory.py: quanser_ip01 with hidden parameters, see that script.",
            "t,voltage,x,theta"]
    rows += [f"{t:.3f},{v:.6g},{x:.6g},{th:.6g}" for t, v, x, th in
             zip(trace.t, trace.u_applied, trace.measured[:, 0], trace.measured[:, 1])]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("rig_trajectory.csv")
    if not out.parent.is_dir():
        sys.exit(f"make_rig_trajectory.py: {out}: folder {out.parent} does not exist")
    make(out)
    print(f"wrote {out}")
