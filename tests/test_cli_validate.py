"""`invpend validate`: the table, the JSON, the verdict and its exit code."""

import json
import shutil
import subprocess
import sys

from invpend.cli import main

KEYS = {"A_analytic", "B_analytic", "A_mujoco", "B_mujoco", "max_rel_error", "poles_analytic", "poles_mujoco", "controllable"}


def test_validate_prints_matrices_poles_rank_and_verdict(capsys):
    assert main(["validate", "quanser_ip01"]) == 0
    out = capsys.readouterr().out
    for text in ("[A | B] analytic", "[A | B] MuJoCo", "relative error", "open-loop poles, analytic",
                 "open-loop poles, MuJoCo", "controllability rank: 4 of 4", "nonlinear", "verdict: analytic model and MuJoCo agree"):
        assert text in out


def test_validate_json_has_the_documented_keys(capsys):
    assert main(["validate", "quanser_ip01", "--json", "--about", "hanging"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert KEYS <= set(data)
    assert data["about"] == "hanging" and data["controllable"] is True and data["max_rel_error"] <= 1e-6
    assert len(data["A_analytic"]) == 4 and len(data["poles_mujoco"]) == 4
    assert data["nonlinear"]["max_abs_error_theta"] < 1e-3


def test_validate_all_covers_every_shipped_plant(capsys):
    assert main(["validate", "--all", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {d["plant_file"].rsplit("/", 1)[-1] for d in data} >= {"quanser_ip01.toml", "ifam_lqr.toml", "usp_lasi.toml"}
    assert all(d["agree"] for d in data)


def test_disagreement_exits_1(capsys):
    """MuJoCo's dcmotor uses K = sqrt(Kt·Ke) for both torque and back-EMF;
    with Kt ≠ Ke the analytic model (Kt for torque, Ke for back-EMF) differs."""
    assert main(["validate", "quanser_ip01", "--set", "motor.torque_constant=0.01"]) == 1
    assert "DISAGREE" in capsys.readouterr().out


def test_set_with_a_bad_value_exits_2(capsys):
    assert main(["validate", "quanser_ip01", "--set", "pendulum.mass=heavy"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("invpend: error: --set") and err.count("\n") == 1


def test_plant_given_as_a_path(capsys, write_plant):
    from conftest import GOOD_PLANT

    assert main(["validate", str(write_plant(GOOD_PLANT))]) == 0
    assert "test rig" in capsys.readouterr().out


def test_console_script_bad_plant_no_traceback(write_plant):
    """The installed `invpend` script, as a user runs it."""
    path = write_plant("name = 'x'\n")
    exe = shutil.which("invpend", path=f"{sys.prefix}/bin")
    assert exe, "the invpend console script is not installed in this environment"
    result = subprocess.run([exe, "validate", str(path)], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stdout == "" and "Traceback" not in result.stderr
    assert result.stderr.strip().startswith("invpend: error:") and result.stderr.count("\n") == 1
