"""Where the shipped data lives.

The MJCF files and plant files live in ``models/`` at the top of the
repository. An editable install finds them there; a wheel carries a copy
inside the package (``invpend/models``).
"""

from pathlib import Path

from invpend.errors import InvpendError

_PACKAGE = Path(__file__).resolve().parent


def models_dir() -> Path:
    """The folder holding ``cartpole.xml``, ``scene.xml`` and ``plants/``."""
    for candidate in (_PACKAGE / "models", _PACKAGE.parents[1] / "models"):
        if (candidate / "cartpole.xml").exists():
            return candidate
    raise InvpendError(f"invpend's models/ folder is missing (looked beside {_PACKAGE})")


def plants_dir() -> Path:
    """The folder of shipped plant files."""
    return models_dir() / "plants"


def scenarios_dir() -> Path:
    """The folder of scenario scripts (``scenarios/NAME.py``)."""
    for candidate in (_PACKAGE / "scenarios", _PACKAGE.parents[1] / "scenarios"):
        if candidate.is_dir():
            return candidate
    raise InvpendError(f"invpend's scenarios/ folder is missing (looked beside {_PACKAGE})")
