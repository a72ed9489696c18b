"""The entry points: ``invpend`` and ``python -m invpend``, the package's version, a lazy ``import invpend``."""

import subprocess
import sys
from importlib.metadata import version

import invpend


def test_python_dash_m_runs_the_command_line():
    result = subprocess.run([sys.executable, "-m", "invpend", "plants"], capture_output=True, text=True)
    assert result.returncode == 0 and "quanser_ip01" in result.stdout


def test_no_command_is_one_line_with_a_hint():
    result = subprocess.run([sys.executable, "-m", "invpend"], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr == "invpend: error: the following arguments are required: command (see invpend --help)\n"


def test_the_version_is_the_package_metadata():
    assert invpend.__version__ == version("invpend")


def test_import_invpend_loads_neither_mujoco_nor_numpy_until_used():
    code = ("import sys, invpend; assert 'mujoco' not in sys.modules and 'numpy' not in sys.modules; "
            "invpend.load_plant('quanser_ip01'); assert 'mujoco' not in sys.modules; "
            "invpend.build_model(invpend.load_plant('quanser_ip01')); assert 'mujoco' in sys.modules")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_a_ctrl_c_after_the_command_finished_is_ignored():
    """The wrapper ignores SIGINT once the command has returned (Python's shutdown is not the user's work)."""
    code = ("import signal, sys; sys.argv = ['invpend', 'plants']; from invpend.__main__ import main; "
            "code = main(); assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN; sys.exit(code)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0
