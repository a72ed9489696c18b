"""Where the shipped data lives, and how an output file is written whole (:func:`written_whole`).

The MJCF files and plant files live in ``models/`` at the top of the
repository. An editable install finds them there; a wheel carries a copy
inside the package (``invpend/models``).
"""

import contextlib
import os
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


@contextlib.contextmanager
def written_whole(path: str | Path):
    """A temporary path beside ``path`` (same suffix) to write into; it replaces ``path`` only when the block
    ends without an error, so an interrupted or failed write leaves no truncated file (and an earlier one whole).
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise InvpendError(f"{path}: folder {path.parent} does not exist" if not path.parent.exists() else
                           f"{path}: {path.parent} is a file, not a folder")
    part = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        yield part
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
