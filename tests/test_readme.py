"""Every command in README.md's code blocks runs, from the README itself, with its documented exit code.

Commands are read from the file, so a new one is covered without editing
this test:

- in a ``sh`` block, every line that is not a comment;
- in an untyped block, every line starting with ``$ `` (continued by a
  trailing ``\\``); an ``invpend: error:`` line right after it is the
  documented message, compared exactly;
- a ``python`` block is run as a script.

A command must exit 0 unless its line's comment says ``# exits N``. They run
in order in one scratch folder that holds the repository's ``models`` and
``examples`` and a ``.venv/bin`` pointing at this interpreter's, so each runs
exactly as written. The set-up block (install, test) is what ``.ci/run``
runs; it is checked against that script instead of being run here.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
SETUP = ("pip install", "-m pytest")


def _blocks() -> list[tuple[str, list[str]]]:
    """(language, lines) of every fenced block."""
    blocks, language, lines = [], None, []
    for line in README.splitlines():
        if line.startswith("```"):
            if language is None:
                language, lines = line[3:].strip(), []
            else:
                blocks.append((language, lines))
                language = None
        elif language is not None:
            lines.append(line)
    return blocks


def _commands() -> list[tuple[str, int, str | None]]:
    """(command, expected exit code, documented error line or None), in README order."""
    out = []
    for language, lines in _blocks():
        if language == "sh":
            cmds = [(line, None) for line in lines if line.strip() and not line.lstrip().startswith("#")]
        elif language == "":
            cmds, k = [], 0
            while k < len(lines):
                if lines[k].startswith("$ "):
                    command = lines[k][2:]
                    while command.rstrip().endswith("\\") and k + 1 < len(lines):
                        k += 1
                        command = command.rstrip()[:-1] + " " + lines[k].strip()
                    shown = lines[k + 1] if k + 1 < len(lines) and lines[k + 1].startswith("invpend: error:") else None
                    cmds.append((command, shown))
                k += 1
        else:
            continue
        for command, shown in cmds:
            if any(s in command for s in SETUP):
                continue
            m = re.search(r"#\s*exits (\d+)", command)
            out.append((command, int(m[1]) if m else 0, shown))
    return out


def test_the_readme_has_commands_to_run():
    commands = [c for c, _, _ in _commands()]
    assert len(commands) >= 15 and any("invpend run" in c for c in commands)


def test_the_setup_block_is_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    setup = next(lines for language, lines in _blocks() if language == "sh" and any("pip install" in x for x in lines))
    for line in setup:
        for part in line.split("&&"):
            assert part.strip() in ci, part


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    folder = tmp_path_factory.mktemp("readme")
    for name in ("models", "examples"):
        (folder / name).symlink_to(ROOT / name)
    (folder / ".venv").mkdir()
    (folder / ".venv" / "bin").symlink_to(Path(sys.executable).parent)
    return folder


def _env(folder: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{folder / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"  # `invpend` as in the README
    env["RERUN_ANALYTICS"] = "false"
    return env


def test_every_readme_command_exits_as_documented(scratch):
    failures = []
    for command, expected, shown in _commands():
        result = subprocess.run(["bash", "-c", command], cwd=scratch, env=_env(scratch), capture_output=True,
                                text=True, timeout=600)
        if result.returncode != expected:
            failures.append(f"{command!r}: exit {result.returncode}, README says {expected}\n{result.stderr[-2000:]}")
        elif "Traceback" in result.stderr:
            failures.append(f"{command!r}: printed a traceback\n{result.stderr[-2000:]}")
        elif shown is not None and result.stderr.strip() != shown:
            failures.append(f"{command!r}: printed {result.stderr.strip()!r}, README shows {shown!r}")
    assert not failures, "\n\n".join(failures)


def test_every_readme_python_block_runs(scratch):
    for language, lines in _blocks():
        if language == "python":
            result = subprocess.run([sys.executable, "-c", "\n".join(lines)], cwd=scratch, env=_env(scratch),
                                    capture_output=True, text=True, timeout=300)
            assert result.returncode == 0, result.stderr


def test_commands_are_parsed_with_their_exit_codes():
    parsed = {shlex.split(c)[1] if c.startswith("$") else c: code for c, code, _ in _commands()}
    assert any(code == 1 for code in parsed.values()) and any(code == 2 for code in parsed.values())
