"""invpend: a MuJoCo laboratory for the inverted pendulum on a DC-motor-driven cart.

Conventions (everywhere in the package):

- state ``[x, θ, ẋ, θ̇]``: cart position [m], positive to the right;
  pendulum angle [rad] from upright, positive when the top moves toward
  +x (θ = π is hanging); their rates [m/s, rad/s]. A motor with
  inductance adds its current [A] as a fifth entry.
- input ``u``: motor terminal voltage [V], or the command of a force drive.
- SI units, time in seconds.
"""

import os as _os

# Every matrix here is small (4×4 to 5×5, a few thousand rows in a fit): a BLAS
# thread pool gains nothing, and its idle workers spin a second core at 100 %
# through every run — taking it from Rerun's writer threads, from sweep workers
# and from anything else on the machine. Set before numpy loads BLAS (and
# inherited by worker processes); a value the user set wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

import importlib as _importlib
import importlib.util  # noqa: F401  (find_spec, for the submodules below)

# The public API, imported on first use (PEP 562): `import invpend` — and so the
# command line's start — does not pay for MuJoCo, SciPy or the solvers it may not need.
_API = {
    "InvpendError": "invpend.errors",
    "Plant": "invpend.params",
    "PlantError": "invpend.params",
    "build_model": "invpend.mjcf",
    "build_spec": "invpend.mjcf",
    "dynamics": "invpend.model",
    "energy": "invpend.model",
    "linearize": "invpend.model",
    "linearize_discrete": "invpend.model",
    "linearize_mujoco": "invpend.mujoco_linearize",
    "load_plant": "invpend.params",
    "operating_point": "invpend.model",
    "plant_names": "invpend.params",
    "transition_mujoco": "invpend.mujoco_linearize",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("invpend")
        except PackageNotFoundError:  # run from a source tree that is not installed
            return "0+unknown"
    if name in _API:
        return getattr(_importlib.import_module(_API[name]), name)
    if not name.startswith("_") and _importlib.util.find_spec(f"invpend.{name}") is not None:
        return _importlib.import_module(f"invpend.{name}")  # a submodule, e.g. invpend.rigs after `import invpend`
    raise AttributeError(f"module 'invpend' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
