"""A cache on disk of controller and estimator designs, so a run need not import python-control.

A design (:mod:`invpend.design`, on python-control, about a second to
import) is a pure function of a few numbers. A recipe
(:mod:`invpend.recipes`) states them as a *key*, a JSON document of

- the recipe: its class and its parameters (a parameter that is a function
  enters by its result: ``model`` by the design plant below, a Kalman
  filter's ``measurement_noise`` by the variances it gives);
- the plant the design believes in: every numeric field of it (its
  content, not its path or name);
- the control period [s];

and this module adds the library versions (invpend, with a hash of the
source of the modules that compute a design; control; numpy; scipy). The
design is stored under the SHA-256 of that key, as plain data: a JSON file
holding the key and the result's fields (arrays with dtype and shape,
row-major; floats written as ``repr``, which reads back bit for bit) —
never a pickle. Any change to any part of the key is another file; a
stored file is used only when the key it holds is the one asked for.

Where: ``$INVPEND_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/invpend``,
else ``~/.cache/invpend``; designs in its ``designs/`` folder. Deleting
the folder clears the cache. A cache that cannot be read or written, or
a file in it that is damaged, never stops a run: the design is computed.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from invpend.gains import EstimatorGain, IntegralFeedback, RobustFeedback, StateFeedback

__all__ = ["FORMAT", "cache_dir", "cached", "decode", "encode", "key_path", "plain", "plant_content", "versions"]

FORMAT = 1
"""Version of the file layout; a change makes every stored file another key."""

@dataclasses.dataclass(frozen=True)
class Refused:
    """A design refused for its key (``error``: the exception's class name, ``message``: its one line).

    Stored like a design: a refusal is as much a function of the key as a design is, and a robust
    regulator that does not settle takes seconds to say so.
    """

    error: str
    message: str

    def raise_it(self):
        from invpend.errors import DesignError

        if self.error == "RobustDesignError":
            from invpend.robust import RobustDesignError  # scipy: only when such a refusal is read

            raise RobustDesignError(self.message) from None
        raise DesignError(self.message) from None


_REFUSALS = ("DesignError", "RobustDesignError")
"""The exceptions of a design that are stored as its refusal (the rest, e.g. a KeyboardInterrupt, are not)."""

_RESULTS = {cls.__name__: cls for cls in (StateFeedback, IntegralFeedback, EstimatorGain, RobustFeedback, Refused)}

_DESIGN_SOURCES = ("design.py", "design_cache.py", "gains.py", "model.py", "params.py", "pbh.py", "recipes.py",
                   "robust.py", "uncertainty.py")
"""The modules whose code decides what a key's design is (their hash is part of invpend's version)."""

_DTYPES = {"float64", "complex128", "int64", "bool"}


def cache_dir() -> Path | None:
    """The cache folder (see module docstring), or None when there is no home to put it in."""
    env = os.environ.get("INVPEND_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "invpend"
    try:
        return Path.home() / ".cache" / "invpend"
    except (RuntimeError, KeyError, OSError):  # no HOME and no password entry
        return None


def _installed_version(name: str) -> str:
    """A distribution's version from its ``NAME-VERSION.dist-info`` folder on sys.path.

    Read from the folder's name: importing ``importlib.metadata`` (email,
    zipfile, csv) would cost more than the rest of a warm cache lookup.
    """
    wanted = name.lower().replace("-", "_")
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for folder in names:
            if folder.endswith(".dist-info"):
                dist, _, version = folder[: -len(".dist-info")].partition("-")
                if version and dist.lower().replace(".", "_") == wanted:
                    return version
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # noqa: BLE001 - not installed as a distribution: the key says so
        return "unknown"


def _sources_hash() -> str:
    digest = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _DESIGN_SOURCES:
        try:
            digest.update(name.encode() + b"\0" + (here / name).read_bytes() + b"\0")
        except OSError:
            digest.update(name.encode() + b"\0?\0")
    return digest.hexdigest()[:16]


@functools.cache
def versions() -> dict[str, str]:
    """The versions a design depends on: invpend (with its design code's hash), control, numpy, scipy."""
    import scipy  # its top level is light; scipy.linalg is loaded already (invpend.pbh)

    return {
        "invpend": f"{_installed_version('invpend')}+{_sources_hash()}",
        "control": _installed_version("control"),  # without importing it
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }


def plain(value):
    """A parameter as JSON data: numbers as floats, complex as ``[re, im]``, sequences as lists.

    Raises:
        TypeError: a value with no plain form (a function: resolve it first).
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    if isinstance(value, (complex, np.complexfloating)):
        return {"re": float(value.real), "im": float(value.imag)}
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    raise TypeError(f"{type(value).__name__} has no plain form for a design key")


def plant_content(plant) -> dict[str, float]:
    """Every numeric field of a plant, dotted (``"pendulum.mass": 0.21``); its path and name are not content."""
    from invpend.params import field_names

    out = {}
    for dotted in field_names():
        section = dotted.rpartition(".")[0]
        if section and getattr(plant, section) is None:
            continue  # the other drive ([motor] or [force])
        out[dotted] = plant.value(dotted)
    return out


def _canonical(doc) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _full_key(key: Mapping) -> dict:
    return {"format": FORMAT, "design": plain(key), "versions": versions()}


def _path(full_key: dict) -> Path | None:
    folder = cache_dir()
    if folder is None:
        return None
    return folder / "designs" / f"{hashlib.sha256(_canonical(full_key).encode()).hexdigest()[:40]}.json"


def key_path(key: Mapping) -> Path | None:
    """The file a design with this key is stored in (None: no cache folder)."""
    return _path(_full_key(key))


def _encode_array(a: np.ndarray) -> dict:
    flat = a.ravel()  # row-major
    if a.dtype.kind == "c":
        data = [[float(z.real), float(z.imag)] for z in flat]
    else:
        data = flat.tolist()
    return {"dtype": a.dtype.name, "shape": list(a.shape), "data": data}


def _decode_array(doc: Mapping) -> np.ndarray:
    dtype, shape = doc["dtype"], tuple(int(n) for n in doc["shape"])
    if dtype not in _DTYPES:
        raise ValueError(f"array of {dtype!r}")
    data = doc["data"]
    if dtype == "complex128":
        flat = np.array([complex(re, im) for re, im in data], dtype=complex)
    else:
        flat = np.array(data, dtype=dtype)
    if flat.shape != (int(np.prod(shape)),):
        raise ValueError(f"{flat.size} values for shape {shape}")
    return np.ascontiguousarray(flat.reshape(shape))


def encode(result) -> dict:
    """A design result (:mod:`invpend.gains`) as JSON data."""
    fields = {}
    for f in dataclasses.fields(result):
        value = getattr(result, f.name)
        if isinstance(value, np.ndarray):
            fields[f.name] = {"array": _encode_array(value)}
        elif value is None or isinstance(value, str):
            fields[f.name] = value
        elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
            fields[f.name] = float(value)
        else:
            raise TypeError(f"{type(result).__name__}.{f.name}: {type(value).__name__} is not stored")
    return {"type": type(result).__name__, "fields": fields}


def decode(doc: Mapping):
    """The design result :func:`encode` wrote."""
    cls = _RESULTS[doc["type"]]
    fields = {}
    for f in dataclasses.fields(cls):
        if f.name not in doc["fields"]:
            raise KeyError(f.name)
        value = doc["fields"][f.name]
        fields[f.name] = _decode_array(value["array"]) if isinstance(value, dict) else value
    if set(doc["fields"]) - set(fields):
        raise KeyError(f"unknown fields {sorted(set(doc['fields']) - set(fields))}")
    return cls(**fields)


def _read(path: Path, full_key: dict):
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        if _canonical(doc["key"]) != _canonical(full_key):
            return None
        return decode(doc["result"])
    except Exception:  # noqa: BLE001 - missing, unreadable or damaged: compute it instead
        return None


def _write(path: Path, full_key: dict, result) -> None:
    try:
        text = _canonical({"key": full_key, "result": encode(result)})
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, path)  # atomic: a reader sees the old file or the whole new one
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except (OSError, TypeError, ValueError):  # a read-only or full disk, a result with no plain form
        pass


def cached(key: Mapping, compute: Callable[[], object]):
    """The design for ``key``: read from the cache, or ``compute()``d and stored.

    A computed design is returned as a stored one reads back (its arrays
    row-major, contiguous): a run is then the same to the last bit whether its
    design was computed or read (a transposed view and its contiguous copy
    can round a matrix product differently).

    Args:
        key: what determines the design (see module docstring), as plain data
            (:func:`plain` turns tuples, complex numbers and numpy values into it).
        compute: makes the design (imports python-control); called on a miss only.

    Raises:
        DesignError, RobustDesignError: the design is refused, now or when it was stored.
    """
    try:
        full = _full_key(key)
        path = _path(full)
    except TypeError:  # a key with no plain form: nothing to store it under
        return _as_stored(compute())
    if path is not None:
        result = _read(path, full)
        if isinstance(result, Refused):
            result.raise_it()
        if result is not None:
            return result
    try:
        result = _as_stored(compute())
    except Exception as exc:
        if path is not None and type(exc).__name__ in _REFUSALS:
            _write(path, full, Refused(type(exc).__name__, str(exc)))
        raise
    if path is not None:
        _write(path, full, result)
    return result


def _as_stored(result):
    try:
        return decode(json.loads(json.dumps(encode(result))))
    except (TypeError, ValueError, KeyError):  # not a result this cache stores
        return result
