"""The design cache: keyed by what determines a design, plain data on disk, never in the way of a run."""

import json
import os
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest

from conftest import GOOD_PLANT
from invpend import design, design_cache, load_plant
from invpend.recipes import LQR, Integral, Kalman, Observer, PolePlacement, SwingUp, SwingUpObserver
from invpend.seeds import POLES_FINAL, rig_potentiometers

DT = 1e-3
DESIGNS = ("place", "lqr", "observer", "kalman", "integral_place", "integral_lqr")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder of the test's own; ``cache()`` lists the designs stored in it."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("INVPEND_CACHE_DIR", str(folder))

    def stored() -> set[str]:
        designs = folder / "designs"
        return {p.name for p in designs.glob("*.json")} if designs.is_dir() else set()

    return stored


def _same(a, b) -> bool:
    """Field by field, bit for bit (arrays: dtype, shape, bytes and memory layout)."""
    if type(a) is not type(b):
        return False
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and x.dtype == y.dtype
                    and x.shape == y.shape and x.tobytes() == y.tobytes() and x.strides == y.strides):
                return False
        elif x != y:
            return False
    return True


IP01 = load_plant("quanser_ip01")

RECIPES = {
    "pole placement": lambda p, dt: PolePlacement(POLES_FINAL)(p, dt, 3.5).gain,
    "digital LQR": lambda p, dt: LQR(r=0.1, digital=True)(p, dt, 6.0).gain,
    "integral": lambda p, dt: Integral(poles=(-4.0, -5.0, -6.0, -7.0, -8.0))(p, dt, 6.0).gain,
    "observer": lambda p, dt: Observer((-40.0, -41.0, -42.0, -43.0))(p, dt).design,
    "kalman": lambda p, dt: Kalman(rig_potentiometers.variances)(p, dt).design,
    "swing-up": lambda p, dt: SwingUp()(p, dt, 6.0).modes["balance"].gain,
    "swing-up observer": lambda p, dt: SwingUpObserver()(p, dt).L,
}


def _result(what, plant=IP01, dt=DT):
    return RECIPES[what](plant, dt)


@pytest.mark.parametrize("what", RECIPES)
def test_a_repeat_hits_the_cache_and_gives_bit_identical_gains(what, cache, monkeypatch):
    first = _result(what)
    assert len(cache()) == 1
    for name in DESIGNS:  # a repeat that computed would fail
        monkeypatch.setattr(design, name, lambda *a, **k: pytest.fail("computed again on a repeat"))
    again = _result(what)
    assert len(cache()) == 1
    if isinstance(first, np.ndarray):
        assert first.dtype == again.dtype and first.tobytes() == again.tobytes() and first.strides == again.strides
    else:
        assert _same(first, again), (first, again)


def test_every_result_type_round_trips_bit_for_bit():
    A, B = np.array([[0.0, 1.0], [2.0, -0.3]]), np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    for result in (design.place(A, B, (-1.0 + 1j, -1.0 - 1j)), design.lqr(A, B, np.eye(2), 0.1, dt=0.01),
                   design.integral_lqr(A, B, C, np.eye(3), 1.0, dt=0.01),
                   design.observer(A, C, (-5.0, -6.0), B=B, dt=0.01),
                   design.kalman(A, np.eye(2), C, np.eye(2) * 1e-4, np.eye(1) * 1e-6, B=B, dt=0.01)):
        back = design_cache.decode(json.loads(json.dumps(design_cache.encode(result))))
        for f in fields(result):
            x, y = getattr(result, f.name), getattr(back, f.name)
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and np.array_equal(x, y) and y.flags.c_contiguous, f.name
            else:
                assert x == y, f.name


def test_a_computed_design_is_returned_as_a_stored_one_reads_back(cache):
    """The same memory layout either way (observer gains are transposed views): a run is bit-identical, cold or warm."""
    cold = _result("swing-up observer")
    assert cold.flags.c_contiguous
    assert _same(_result("observer"), _result("observer"))


def test_a_refused_design_is_stored_and_refused_again_without_computing(cache, monkeypatch):
    """A refusal is a function of the key as a design is: the second ask raises the same class and line
    from the cache (the robust regulator takes seconds to find it does not settle)."""
    from invpend.errors import DesignError
    from invpend.robust import RobustDesignError

    calls = []

    def refuse(kind):
        def compute():
            calls.append(kind)
            raise kind(f"{kind.__name__}: no design for this key")
        return compute

    for kind in (DesignError, RobustDesignError):
        key = {"recipe": "test.refusal", "kind": kind.__name__}
        for _ in range(2):
            with pytest.raises(kind, match=f"^{kind.__name__}: no design for this key$"):
                design_cache.cached(key, refuse(kind))
    assert calls == [DesignError, RobustDesignError] and len(cache()) == 2
    with pytest.raises(KeyboardInterrupt):  # anything else is not a refusal: not stored
        design_cache.cached({"recipe": "test.interrupted"}, lambda: (_ for _ in ()).throw(KeyboardInterrupt()))
    assert len(cache()) == 2


def test_the_stored_file_is_plain_json_holding_its_key(cache):
    _result("pole placement")
    (name,) = cache()
    doc = json.loads((design_cache.cache_dir() / "designs" / name).read_text())
    key = doc["key"]
    assert key["design"]["recipe"] == "invpend.recipes.PolePlacement"
    assert key["design"]["plant"]["pendulum.mass"] == 0.21 and key["design"]["control_period"] == DT
    assert set(key["versions"]) == {"invpend", "control", "numpy", "scipy"}
    assert doc["result"]["type"] == "StateFeedback"


