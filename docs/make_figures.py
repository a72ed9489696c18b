"""Remake the README's figures: a step, a swing-up and a sweep, written to docs/figures/.

    .venv/bin/python docs/make_figures.py

Each is what the command line draws (``invpend run NAME --plot``, ``invpend sweep``), so the pictures in
the README are the tool's own output.
"""

from pathlib import Path

from invpend.cli import main

HERE = Path(__file__).resolve().parent / "figures"


def make() -> list[Path]:
    HERE.mkdir(exist_ok=True)
    made = []
    for name in ("pole_placement", "swingup"):
        path = HERE / f"{name}.png"
        main(["run", name, "--plot", str(path), "--force"])
        made.append(path)
    out = HERE / "sweep"
    main(["sweep", "pole_placement", "--grid", "pendulum.mass=0.02..0.5:5", "--grid", "cart.viscous_friction=0..8:5",
          "--duration", "6", "--out", str(out), "--force"])
    sweep = HERE / "sweep.png"
    (out / "scatter.png").replace(sweep)
    for stale in out.iterdir():
        stale.unlink()
    out.rmdir()
    made.append(sweep)
    return made


if __name__ == "__main__":
    for path in make():
        print(path)
