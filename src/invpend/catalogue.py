"""The scenario catalogue: which scenarios exist, what each one is, and loading one.

Scenario scripts live in ``scenarios/NAME.py``; each assigns the module-level
``SCENARIO`` (see :mod:`invpend.scenario`). Listing them runs none of them:
a script's summary is read from its text, as the string literal given as
``summary=`` in the call assigned to ``SCENARIO`` — ``Scenario(...,
summary="...")``, or ``replace(load_scenario("other"), summary="...")`` for
a variation of another scenario. Loading one scenario executes its script
only (and what it imports). This module imports nothing heavy: ``invpend
list`` costs the import of the package and reading a dozen small files.
"""

from __future__ import annotations

import ast
import importlib.util
import traceback
from dataclasses import replace
from pathlib import Path

from invpend.errors import InvpendError
from invpend.paths import scenarios_dir

__all__ = ["SummaryError", "load_scenario", "read_summary", "scenario_names", "scenario_path", "summaries"]


class SummaryError(InvpendError):
    """A scenario script whose summary cannot be read without running it."""


def scenario_names() -> list[str]:
    """Names of the scenario scripts in ``scenarios/`` (files starting with ``_`` are helpers)."""
    return sorted(p.stem for p in scenarios_dir().glob("*.py") if not p.stem.startswith("_"))


def scenario_path(name: str) -> Path:
    """The script of scenario ``name``, or ``name`` itself when it is the path of a ``.py`` script (a user's
    own, outside ``scenarios/``); an unknown name is an error naming the known ones."""
    if name.endswith(".py"):
        path = Path(name).resolve()  # absolute: a sweep's worker processes load it by this text too
        if not path.is_file():
            raise InvpendError(f"{name}: no such scenario script")
        return path
    path = scenarios_dir() / f"{name}.py"
    if not path.is_file():
        raise InvpendError(f"no scenario named {name!r}; see `invpend list` ({', '.join(scenario_names())}), or give "
                           "the path of a script of your own (NAME.py)")
    return path


def read_summary(path: str | Path) -> str:
    """The summary of a scenario script, read from its source without executing it.

    Raises:
        SummaryError: the script has no module-level ``SCENARIO = call(...)``
            whose ``summary=`` keyword is a string literal.
    """
    path = Path(path)
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError) as exc:
        raise SummaryError(f"{path}: cannot be read: {exc}") from None
    for node in tree.body:
        if isinstance(node, ast.AnnAssign):
            targets, value = [node.target], node.value
        elif isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        else:
            continue
        if not any(isinstance(t, ast.Name) and t.id == "SCENARIO" for t in targets):
            continue
        if not isinstance(value, ast.Call):
            raise SummaryError(f"{path}: SCENARIO is not assigned a call such as Scenario(..., summary=\"...\")")
        for keyword in value.keywords:
            if keyword.arg == "summary":
                if isinstance(keyword.value, ast.Constant) and isinstance(keyword.value.value, str):
                    return keyword.value.value
                raise SummaryError(f"{path}, line {keyword.value.lineno}: summary= must be a string literal "
                                   "(it is read without running the script)")
        raise SummaryError(f"{path}, line {value.lineno}: the call assigned to SCENARIO has no summary= keyword")
    raise SummaryError(f"{path}: assigns no module-level SCENARIO")


def summaries() -> dict[str, str]:
    """Every scenario's name and summary, in name order, without running the scripts.

    A script whose summary is not a literal (a user's script may compute it)
    is loaded instead, that one alone.
    """
    out = {}
    for name in scenario_names():
        try:
            out[name] = read_summary(scenarios_dir() / f"{name}.py")
        except SummaryError:
            out[name] = load_scenario(name).summary
    return out


def _where_it_failed(exc: BaseException, path: Path) -> str:
    """"line N: " of the script where loading it failed (its own line, not the library's), or ""."""
    if isinstance(exc, SyntaxError) and exc.lineno:
        return f"line {exc.lineno}: "
    lines = [frame.lineno for frame in traceback.extract_tb(exc.__traceback__) if Path(frame.filename) == path]
    return f"line {lines[-1]}: " if lines else ""


def load_scenario(name: str):
    """The ``SCENARIO`` of ``scenarios/<name>.py``, or of the script at the path ``name`` (``….py``): a
    :class:`~invpend.scenario.Scenario`, by executing that script."""
    from invpend.scenario import Scenario  # the runner's data model, only when a scenario is loaded

    path = scenario_path(name)
    spec = importlib.util.spec_from_file_location(f"invpend_scenario_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except (InvpendError, KeyboardInterrupt):
        raise
    except BaseException as exc:  # noqa: BLE001 (SystemExit too: a script's sys.exit is not the command's)
        if path.parent == scenarios_dir():
            raise  # a shipped script's error is a bug: its traceback
        text = exc.msg if isinstance(exc, SyntaxError) else exc
        raise InvpendError(f"{path}: {_where_it_failed(exc, path)}{type(exc).__name__}: {text}") from None
    scenario = getattr(module, "SCENARIO", None)
    if scenario is None:
        raise InvpendError(f"{path}: defines no SCENARIO")
    if not isinstance(scenario, Scenario):
        raise InvpendError(f"{path}: SCENARIO is of type {type(scenario).__name__}; it must be an invpend.scenario.Scenario")
    if not isinstance(scenario.plant, str):
        raise InvpendError(f"{path}: SCENARIO's plant= must be a shipped plant's name or a plant file's path, got "
                           f"{type(scenario.plant).__name__}")
    beside = path.parent / scenario.plant
    if path.parent != scenarios_dir() and scenario.plant.endswith(".toml") and beside.is_file():
        scenario = replace(scenario, plant=str(beside))  # a user's script names its rig relative to itself
    return scenario
