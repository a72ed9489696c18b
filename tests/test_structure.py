"""The package's shape: what each module and the light commands import, the size of the loop's functions.

Each import check runs in a fresh interpreter (a module imported by an
earlier test would hide what the next one pulls in) and reads sys.modules.
"""

import ast
import json
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import invpend
from invpend.catalogue import load_scenario, read_summary, scenario_names
from invpend.paths import scenarios_dir

PACKAGE = Path(invpend.__file__).parent
MODULES = sorted(f"invpend.{m.name}" for m in pkgutil.iter_modules(invpend.__path__))

DESIGN_LIBRARIES = ("control", "scipy.signal", "matplotlib")
"""python-control and what it drags in (scipy.signal; matplotlib through control.timeplot): about a second."""

IMPORTS_CONTROL = {
    "invpend.design": "the design functions themselves, on python-control",
}
"""Modules whose import loads python-control, and why.

Every other module imports it only inside the function that computes with
it, so importing the module costs nothing: invpend.recipes (a design not in
the design cache, through invpend.design), invpend.published
(``validate --against``: the tool's LQR next to a published one),
invpend.plots (matplotlib, only to draw a sweep's scatter plot).
"""

LIGHT_COMMANDS = (["list"], ["plants"], ["--help"])
NOT_AT_START = ("control", "rerun", "numba", "scipy.signal", "matplotlib", "invpend.design", "invpend.recipes",
                "invpend.scenario", "invpend.sim")
"""What a light command must not load: the design stack, the recorder, the compiled loop, the runner."""


def _loaded_after(code: str) -> tuple[set[str], subprocess.CompletedProcess]:
    """Run ``code`` in a fresh interpreter; the modules loaded at its end, and the process."""
    probe = code + "\nimport json as _j, sys as _s\nprint('\\nMODULES ' + _j.dumps(sorted(_s.modules)))\n"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    assert proc.returncode == 0, proc.stderr
    line = next(s for s in reversed(proc.stdout.splitlines()) if s.startswith("MODULES "))
    return set(json.loads(line[len("MODULES "):])), proc


def test_the_module_list_is_the_package():
    assert "invpend.sim" in MODULES and "invpend.design" in MODULES and len(MODULES) > 20
    assert set(IMPORTS_CONTROL) <= set(MODULES)


@pytest.mark.parametrize("module", MODULES)
def test_importing_a_module_loads_python_control_only_if_it_designs(module):
    loaded, _ = _loaded_after(f"import {module}")
    heavy = sorted(lib for lib in DESIGN_LIBRARIES if lib in loaded)
    if module in IMPORTS_CONTROL:
        assert "control" in loaded, f"{module} is listed as importing python-control but does not: update the list"
    else:
        assert not heavy, f"importing {module} loads {heavy}; import them inside the function that needs them"


@pytest.mark.parametrize("argv", LIGHT_COMMANDS, ids=" ".join)
def test_light_commands_import_neither_the_design_stack_nor_rerun_nor_numba(argv):
    code = ("import sys\nfrom invpend.cli import main\n"
            f"try:\n    code = main({argv!r})\nexcept SystemExit as exc:\n    code = exc.code\n"
            "assert code in (0, None), code\n")
    loaded, proc = _loaded_after(code)
    assert proc.stdout.strip(), "the command printed nothing"
    # every scenario script imports invpend.scenario and invpend.recipes: neither loaded, no script ran
    assert not [m for m in NOT_AT_START if m in loaded], sorted(m for m in NOT_AT_START if m in loaded)


REFUSED_SWEEPS = {
    "a field that does not exist": ["--vary", "pendulm.mass=0.5x..2x", "--out", "NEW"],
    "a range from high to low": ["--vary", "pendulum.mass=2x..0.5x", "--out", "NEW"],
    "a folder holding results": ["--vary", "pendulum.mass=0.5x..2x", "--out", "HELD"],
}


@pytest.mark.parametrize("options", REFUSED_SWEEPS.values(), ids=REFUSED_SWEEPS)
def test_a_refused_sweep_is_refused_before_the_sampling_loads_scipy_stats(options, tmp_path):
    """A bad --vary, or an --out holding an earlier sweep's results: one line, before scipy.stats' 0.6 s import."""
    (tmp_path / "held").mkdir()
    (tmp_path / "held" / "results.csv").write_text("index\n")
    folders = {"NEW": str(tmp_path / "new"), "HELD": str(tmp_path / "held")}
    argv = ["sweep", "pole_placement", "--samples", "2", *(folders.get(o, o) for o in options)]
    code = ("from invpend.cli import main\n"
            f"try:\n    code = main({argv!r})\nexcept SystemExit as exc:\n    code = exc.code\n"
            "assert code == 2, code\n")
    loaded, proc = _loaded_after(code)
    assert "invpend: error:" in proc.stderr and "Traceback" not in proc.stderr
    assert "scipy.stats" not in loaded


def _functions(tree):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            start = min([node.lineno] + [d.lineno for d in node.decorator_list])
            yield node.name, node.lineno, node.end_lineno - start + 1


def test_no_function_of_the_loop_is_over_60_lines():
    path = PACKAGE / "sim.py"
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    functions = list(_functions(tree))
    assert functions, "sim.py defines no function?"
    long = [f"{name} (line {line}): {n} lines" for name, line, n in functions if n > 60]
    assert not long, f"{path.name}: {', '.join(long)}"


def test_the_function_length_count_includes_nested_functions():
    tree = ast.parse("def outer():\n    def inner():\n" + "        x = 1\n" * 70 + "    return inner\n")
    sizes = {name: n for name, _, n in _functions(tree)}
    assert sizes == {"outer": 73, "inner": 71}


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_summary_is_read_without_running_its_script(name):
    """`invpend list` reads the summaries statically; this fails when a script computes its summary."""
    summary = read_summary(scenarios_dir() / f"{name}.py")  # SummaryError: make summary= a string literal
    scenario = load_scenario(name)
    assert summary == scenario.summary and scenario.name == name


def test_a_submodule_is_reached_from_import_invpend_alone():
    """The README's `invpend.rigs.random_rig(77, drive="force")` after `import invpend` raised AttributeError: the
    lazy attributes knew only the API's names."""
    code = ("import invpend; print(invpend.rigs.random_rig(77, drive='force').to_toml().splitlines()[0])\n"
            "try:\n    invpend.no_such_module\nexcept AttributeError as e:\n    print(e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.startswith('name = "random rig') and "module 'invpend' has no attribute 'no_such_module'" in out
