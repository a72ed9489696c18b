"""Shared fixtures: the shipped plants and a way to write plant files."""

import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from invpend import load_plant, plant_names

GOOD_PLANT = """\
name = "test rig"
source = "written by the test"
gravity = 9.81
[cart]
mass = 0.5
viscous_friction = 0.1
travel = 0.8
[pendulum]
mass = 0.2
com_distance = 0.3
viscous_friction = 0.001
[motor]
torque_constant = 0.008
back_emf_constant = 0.008
resistance = 2.5
inductance = 0.0
rotor_inertia = 4e-7
gear_ratio = 4.0
pinion_radius = 0.006
voltage_limit = 6.0
"""


@pytest.fixture(params=plant_names())
def shipped_plant(request):
    return load_plant(request.param)


@pytest.fixture
def write_plant(tmp_path):
    """Write TOML text to a plant file in tmp_path and return its path."""

    def write(text: str, name: str = "rig.toml"):
        path = tmp_path / name
        path.write_text(textwrap.dedent(text), encoding="utf-8")
        return path

    return write


def shipped_variants():
    """Every shipped plant as a pytest param; motor plants also with the other inductance (0 or 0.18 mH)."""
    for name in plant_names():
        plant = load_plant(name)
        yield pytest.param(plant, id=name)
        if plant.motor is not None:
            other = 0.0 if plant.has_current_state else 0.18e-3
            yield pytest.param(plant.with_values({"motor.inductance": other}), id=f"{name}-L={other:g}")


class StopAfter:
    """A progress bar whose user presses Ctrl-C after n samples."""

    def __init__(self, n):
        self.n = n

    def update(self, k):
        self.n -= k
        if self.n <= 0:
            raise KeyboardInterrupt


def interrupt_sweep(args: list[str], total: int, progress: bytes, out, again: tuple[float, ...] = ()
                    ) -> tuple[int, str, str, int]:
    """Start ``invpend sweep ARGS --samples TOTAL --out OUT`` as from a terminal, press Ctrl-C once the
    progress bar matches ``progress`` (and again after each delay of ``again`` [s]); ``(exit code, stdout,
    stderr, samples its last line says finished)``.

    SIGINT is reset to its default in the child: a shell without job control starts background jobs with it
    ignored. The finished count is -1 when the last line is not the sweep's one-line interruption.
    """
    cmd = [sys.executable, "-m", "invpend.cli", "sweep", *args, "--samples", str(total), "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    os.set_blocking(proc.stderr.fileno(), False)
    err, deadline = b"", time.monotonic() + 120
    while not re.search(progress + rb"/" + str(total).encode() + rb"\b", err) and time.monotonic() < deadline:
        err += proc.stderr.read() or b""
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    for delay in again:
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    stdout, rest = proc.communicate(timeout=120)
    err = (err + (rest or b"")).decode()
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    m = re.fullmatch(rf"invpend: interrupted: (\d+) of {total} samples finished, written to {re.escape(str(out))}/results.csv"
                     r" \(the same command with --force starts the sweep again\)", last)
    return proc.returncode, stdout.decode(), err, int(m[1]) if m else -1
