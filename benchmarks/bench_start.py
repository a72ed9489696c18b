"""Start-up cost of the command line, as whole processes, against ``python -c "import mujoco"``.

Every case is a fresh process (the console script next to this Python, as
a user runs it), timed from start to exit; the cases run interleaved,
``--repeats`` rounds, and each figure is the best of its rounds, as a
ratio to the best ``python -c "import mujoco"`` of the same rounds (the
floor: ``import invpend`` loads MuJoCo). ``invpend run pole_placement`` runs
twice per round: with a warm design cache (a folder filled by one run
before the rounds) and with a cold one (a new empty folder each time, so
the design is computed on python-control and stored).

    .venv/bin/python benchmarks/bench_start.py [--repeats N]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {"invpend list": 1.5, "invpend --help": 1.5, "invpend run pole_placement, warm design cache": 3.0}


def _invpend() -> list[str]:
    script = Path(sys.executable).with_name("invpend")
    return [str(script)] if script.exists() else [sys.executable, "-m", "invpend.cli"]


def _timed(argv: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    proc = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {proc.returncode}: {proc.stderr.strip()}")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()

    invpend = _invpend()
    with tempfile.TemporaryDirectory(prefix="bench-start-") as tmp:
        warm = {**os.environ, "INVPEND_CACHE_DIR": str(Path(tmp) / "warm")}
        _timed([*invpend, "run", "pole_placement"], warm)  # fills the warm cache
        assert list((Path(tmp) / "warm" / "designs").glob("*.json")), "the run stored no design"
        rounds = iter(range(10**9))

        def cold() -> dict[str, str]:
            return {**os.environ, "INVPEND_CACHE_DIR": str(Path(tmp) / f"cold-{next(rounds)}")}

        cases = {
            'python -c "import mujoco"': lambda: _timed([sys.executable, "-c", "import mujoco"], warm),
            "invpend list": lambda: _timed([*invpend, "list"], warm),
            "invpend --help": lambda: _timed([*invpend, "--help"], warm),
            "invpend plants": lambda: _timed([*invpend, "plants"], warm),
            "invpend run pole_placement, warm design cache": lambda: _timed([*invpend, "run", "pole_placement"], warm),
            "invpend run pole_placement, cold design cache": lambda: _timed([*invpend, "run", "pole_placement"], cold()),
        }
        best = dict.fromkeys(cases, float("inf"))
        for _ in range(args.repeats):  # interleaved, so load on the machine hits all alike
            for name, fn in cases.items():
                best[name] = min(best[name], fn())

    floor = best['python -c "import mujoco"']
    print(f"best of {args.repeats}, whole processes ({' '.join(invpend)})")
    for name, seconds in best.items():
        ratio = seconds / floor
        target = TARGETS.get(name)
        verdict = "" if target is None else f"  (target ≤ {target:g}×: {'ok' if ratio <= target else 'MISSED'})"
        print(f"{name:<48} {seconds * 1e3:7.0f} ms  {ratio:5.2f}×{verdict}")


if __name__ == "__main__":
    main()
