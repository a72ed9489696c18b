"""Holding matrices someone published for a plant against the tool's own.

A published file (``models/published/<name>.toml``) carries A, B, the
eigenvalues of A and an LQR gain K as printed, with the publication's state
order and angle sign declared, and the parameter values it used. The tool
maps the matrices onto its own convention (state ``[x, θ, ẋ, θ̇]``, θ from
upright) and compares every entry twice:

- with the tool's model evaluated at the *publication's* parameter values:
  what its formulas should have given with its own numbers, so a large
  difference points at a formula or arithmetic error;
- with the tool's model of the plant file (the corrected values).

For each large difference it names a likely cause when it recognises one:
a sign flip, a power of ten, a factor of the gear ratio, the pendulum
inertia about the pivot used about the centre of mass, a missing term.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from invpend.errors import InvpendError
from invpend.model import linearize
from invpend.params import Plant, PlantError, load_plant

__all__ = ["Comparison", "Entry", "Published", "compare", "load_published"]

STATE = ("x", "theta", "x_dot", "theta_dot")
AGREE = 0.05
"""Relative difference below which two entries agree (published figures are rounded)."""


class PublishedError(InvpendError):
    """A published-matrices file that cannot be used."""


@dataclass(frozen=True)
class Published:
    """Matrices as a publication printed them, with its conventions.

    Attributes:
        path, name, source: the file and what it holds.
        plant: the plant file the publication is about.
        state: the publication's state order, in the tool's names.
        theta_sign: published angle = theta_sign · tool angle (near the operating point).
        about: operating point, "upright" or "hanging".
        parameters: plant field -> the value the publication used.
        A, B, eigenvalues, K: as printed (None where not printed).
        Q, R: the LQR weights (diagonal of Q).
    """

    path: Path
    name: str
    source: str
    plant: str
    state: tuple[str, ...]
    theta_sign: int
    about: str
    parameters: dict[str, float]
    A: np.ndarray | None
    B: np.ndarray | None
    eigenvalues: np.ndarray | None
    K: np.ndarray | None
    Q: np.ndarray | None
    R: float | None

    def to_tool(self) -> np.ndarray:
        """S with published state = S · tool state."""
        S = np.zeros((4, 4))
        for i, name in enumerate(self.state):
            S[i, STATE.index(name)] = self.theta_sign if name.startswith("theta") else 1.0
        return S


def _matrix(where, value, shape, what):
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise PublishedError(f"{where}: published.{what}: must be numbers") from None
    if arr.shape != shape:
        raise PublishedError(f"{where}: published.{what}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PublishedError(f"{where}: published.{what}: must be finite")
    return arr


def _number(where, value, what) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PublishedError(f"{where}: {what}: must be a finite number, got {value!r}")
    return float(value)


def _table(where, raw, key) -> dict:
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise PublishedError(f"{where}: {key}: must be a table ([{key}]), got {value!r}")
    return value


KEYS = {"": ("name", "plant", "source", "convention", "parameters", "published"),
        "convention": ("state", "theta_sign", "about", "input"), "published": ("A", "B", "eigenvalues", "K", "Q", "R")}
"""The keys a published-matrices file may have, at the top and in its tables (``[parameters]`` holds plant
fields, checked by the plant): any other is a misspelling, refused as a plant file refuses one."""


def _unknown_keys(where, raw) -> None:
    for section, known in KEYS.items():
        table = raw.get(section, {}) if section else raw
        for key in table if isinstance(table, dict) else ():
            if key not in known:
                raise PublishedError(f"{where}: unknown key {f'{section}.{key}' if section else key!r} "
                                     f"(expected one of {', '.join(known)})")


def load_published(path: str | Path) -> Published:
    """Load and check a published-matrices file; every fault is a :class:`PublishedError` naming the file."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PublishedError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise PublishedError(f"{path}: is a folder, not a published-matrices file") from None
    except UnicodeDecodeError:
        raise PublishedError(f"{path}: not a text (UTF-8) file") from None
    except OSError as exc:
        raise PublishedError(f"{path}: cannot be read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise PublishedError(f"{path}: not valid TOML: {exc}") from None
    for key in ("name", "plant", "convention", "published"):
        if key not in raw:
            raise PublishedError(f"{path}: {key}: missing")
    for key in ("name", "plant"):
        if not isinstance(raw[key], str):
            raise PublishedError(f"{path}: {key}: must be a string, got {raw[key]!r}")
    conv = _table(path, raw, "convention")
    state = conv.get("state", STATE)
    if not isinstance(state, (list, tuple)) or sorted(map(str, state)) != sorted(STATE):
        raise PublishedError(f"{path}: convention.state: must order {', '.join(STATE)}, got {state!r}")
    state = tuple(state)
    sign = conv.get("theta_sign", 1)
    if sign not in (1, -1) or isinstance(sign, bool):
        raise PublishedError(f"{path}: convention.theta_sign: must be 1 or -1, got {sign!r}")
    about = conv.get("about", "upright")
    if about not in ("upright", "hanging"):
        raise PublishedError(f"{path}: convention.about: must be 'upright' or 'hanging', got {about!r}")
    pub = _table(path, raw, "published")
    A = _matrix(path, pub["A"], (4, 4), "A") if "A" in pub else None
    B = _matrix(path, pub["B"], (4,), "B") if "B" in pub else None
    eig = _matrix(path, pub["eigenvalues"], (4,), "eigenvalues") if "eigenvalues" in pub else None
    K = _matrix(path, pub["K"], (4,), "K") if "K" in pub else None
    Q = _matrix(path, pub["Q"], (4,), "Q") if "Q" in pub else None
    R = _number(path, pub["R"], "published.R") if "R" in pub else None
    if A is None and B is None and eig is None and K is None:
        raise PublishedError(f"{path}: published: nothing to compare (give A, B, eigenvalues or K)")
    if K is not None and (Q is None or R is None):
        raise PublishedError(f"{path}: published.K: needs the LQR weights published.Q and published.R to be compared")
    if Q is not None and np.any(Q < 0):
        raise PublishedError(f"{path}: published.Q: must be >= 0 (the diagonal of Q), got {Q.tolist()}")
    if R is not None and not R > 0:
        raise PublishedError(f"{path}: published.R: must be > 0, got {R:g}")
    params = {str(k): _number(path, v, f"parameters.{k}") for k, v in _table(path, raw, "parameters").items()}
    _unknown_keys(path, raw)
    return Published(path, raw["name"], raw.get("source", ""), raw["plant"], state, sign, about, params,
                     A, B, eig, K, Q, R)


@dataclass(frozen=True)
class Entry:
    """One compared number, in the tool's convention.

    Attributes:
        what: which entry ("A[theta_dot, theta]", "B[x_dot]", "eig 2", "K[theta]").
        published: the published value (mapped to the tool's convention).
        own: the tool's value with the publication's parameters.
        corrected: the tool's value with the plant file.
        cause: the likely cause of a large difference, or None if they agree.
    """

    what: str
    published: float
    own: float
    corrected: float
    cause: str | None

    @property
    def agrees(self) -> bool:
        return self.cause is None


@dataclass(frozen=True)
class Comparison:
    """Every compared entry, and the tool's own designs behind them."""

    published: Published
    plant: Plant
    entries: list[Entry]
    K_own: np.ndarray | None
    K_corrected: np.ndarray | None

    @property
    def agree(self) -> bool:
        return all(e.agrees for e in self.entries)

    def to_json(self) -> dict:
        def num(v):
            return v if math.isfinite(v) else str(v)

        return {
            "published": str(self.published.path),
            "plant": self.plant.name,
            "entries": [{"what": e.what, "published": num(e.published), "own_parameters": num(e.own),
                         "plant_file": num(e.corrected), "cause": e.cause} for e in self.entries],
            "agree": self.agree,
        }


def _causes(plant: Plant) -> list[tuple[float, str]]:
    out = []
    if plant.motor is not None and abs(plant.motor.gear_ratio - 1) > 0.05:
        out.append((plant.motor.gear_ratio, "a factor Kg (gear ratio) too many or too few: the back-EMF needs Kg², the force Kg"))
    p = plant.pendulum
    out.append(((p.inertia + p.mass * p.com_distance**2) / p.inertia,
                "the pendulum inertia about the pivot used where the centre-of-mass inertia belongs (m·l² counted twice)"))
    return out


def explain(published: float, reference: float, plant: Plant, *, scale: float, printed: float = 0.0) -> str | None:
    """The likely cause of the difference between two entries, None when they agree.

    ``scale`` is the size below which the tool's entry counts as zero — the
    largest magnitude of its row times a small factor. ``printed`` is the
    largest magnitude among the published entries printed alongside (a
    zero printed next to much larger numbers may just be rounding).
    """
    small_p, small_r = published == 0 or abs(published) <= scale, abs(reference) <= scale
    if small_p and small_r:
        return None
    if small_r:
        return "a term the model does not have"
    if small_p:
        if printed and abs(reference) < 5e-5 * printed:
            return (f"printed as 0: too small to show next to entries of {printed:.1e} "
                    "(a common factor in the printout rounds it away)")
        return "a term missing from the publication"
    ratio = published / reference
    if abs(ratio - 1) < AGREE:
        return None
    if abs(ratio + 1) < AGREE:
        return "sign flipped (angle direction or state order?)"
    for factor, text in _causes(plant):
        if abs(ratio / factor - 1) < 0.03 or abs(ratio * factor - 1) < 0.03:
            return text
    sign = "" if ratio > 0 else ", and of the opposite sign"
    decades = math.log10(abs(ratio))
    if abs(decades) >= 2:
        return f"off by a factor 10^{decades:.1f}{sign}: a scale or unit error"
    if ratio < 0:
        return f"opposite sign and {abs(ratio):.2g} times the size"
    return f"{100 * (ratio - 1):+.0f} %"


def _lqr(A, B, Q, R):
    import control

    K, _, _ = control.lqr(A, B, np.diag(Q), R)
    return np.ravel(K)


def compare(published: Published, plant: Plant | None = None) -> Comparison:
    """Compare a publication's matrices with the tool's (see module docstring)."""
    if plant is None:
        try:
            plant = load_plant(published.plant)
        except PlantError as exc:
            raise PublishedError(f"{published.path}: plant: {exc}") from None
    if plant.has_current_state:
        plant = plant.with_values({"motor.inductance": 0.0})  # publications use the 4-state model
    try:
        theirs = plant.with_values(published.parameters)
    except PlantError as exc:
        raise PublishedError(f"{published.path}: parameters: {exc}") from None
    A_own, B_own = linearize(theirs, published.about)
    A_cor, B_cor = linearize(plant, published.about)
    S = published.to_tool()
    Sinv = np.linalg.inv(S)
    entries: list[Entry] = []

    def add(what, pub, own, cor, scale, context="", printed=0.0):
        cause = explain(pub, own, theirs, scale=scale, printed=printed)
        if cause and context and not cause.startswith("printed as 0"):
            cause = context + cause
        entries.append(Entry(what, float(pub), float(own), float(cor), cause))

    if published.A is not None:
        A_pub = Sinv @ published.A @ S
        for i in range(4):
            scale = 1e-9 * np.abs(A_own[i]).max()
            for j in range(4):
                damping = "damping (friction, back-EMF): " if i >= 2 and j >= 2 else ""
                add(f"A[{STATE[i]}, {STATE[j]}]", A_pub[i, j], A_own[i, j], A_cor[i, j], scale, damping,
                    printed=np.abs(A_pub[i]).max())
    b_error = None
    if published.B is not None:
        B_pub = Sinv @ published.B
        scale = 1e-9 * np.abs(B_own).max()
        for i in range(4):
            add(f"B[{STATE[i]}]", B_pub[i], B_own[i, 0], B_cor[i, 0], scale, "force per volt: ")
        big = int(np.argmax(np.abs(B_own[:, 0])))
        if abs(B_pub[big]) > 0 and abs(math.log10(abs(B_pub[big] / B_own[big, 0]))) >= 2:
            b_error = math.log10(abs(B_pub[big] / B_own[big, 0]))
    if published.eigenvalues is not None:
        e_pub = np.sort(published.eigenvalues)
        e_own = np.sort(np.linalg.eigvals(A_own).real)
        e_cor = np.sort(np.linalg.eigvals(A_cor).real)
        scale = 1e-3 * np.abs(e_own).max()  # eigenvalues at 0 are printed rounded (0.0001)
        for i in range(4):
            add(f"eig {i + 1}", e_pub[i], e_own[i], e_cor[i], scale)
    K_own = K_cor = None
    if published.K is not None and published.Q is not None and published.R is not None:
        K_pub = published.K @ S
        K_own = _lqr(A_own, B_own, published.Q, published.R)
        K_cor = _lqr(A_cor, B_cor, published.Q, published.R)
        scale = 1e-9 * np.abs(K_own).max()
        context = "" if b_error is None else f"follows from B being 10^{b_error:.1f} off (LQR gains grow as B shrinks): "
        for i in range(4):
            add(f"K[{STATE[i]}]", K_pub[i], K_own[i], K_cor[i], scale, context, printed=np.abs(K_pub).max())
    return Comparison(published, plant, entries, K_own, K_cor)
