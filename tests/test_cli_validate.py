"""`invpend validate`: the table, the JSON, the verdict and its exit code."""

import json
import math
import shutil
import subprocess
import sys

import pytest

from conftest import GOOD_PLANT
from invpend.cli import main
from invpend.paths import models_dir

KEYS = {"A_analytic", "B_analytic", "A_mujoco", "B_mujoco", "max_rel_error", "poles_analytic", "poles_mujoco",
        "checks", "agree", "controllability", "controllable", "ok"}
IP01 = models_dir() / "plants" / "quanser_ip01.toml"


def test_validate_prints_matrices_poles_both_verdicts(capsys):
    assert main(["validate", "quanser_ip01"]) == 0
    out = capsys.readouterr().out
    for text in ("[A | B] analytic", "[A | B] MuJoCo", "relative error", "open-loop poles, analytic",
                 "open-loop poles, MuJoCo", "the models (analytic against MuJoCo):", "ok   continuous A, B",
                 "ok   discrete Ad, Bd", "ok   nonlinear", "the plant (analytic pair):",
                 "ok   controllable from u: PBH test at every pole"):
        assert text in out
    assert out.rstrip().endswith("verdict: analytic model and MuJoCo agree; the plant is controllable")


def test_readme_inductance_command_agrees_and_is_controllable(capsys, tmp_path):
    """The README's quick start: a copy of quanser_ip01 with 0.18 mH (the raw ctrb rank read 1 of 5)."""
    rig = tmp_path / "my_rig.toml"
    rig.write_text(IP01.read_text(encoding="utf-8"), encoding="utf-8")
    assert main(["validate", str(rig), "--set", "motor.inductance=0.00018"]) == 0
    out = capsys.readouterr().out
    assert "state [x, theta, x_dot, theta_dot, current]" in out and "ok   controllable from u" in out
    assert out.rstrip().endswith("verdict: analytic model and MuJoCo agree; the plant is controllable")