def test_a_changed_plant_file_misses_and_the_same_content_elsewhere_hits(cache, write_plant):
    plant = load_plant(write_plant(GOOD_PLANT, "rig.toml"))
    _result("pole placement", plant)
    same = load_plant(write_plant(GOOD_PLANT, "copy.toml"))
    _result("pole placement", same)
    assert len(cache()) == 1  # content, not path
    heavier = load_plant(write_plant(GOOD_PLANT.replace("mass = 0.2\n", "mass = 0.25\n"), "rig.toml"))
    assert heavier.pendulum.mass == 0.25
    _result("pole placement", heavier)
    assert len(cache()) == 2


def test_a_changed_recipe_parameter_misses(cache):
    PolePlacement(POLES_FINAL)(IP01, DT, 3.5)
    PolePlacement((-2.5 + 1.65j, -2.5 - 1.65j, -10.0, -8.0))(IP01, DT, 3.5)
    assert len(cache()) == 2
    PolePlacement(POLES_FINAL, digital=True)(IP01, DT, 3.5)
    assert len(cache()) == 3
    LQR(r=0.1)(IP01, DT, 6.0)
    LQR(r=0.2)(IP01, DT, 6.0)
    LQR(q=(2.0, 1.0, 1.0, 1.0), r=0.2)(IP01, DT, 6.0)
    assert len(cache()) == 6
    Kalman((1e-6, 1e-6))(IP01, DT)
    Kalman((1e-6, 2e-6))(IP01, DT)
    assert len(cache()) == 8


def test_a_design_model_enters_by_the_plant_it_gives(cache):
    PolePlacement(POLES_FINAL)(IP01, DT, 3.5)
    PolePlacement(POLES_FINAL, model=lambda p: p)(IP01, DT, 3.5)
    assert len(cache()) == 1  # the same plant believed in: the same design
    PolePlacement(POLES_FINAL, model=lambda p: p.with_values({"pendulum.mass": 0.3}))(IP01, DT, 3.5)
    assert len(cache()) == 2


def test_a_changed_control_period_misses(cache):
    a = _result("observer", dt=1e-3)
    b = _result("observer", dt=2e-3)
    assert len(cache()) == 2 and not np.array_equal(a.L, b.L)
    _result("pole placement", dt=1e-3)
    _result("pole placement", dt=5e-3)
    assert len(cache()) == 4


@pytest.mark.parametrize("library", ["invpend", "control", "numpy", "scipy"])
def test_a_changed_library_version_misses(library, cache, monkeypatch):
    _result("pole placement")
    real = design_cache.versions()
    monkeypatch.setattr(design_cache, "versions", lambda: {**real, library: real[library] + ".post1"})
    _result("pole placement")
    assert len(cache()) == 2


def test_the_invpend_version_carries_a_hash_of_the_design_code():
    version = design_cache.versions()["invpend"]
    assert "+" in version and len(version.rpartition("+")[2]) == 16
    assert design_cache.versions()["control"] not in ("", "unknown")


@pytest.mark.parametrize("damage", ["{not json", "", '{"key": 1}', "truncated", "wrong key", "bad array"])
def test_a_damaged_cache_file_falls_back_to_computing(damage, cache):
    fresh = _result("observer")
    (name,) = cache()
    path = design_cache.cache_dir() / "designs" / name
    text = path.read_text()
    doc = json.loads(text)
    if damage == "truncated":
        damage = text[: len(text) // 2]
    elif damage == "wrong key":
        doc["key"]["design"]["control_period"] = 0.5
        damage = json.dumps(doc)
    elif damage == "bad array":
        doc["result"]["fields"]["L"]["array"]["shape"] = [3, 3]
        damage = json.dumps(doc)
    path.write_text(damage)
    again = _result("observer")
    assert _same(again, fresh)
    assert json.loads(path.read_text())["key"] == json.loads(text)["key"]  # and it is stored again


def test_a_cache_that_cannot_be_written_never_breaks_a_design(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("INVPEND_CACHE_DIR", str(blocker))
    gain = _result("pole placement")
    assert gain.K.shape == (1, 4) and blocker.read_text() == "not a folder"


def test_the_cache_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("INVPEND_CACHE_DIR", str(tmp_path / "mine"))
    assert design_cache.cache_dir() == tmp_path / "mine"
    monkeypatch.delenv("INVPEND_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert design_cache.cache_dir() == tmp_path / "xdg" / "invpend"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert design_cache.cache_dir() == tmp_path / "home" / ".cache" / "invpend"


WARM_RUN = """
import sys
from invpend.cli import main
code = main(["run", "pole_placement"])
loaded = sorted(m for m in ("control", "invpend.design", "scipy.signal", "matplotlib") if m in sys.modules)
print("LOADED", ",".join(loaded))
sys.exit(code)
"""


def test_a_warm_run_does_not_import_python_control(tmp_path):
    env = {**os.environ, "INVPEND_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        proc = subprocess.run([sys.executable, "-c", WARM_RUN], capture_output=True, text=True, env=env, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        return proc.stdout.strip().splitlines()[-1].removeprefix("LOADED").strip()

    assert "invpend.design" in run()  # cold: designed, and stored
    assert list((tmp_path / "cache" / "designs").glob("*.json"))
    assert run() == ""  # warm: neither python-control nor what it drags in
