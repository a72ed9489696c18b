"""`invpend run` / `invpend list` and the scenario scripts as a user runs them."""

import json
import subprocess
import sys

from conftest import GOOD_PLANT
from invpend.cli import main
from invpend.paths import scenarios_dir


def test_list_names_every_scenario_with_a_line(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("pole_placement", "pole_placement_slow"):
        assert any(line.startswith(name + " ") for line in out.splitlines())


def test_run_prints_the_table_and_exits_0_on_pass(capsys, tmp_path):
    path = tmp_path / "pp.json"
    assert main(["run", "pole_placement", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "cart_rise_time" in out and "verdict: PASS" in out and "u_peak_commanded" in out
    data = json.loads(path.read_text())
    assert data["verdict"] == "pass"
    rows = {row["metric"]: row for row in data["metrics"]}
    assert rows["cart_rise_time"]["pass"] and rows["cart_rise_time"]["limit"] == 1.0


def test_a_failing_spec_exits_1(capsys):
    """The final pole set cut to 1 s: the pendulum has not settled, so the spec fails."""
    assert main(["run", "pole_placement", "--duration", "1.0"]) == 1
    assert "verdict: FAIL" in capsys.readouterr().out


def test_reproduced_failure_passes(capsys):
    assert main(["run", "pole_placement_slow"]) == 0
    out = capsys.readouterr().out
    assert "FAIL (expected)" in out and "verdict: PASS" in out


def test_run_on_a_users_plant_file(capsys, write_plant):
    path = write_plant(GOOD_PLANT)
    code = main(["run", "pole_placement", "--plant", str(path), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert data["plant"] == "test rig" and code in (0, 1) and data["metrics"]


def test_bad_input_exits_2(capsys, write_plant):
    assert main(["run", "no_such_scenario"]) == 2
    assert main(["run", "pole_placement", "--plant", str(write_plant("name = 1\n"))]) == 2
    assert main(["run", "pole_placement", "--duration", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("invpend: error:") == 3 and "Traceback" not in err


def test_scenario_script_runs_standalone(tmp_path):
    script = scenarios_dir() / "pole_placement_slow.py"
    result = subprocess.run([sys.executable, str(script), "--json", str(tmp_path / "s.json")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "verdict: PASS" in result.stdout
    assert json.loads((tmp_path / "s.json").read_text())["expect_fail"] == ["cart_rise_time", "pendulum_settling_time"]