def test_validate_json_has_the_documented_keys(capsys):
    assert main(["validate", "quanser_ip01", "--json", "--about", "hanging"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert KEYS <= set(data)
    assert data["about"] == "hanging" and data["max_rel_error"] <= 1e-9
    assert data["agree"] is True and data["controllable"] is True and data["ok"] is True
    assert data["controllability"]["test"] == "PBH" and data["controllability"]["margin"] > 1e-2
    assert data["cause"] is None and set(data["checks"]) == {"continuous A, B", "discrete Ad, Bd", "nonlinear x",
                                                             "nonlinear theta"}
    assert len(data["A_analytic"]) == 4 and len(data["poles_mujoco"]) == 4
    assert data["nonlinear"]["max_abs_error_theta"] < 1e-3


def test_validate_all_covers_every_shipped_plant(capsys):
    assert main(["validate", "--all", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["command"] == "validate" and data["verdict"] == "pass"
    assert {d["plant_file"].rsplit("/", 1)[-1] for d in data["plants"]} >= {"quanser_ip01.toml", "ifam_lqr.toml", "usp_lasi.toml"}
    assert all(d["agree"] and d["controllable"] and d["ok"] for d in data["plants"])


def test_disagreement_exits_1_and_says_which_verdict_failed(capsys):
    """MuJoCo's dcmotor uses K = sqrt(Kt·Ke) for both torque and back-EMF;
    with Kt ≠ Ke the analytic model (Kt for torque, Ke for back-EMF) differs."""
    assert main(["validate", "quanser_ip01", "--set", "motor.torque_constant=0.01"]) == 1
    out = capsys.readouterr().out
    assert "FAIL continuous A, B" in out and "ok   controllable from u" in out
    assert out.rstrip().endswith(
        "verdict: analytic model and MuJoCo DISAGREE (continuous A, B, discrete Ad, Bd); the plant is controllable")


@pytest.mark.parametrize("inductance", [0.0, 0.18e-3])
def test_kt_unlike_ke_shows_the_B_error_at_its_true_size_and_names_the_cause(capsys, write_plant, inductance):
    """Kt = 1.2·Ke: MuJoCo's force per ampere is K = √(1.2)·Ke, the analytic model's 1.2·Ke, so
    they differ by 1 − 1/√1.2 = 8.71 % of the analytic entry (the row-scaled error printed 3.6e-2)."""
    path = write_plant(GOOD_PLANT.replace("torque_constant = 0.008", "torque_constant = 0.0096"))
    assert main(["validate", str(path), "--json", "--set", f"motor.inductance={inductance}"]) == 1
    data = json.loads(capsys.readouterr().out)
    true_size = 1 - 1 / math.sqrt(1.2)
    if inductance == 0:  # B carries Kt: force per volt Kt·G/R
        B, Bm = data["B_analytic"], data["B_mujoco"]
        assert abs(Bm[2][0] / B[2][0] - 1) == pytest.approx(true_size, rel=1e-6)
        assert max(max(row) for row in data["rel_error_B"]) == pytest.approx(true_size, rel=1e-6)
    else:  # B is 1/L in the current row; Kt sits in A, as force per ampere
        assert data["worst_entry"].endswith(", current]")
    assert data["max_rel_error"] == pytest.approx(true_size, rel=1e-6)
    assert data["agree"] is False and data["controllable"] is True
    assert main(["validate", str(path), "--set", f"motor.inductance={inductance}"]) == 1
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("FAIL continuous A, B"))
    assert line.startswith("FAIL continuous A, B: max relative error 8.7e-02 at ")
    assert line.endswith("(tolerance 1e-04); MuJoCo's dcmotor uses one constant K = √(Kt·Ke) = 0.008764 for torque "
                         "and back-EMF; Kt = 0.0096 N·m/A, Ke = 0.008 V·s/rad (MuJoCo's torque per ampere is "
                         "K/Kt = 0.9129 times the analytic model's, its back-EMF K/Ke = 1.095 times)")


def test_set_with_a_bad_value_exits_2(capsys):
    assert main(["validate", "quanser_ip01", "--set", "pendulum.mass=heavy"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("invpend: error: --set") and err.count("\n") == 1


@pytest.mark.parametrize("argv, message", [
    (["validate", "quanser_ip01", "--set", "pendulum.mass=1_000"],
     "invpend: error: --set 'pendulum.mass=1_000': expected FIELD=NUMBER, e.g. motor.inductance=0.00018"),
    (["validate", "quanser_ip01", "--timestep", "1_0e-3"], "invpend validate: error: argument --timestep: expected a "
                                                           "number, got '1_0e-3'"),
    (["sweep", "lqr_balance", "--samples", "1_0"], "invpend sweep: error: argument --samples: expected a whole number, "
                                                   "got '1_0'"),
    (["sweep", "lqr_balance", "--vary", "pendulum.mass=0.1,0_2"],
     "invpend: error: --vary 'pendulum.mass=0.1,0_2': SPEC must be a..b, 0.8x..1.2x, ±10%, ±0.02 or a list a,b,c"),
])
def test_a_number_with_an_underscore_is_refused(capsys, argv, message):
    """Python's float() and int() read "1_000" as 1000; no option means that."""
    assert _refused(capsys, argv) == message


def test_plant_given_as_a_path(capsys, write_plant):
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


def _refused(capsys, argv) -> str:
    """Run ``invpend ARGV`` in-process; it must exit 2 with one line on stderr and nothing on stdout."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors exit from inside parse_args
        code = exc.code
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, (code, out, err)
    return err.rstrip("\n")


@pytest.mark.parametrize("option", ["--timestep", "--nonlinear-timestep"])
@pytest.mark.parametrize("value, message", [
    ("0", "must be > 0, got '0'"),
    ("-0.001", "must be > 0, got '-0.001'"),
    ("nan", "must be a finite number, got 'nan'"),
    ("inf", "must be a finite number, got 'inf'"),
    ("0.5", "must be a physics step from 1e-06 to 0.01 s, got '0.5'"),
    ("1e-9", "must be a physics step from 1e-06 to 0.01 s, got '1e-9'"),
    ("fast", "expected a number, got 'fast'"),
])
def test_unusable_timesteps_are_bad_input_not_disagreement(capsys, option, value, message):
    assert _refused(capsys, ["validate", "quanser_ip01", option, value]) == \
        f"invpend validate: error: argument {option}: {message}"


def test_a_nonlinear_timestep_must_divide_the_run(capsys):
    assert _refused(capsys, ["validate", "quanser_ip01", "--nonlinear-timestep", "0.0003"]) == (
        "invpend: error: --nonlinear-timestep: 0.0003 s does not divide the 1 s run into whole steps "
        "(e.g. 0.0001, 0.0002, 0.0005, 0.001)")


PUBLISHED = str(models_dir() / "published" / "ifam_lqr.toml")


@pytest.mark.parametrize("option, value, why", [
    ("--about", "hanging", "the published file declares its operating point"),
    ("--timestep", "0.001", "it compares matrices, it runs no physics step"),
    ("--nonlinear-timestep", "0.001", "it runs no nonlinear model"),
])
def test_options_against_does_not_use_are_refused(capsys, option, value, why):
    assert _refused(capsys, ["validate", "--against", PUBLISHED, option, value]) == \
        f"invpend: error: {option}: not used with --against ({why})"


def _published(tmp_path, transform, name="pub.toml"):
    path = tmp_path / name
    path.write_text(transform(open(PUBLISHED, encoding="utf-8").read()), encoding="utf-8")
    return path


@pytest.mark.parametrize("transform, message", [
    (lambda t: t.replace('"cart.mass" = 0.676', '"cart.mass" = "heavy"'),
     "parameters.cart.mass: must be a finite number, got 'heavy'"),
    (lambda t: t.replace('"cart.mass" = 0.676', '"cart.mass" = true'),
     "parameters.cart.mass: must be a finite number, got True"),
    (lambda t: t.replace("R = 0.1", 'R = "big"'), "published.R: must be a finite number, got 'big'"),
    (lambda t: t.replace("R = 0.1", "R = -0.1"), "published.R: must be > 0, got -0.1"),
    (lambda t: t.replace("R = 0.1", ""), "published.K: needs the LQR weights published.Q and published.R to be compared"),
    (lambda t: t.replace("[convention]", "convention = 3\n[other]"), "convention: must be a table ([convention]), got 3"),
    (lambda t: t.replace('plant = "ifam_lqr"', "plant = 3"), "plant: must be a string, got 3"),
    (lambda t: t.replace('plant = "ifam_lqr"', 'plant = "nosuch"'),
     "plant: no plant named 'nosuch'; shipped plants: ifam_lqr, quanser_ip01, usp_lasi"),
    (lambda t: t[: t.index("[published]")] + "[published]\nR = 0.1\n", "published: nothing to compare (give A, B, eigenvalues or K)"),
    (lambda t: t.replace("[published]", "[published\n"), None),  # not TOML: the parser's own words follow
    # A misspelt key was ignored: theta_sing = -1 compared with theta_sign = +1.
    (lambda t: t.replace("\ntheta_sign = -1", "\ntheta_sing = -1"),
     "unknown key 'convention.theta_sing' (expected one of state, theta_sign, about, input)"),
    (lambda t: t.replace("\nR = 0.1", "\nR = 0.1\nRR = 5"), "unknown key 'published.RR' (expected one of A, B, "
                                                       "eigenvalues, K, Q, R)"),
    (lambda t: "plants = 'ifam_lqr'\n" + t, "unknown key 'plants' (expected one of name, plant, source, convention, "
                                             "parameters, published)"),
])
def test_a_malformed_against_file_is_one_line_naming_file_and_field(capsys, tmp_path, transform, message):
    path = _published(tmp_path, transform)
    err = _refused(capsys, ["validate", "--against", str(path)])
    expected = f"invpend: error: {path}: {message}" if message else f"invpend: error: {path}: not valid TOML: "
    assert err == expected if message else err.startswith(expected)


@pytest.mark.parametrize("plant, file_plant", [("quanser_ip01", "ifam_lqr"), ("ifam_lqr", "nosuch")])
def test_a_plant_other_than_the_files_is_noted(capsys, tmp_path, plant, file_plant):
    path = _published(tmp_path, lambda t: t.replace('plant = "ifam_lqr"', f'plant = "{file_plant}"'))
    with pytest.warns(UserWarning, match=None) as caught:
        assert main(["validate", plant, "--against", str(path)]) == 1  # it compares, with PLANT
    assert [str(w.message) for w in caught] == [f"{path}: published for plant {file_plant!r}; compared here with "
                                                f"{plant} (PLANT), as asked"]
    assert "verdict: the publication DISAGREES" in capsys.readouterr().out


def test_the_files_own_plant_named_on_the_command_line_is_not_noted(capsys, recwarn):
    assert main(["validate", str(models_dir() / "plants" / "ifam_lqr.toml"), "--against", PUBLISHED]) == 1
    assert not [w for w in recwarn if "published for plant" in str(w.message)]


@pytest.mark.parametrize("argv, what", [
    (["validate", "{plant}", "--json", "{plant}"], "the plant file"),
    (["validate", "--against", "{pub}", "--json", "{pub}"], "the published-matrices file"),
    (["validate", "{plant}", "--against", "{pub}", "--json", "{plant}"], "the plant file"),
])
def test_force_does_not_let_the_json_overwrite_an_input(capsys, tmp_path, argv, what):
    plant, pub = tmp_path / "rig.toml", _published(tmp_path, lambda t: t)
    plant.write_bytes(IP01.read_bytes())
    before = {p: p.read_bytes() for p in (plant, pub)}
    argv = [a.format(plant=plant, pub=pub) for a in argv] + ["--force"]
    err = _refused(capsys, argv)
    assert err == f"invpend: error: --json {argv[-2]}: is {what}; give the output its own file"
    assert {p: p.read_bytes() for p in before} == before


def test_an_against_file_that_is_missing_a_folder_or_binary(capsys, tmp_path):
    missing = tmp_path / "nope.toml"
    assert _refused(capsys, ["validate", "--against", str(missing)]) == f"invpend: error: {missing}: no such file"
    assert _refused(capsys, ["validate", "--against", str(tmp_path)]) == \
        f"invpend: error: {tmp_path}: is a folder, not a published-matrices file"
    binary = tmp_path / "pub.toml"
    binary.write_bytes(b"\x00\x01\xff\xfe")
    assert _refused(capsys, ["validate", "--against", str(binary)]) == f"invpend: error: {binary}: not a text (UTF-8) file"


def test_plant_or_all_but_not_both_nor_neither(capsys):
    assert _refused(capsys, ["validate"]) == "invpend: error: validate: give one PLANT or --all"
    assert _refused(capsys, ["validate", "quanser_ip01", "--all"]) == "invpend: error: validate: give one PLANT or --all"
    assert _refused(capsys, ["validate", "--all", "--against", PUBLISHED]) == \
        "invpend: error: validate: --against compares one PLANT, not --all"


@pytest.mark.parametrize("command", [["validate", "quanser_ip01"], ["show", "quanser_ip01"], ["run", "pole_placement"]])
def test_set_with_a_field_given_twice_exits_2(capsys, command):
    assert main(command + ["--set", "pendulum.mass=0.3", "--set", "pendulum.mass = 0.4"]) == 2
    assert capsys.readouterr().err == ("invpend: error: --set 'pendulum.mass = 0.4': pendulum.mass is already given by "
                                       "--set 'pendulum.mass=0.3'; give each field once\n")


def test_validate_all_names_each_plant_on_its_verdict_line(capsys):
    assert main(["validate", "--all", "-q"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"verdict: {name}: analytic model and MuJoCo agree; the plant is controllable"
        for name in ("ifam_lqr", "quanser_ip01", "usp_lasi")]


def test_a_nonlinear_mismatch_suggests_a_finer_step(capsys):
    """A desk toy (10 g at 6 cm on an 80 g cart) falls fast enough that the 0.1 ms comparison misses by 1.1 mrad;
    at the 20 µs the line suggests it agrees."""
    toy = ["validate", "quanser_ip01", "--set", "pendulum.mass=0.01", "--set", "pendulum.com_distance=0.06",
           "--set", "pendulum.inertia=1.2e-05", "--set", "cart.mass=0.08"]

    def nonlinear_line():
        return next(x for x in capsys.readouterr().out.splitlines() if "nonlinear, 10°" in x)

    assert main(toy) == 1
    line = nonlinear_line()
    assert line.startswith("FAIL") and line.endswith(
        "; a finer --nonlinear-timestep (e.g. 2e-05 s) tells the integrators' error from the models'")
    assert main(toy + ["--nonlinear-timestep", "2e-05"]) == 0 and nonlinear_line().startswith("ok")


def test_a_short_track_ends_the_nonlinear_comparison_at_the_end_stop(capsys):
    """On a 0.1 m track the 10° fall reaches MuJoCo's end stop, which the analytic model does not have: the
    comparison said the models DISAGREE (0.06 m, 0.12 rad) and blamed the timestep."""
    assert main(["validate", "quanser_ip01", "--set", "cart.travel=0.1", "--json"]) == 0
    nonlinear = json.loads(capsys.readouterr().out)["nonlinear"]
    assert nonlinear["until_end_stop"] is True and 0.5 < nonlinear["duration"] < 1.0
    assert nonlinear["max_abs_error_theta"] < 1e-3
    assert main(["validate", "quanser_ip01"]) == 0
    assert "until the cart reaches the end stop" not in capsys.readouterr().out
