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

from invpend.errors import InvpendError
from invpend.linearize import linearize_mujoco, transition_mujoco
from invpend.mjcf import build_model, build_spec
from invpend.model import dynamics, energy, linearize, linearize_discrete, operating_point
from invpend.params import Plant, PlantError, load_plant, plant_names

__all__ = [
    "InvpendError",
    "Plant",
    "PlantError",
    "build_model",
    "build_spec",
    "dynamics",
    "energy",
    "linearize",
    "linearize_discrete",
    "linearize_mujoco",
    "load_plant",
    "operating_point",
    "plant_names",
    "transition_mujoco",
]
