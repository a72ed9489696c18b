"""`invpend identify motor`: least squares with honest uncertainty."""

from pathlib import Path

import numpy as np
import pytest

from invpend.cli import main
from invpend.identify import BenchData, fit_motor, read_bench_csv
from invpend.params import load_plant
from invpend.paths import models_dir

QUADRO1 = models_dir().parent / "examples" / "seed001_quadro1.csv"
R_TRUE, KE_TRUE, F_TRUE, B_TRUE = 2.0, 0.012, 2e-3, 1e-6


def synthetic_bench(seed: int, rows: int = 24) -> BenchData:
    """Steady state of a known motor under varied load, measured with noise."""
    rng = np.random.default_rng(seed)
    V = np.linspace(2, 12, rows)
    load = rng.uniform(0, 0.02, rows)  # N·m: the current then varies enough to separate R from Ke
    # Kt·i = F + B·ω + load, V = R·i + Ke·ω  ⇒  ω = (V − R·(F + load)/Kt) / (Ke + R·B/Kt)
    w = (V - R_TRUE * (F_TRUE + load) / KE_TRUE) / (KE_TRUE + R_TRUE * B_TRUE / KE_TRUE)
    i = (F_TRUE + B_TRUE * w + load) / KE_TRUE
    return BenchData(V + rng.normal(0, 0.02, rows), i + rng.normal(0, 0.005, rows), w)


def test_recovers_R_and_Ke_within_their_intervals_over_many_seeds():
    covered_R = covered_Ke = 0
    for seed in range(100):
        fit = fit_motor(synthetic_bench(seed))
        covered_R += fit.resistance.contains(R_TRUE)
        covered_Ke += fit.back_emf_constant.contains(KE_TRUE)
    # A 95 % interval should hold the truth about 95 times in 100.
    assert 88 <= covered_R <= 100 and 88 <= covered_Ke <= 100


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_well_conditioned_bench_raises_no_alarm_about_R_or_Ke(seed):
    fit = fit_motor(synthetic_bench(seed))
    assert fit.resistance.relative < 0.1
    assert not [w for w in fit.warnings if w.startswith(("R is", "Ke is"))]


def test_seed001_data_give_ke_near_6e_3_and_flag_R():
    fit = fit_motor(read_bench_csv(QUADRO1), spin_down_tau=2.0, spin_down_from=1786.0)
    assert fit.back_emf_constant.value == pytest.approx(6.19e-3, rel=0.01)
    assert not fit.back_emf_constant.contains(4.4e-4)  # seed 001's printed value is far outside
    assert any("R is poorly determined" in w and "locked-rotor" in w for w in fit.warnings)
    assert fit.inertia == pytest.approx(8.5e-6, rel=0.02)
    block = fit.toml(pinion_radius=0.006, voltage_limit=12.0)
    assert block.startswith("[motor]") and "back_emf_constant = 0.006189" in block
    assert "coulomb_friction = 0.003893" in block and "viscous_friction = 7.598e-07" in block


def test_the_printed_motor_block_loads_with_its_frictions(tmp_path):
    """Seed 001's F = 3.89e-3 N·m reaches the plant, reflected to the cart as F·Kg/r."""
    fit = fit_motor(read_bench_csv(QUADRO1), spin_down_tau=2.0, spin_down_from=1786.0)
    path = tmp_path / "rig.toml"
    path.write_text('name = "rig"\nsource = "bench"\ngravity = 9.81\n[cart]\nmass = 0.5\nviscous_friction = 0.0\n'
                    'travel = 0.8\n[pendulum]\nmass = 0.1\ncom_distance = 0.2\nviscous_friction = 0.0\n'
                    + fit.toml(gear_ratio=3.0, pinion_radius=0.006, voltage_limit=12.0))
    plant = load_plant(path)
    assert plant.motor.coulomb_friction == pytest.approx(fit.coulomb.value, rel=1e-3)
    assert plant.coulomb_limits[0] == pytest.approx(fit.coulomb.value * 3.0 / 0.006, rel=1e-3)
    assert plant.motor.viscous_friction == pytest.approx(fit.viscous.value, rel=1e-3)
    negative = fit_motor(BenchData(2.0 * np.array([0.9, 0.8, 0.7, 0.6]) + 0.01 * np.array([100.0, 200, 300, 400]),
                                   np.array([0.9, 0.8, 0.7, 0.6]), np.array([100.0, 200, 300, 400])))
    assert "viscous_friction = 0.0   # N·m·s/rad at the shaft; the fit gave" in negative.toml()


def test_cli_prints_estimates_warning_and_toml(capsys):
    assert main(["identify", "motor", str(QUADRO1)]) == 0
    out = capsys.readouterr().out
    assert "Ke (= Kt)              0.006189" in out and "warning: R is poorly determined" in out and "[motor]" in out


BAD = {  # text of the file, the message after "invpend: error: FILE: "
    "missing column": ("voltage,current\n1,0.5\n2,0.6\n3,0.7\n", "missing column speed (header has: voltage, current)"),
    "missing column, header quoted as written": ("Voltage [V],Current [A]\n1,0.5\n2,0.6\n3,0.7\n",
                                                 "missing column speed (header has: Voltage [V], Current [A])"),
    "a column in another unit": ("voltage [V],current [mA],speed [rad/s]\n1,500,10\n2,900,25\n3,1400,40\n",
                                 "column 'current [mA]': give current in A, not mA"),
    "non-numeric cell": ("voltage,current,speed\n1,0.5,10\n2,abc,20\n3,0.7,30\n",
                         "line 3, column current: not a number: 'abc'"),
    # The line of the file, counting comments, blank lines and the header.
    "after comments": ("# bench, 2026\n\n# V, A, rad/s\nvoltage,current,speed\n1,0.5,10\n2,0.6,inf\n",
                       "line 6, column speed: not finite: 'inf'"),
    "too few rows": ("voltage,current,speed\n1,0.5,10\n2,0.6,20\n", "2 data rows; the fit needs at least 3"),
    "constant column": ("voltage,current,speed\n5,0.5,10\n5,0.6,20\n5,0.7,30\n",
                        "column voltage is constant (5); it must vary across the rows"),
    # Python's float() reads "0_67" as 67; a cell of digits with an underscore is a typing mistake.
    "underscore in a number": ("voltage,current,speed\n1,0.5,10\n2,0_67,20\n3,0.7,30\n",
                               "line 3, column current: not a number: '0_67'"),
    "digits of another script": ("voltage,current,speed\n1,0.5,10\n2,0.6,٢٠\n3,0.7,30\n",
                                 "line 3, column speed: not a number: '٢٠'"),
    # One absurd cell made the fit say "current and speed are proportional", naming no row.
    "absurd value": ("voltage,current,speed\n1,0.5,10\n2,1e300,20\n3,0.7,30\n",
                     "line 3, column current: must be in [-10000, 10000] A, got 1e+300"),
    "largest float": ("voltage,current,speed\n1,0.5,10\n2,0.6,20\n3,0.7,-1.7e308\n",
                      "line 4, column speed: must be in [-1e+06, 1e+06] rad/s, got -1.7e+308"),
    "empty cell": ("voltage,current,speed\n1,0.5,10\n2,0.6\n3,0.7,30\n", "line 3, column speed: not a number: ''"),
    "extra cell": ("voltage,current,speed\n1,0.5,10\n2,0.6,20,7\n3,0.7,30\n", "line 3: 4 cells, the header has 3 (a shifted row?)"),
    "PNG": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00", "line 3: a NUL byte; not a text (CSV) file"),
    "NUL": (b"voltage,current,speed\n1,0.5,10\n2,0.6\x00,20\n", "line 3: a NUL byte; not a text (CSV) file"),
    "not UTF-8": (b"voltage,current,speed\n1,0.5,10\n# r\xe9sistance\n", "line 3: not UTF-8 text (byte 0xe9); "
                                                                         "expected a CSV file"),
    "current proportional to speed": ("voltage,current,speed\n1,0.1,10\n2,0.2,20\n4,0.4,40\n",
                                      "current and speed are proportional across the rows, so R and Ke cannot be "
                                      "separated; add rows at other loads, or a locked-rotor test (ω = 0)"),
}


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_bench_data_one_line_exit_2(kind, tmp_path, capsys):
    text, expected = BAD[kind]
    path = tmp_path / "bench.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert main(["identify", "motor", str(path)]) == 2
    assert capsys.readouterr().err == f"invpend: error: {path}: {expected}\n"


def test_a_folder_is_not_a_bench_file(tmp_path, capsys):
    assert main(["identify", "motor", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"invpend: error: {tmp_path}: is a folder, not a CSV file\n"


@pytest.mark.parametrize("option, value, expected", [
    ("--spin-down-tau", "-2", "argument --spin-down-tau: must be > 0, got '-2'"),
    ("--spin-down-tau", "0", "argument --spin-down-tau: must be > 0, got '0'"),
    ("--spin-down-from", "-100", "argument --spin-down-from: must be > 0, got '-100'"),
    ("--gear-ratio", "0", "argument --gear-ratio: must be > 0, got '0'"),
    ("--pinion-radius", "-0.006", "argument --pinion-radius: must be > 0, got '-0.006'"),
    ("--voltage-limit", "nan", "argument --voltage-limit: must be a finite number, got 'nan'"),
    ("--inductance", "-0.001", "argument --inductance: must be >= 0, got '-0.001'"),
    ("--gear-ratio", "1_0", "argument --gear-ratio: expected a number, got '1_0'"),
])
def test_unphysical_options_are_refused(capsys, option, value, expected):
    with pytest.raises(SystemExit) as stop:  # argparse's own errors exit from inside parse_args
        main(["identify", "motor", str(QUADRO1), option, value])
    assert stop.value.code == 2
    assert capsys.readouterr().err == f"invpend identify motor: error: {expected}\n"


@pytest.mark.parametrize("option, value, expected", [
    ("--inductance", "1e9", "--inductance: motor.inductance: must be in [0, 10] H, got 1e+09"),
    ("--pinion-radius", "5", "--pinion-radius: motor.pinion_radius: must be in [0.0001, 1] m, got 5"),
    ("--gear-ratio", "1e9", "--gear-ratio: motor.gear_ratio: must be in [0.001, 10000], got 1e+09"),
    ("--voltage-limit", "1e12", "--voltage-limit: motor.voltage_limit: must be in (0, 100000] V, got 1e+12"),
])
def test_options_for_the_motor_block_are_held_to_the_plant_files_ranges(tmp_path, capsys, option, value, expected):
    """The [motor] block printed with them would be refused by the plant loader; refused before the fit, and the
    --json file is not written."""
    out = tmp_path / "fit.json"
    assert main(["identify", "motor", str(QUADRO1), option, value, "--json", str(out)]) == 2
    assert capsys.readouterr() == ("", f"invpend: error: {expected}\n")
    assert not out.exists()


def test_force_does_not_let_the_json_overwrite_the_bench_data(tmp_path, capsys):
    data = tmp_path / "bench.csv"
    data.write_bytes(QUADRO1.read_bytes())
    assert main(["identify", "motor", str(data), "--json", str(data), "--force"]) == 2
    assert capsys.readouterr() == ("", f"invpend: error: --json {data}: is the bench data; give the output its own "
                                       "file\n")
    assert data.read_bytes() == QUADRO1.read_bytes()


def test_spin_down_speed_without_its_time_is_refused(capsys):
    assert main(["identify", "motor", str(QUADRO1), "--spin-down-from", "1786"]) == 2
    assert capsys.readouterr().err == "invpend: error: --spin-down-from: needs --spin-down-tau (the time the spin-down took)\n"


def test_a_negative_resistance_is_a_negative_verdict(tmp_path, capsys):
    """Rows where V = −1 Ω·i + 0.01 V·s/rad·ω exactly: the fit is exact, and unphysical."""
    i, w = np.array([0.5, 0.8, 0.6, 0.9]), np.array([100.0, 200.0, 300.0, 400.0])
    path = tmp_path / "bench.csv"
    path.write_text("voltage,current,speed\n" + "".join(f"{v:.17g},{a:.17g},{s:.17g}\n" for v, a, s in zip(-i + 0.01 * w, i, w)))
    assert main(["identify", "motor", str(path), "--spin-down-tau", "2"]) == 1
    out, err = capsys.readouterr()
    assert err == ""
    assert ("warning: R came out -1 Ω, which is not physical (it must be > 0); the [motor] block below would be "
            "refused: measure R with a locked-rotor test (shaft held, ω = 0, then R = V/I).") in out
    assert "verdict: not a physical motor (motor.resistance = -1 is outside [0.0001, 100000] Ω)" in out


def test_a_resistance_a_plant_file_refuses_is_a_negative_verdict(tmp_path):
    """R > 0 but below the plant files' 1e-4 Ω: the printed [motor] block would be refused, so the fit is not
    physical (it exited 0)."""
    i, w = np.array([0.5, 0.8, 0.6, 0.9]), np.array([100.0, 200.0, 300.0, 400.0])
    fit = fit_motor(BenchData(1e-5 * i + 0.01 * w, i, w))
    assert fit.refusal.startswith("motor.resistance = 1e-05 is outside [0.0001, 100000] Ω") and not fit.physical


def test_no_inertia_when_the_fitted_friction_would_not_slow_the_motor():
    """Torque Ke·i falls with speed (negative B) or a negative Coulomb term: no J, never a negative one."""
    i, w = np.array([0.9, 0.8, 0.7, 0.6]), np.array([100.0, 200.0, 300.0, 400.0])
    fit = fit_motor(BenchData(2.0 * i + 0.01 * w, i, w), spin_down_tau=2.0)
    assert fit.inertia is None and fit.physical
    assert "No inertia: the fitted viscous friction is not positive, so the spin-down cannot be read." in fit.warnings
    # Ke·i = F + B·ω with Ke = 0.01, F = −1e-3 N·m, B = 2e-5 N·m·s: from 50 rad/s the fitted friction is
    # zero, so a spin-down from there could never end.
    i = np.array([0.1, 0.3, 0.5, 0.7])
    fit = fit_motor(BenchData(2.0 * i + 0.01 * w, i, w), spin_down_tau=2.0, spin_down_from=50.0)
    assert fit.coulomb.value < 0 < fit.viscous.value and fit.inertia is None
    assert any(x.startswith("No inertia: with the fitted friction") for x in fit.warnings)


def test_a_header_may_carry_the_si_units(tmp_path):
    plain, with_units = tmp_path / "plain.csv", tmp_path / "units.csv"
    rows = "1,0.5,10\n2,0.9,25\n3,1.4,40\n4,1.8,55\n5,2.2,70\n"
    plain.write_text("voltage,current,speed\n" + rows, encoding="utf-8")
    with_units.write_text("Voltage [V], current [A], speed [rad/s]\n" + rows, encoding="utf-8")
    a, b = read_bench_csv(plain), read_bench_csv(with_units)
    assert all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("voltage", "current", "speed"))


def test_three_bench_rows_say_r_is_poorly_determined_with_its_95_interval(tmp_path):
    """Quadro 1's first three rows: R's standard error is 9 %, but its 95 % interval (t with one degree of freedom)
    reaches below zero: the warning quotes the interval and the [motor] block carries the tag."""
    rows = [line for line in (Path("examples") / "seed001_quadro1.csv").read_text().splitlines()
            if line and not line.startswith("#")][:4]
    path = tmp_path / "three.csv"
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    fit = fit_motor(read_bench_csv(path))
    assert fit.resistance.low < 0 < fit.resistance.relative < 0.1
    assert any(w.startswith(f"R is poorly determined (95 %: {fit.resistance.low:.3g} … ") for w in fit.warnings)
    assert "(poorly determined: see the warnings)" in fit.toml(gear_ratio=1.0).splitlines()[3]


def test_a_locked_rotor_row_serves_r_and_leaves_the_friction_alone(tmp_path):
    """A row at ω = 0 (the shaft held) pins R; it must not enter the friction fit, whose torque it is not."""
    R, Ke, F, B = 5.0, 0.004, 1e-4, 1e-7
    speeds = np.linspace(200.0, 2000.0, 8)
    rows = [(R * (F + B * w) / Ke + Ke * w, (F + B * w) / Ke, w) for w in speeds] + [(2.0, 2.0 / R, 0.0)]
    path = tmp_path / "bench.csv"
    path.write_text("voltage,current,speed\n" + "".join(f"{v:.17g},{i:.17g},{w:.17g}\n" for v, i, w in rows))
    fit = fit_motor(read_bench_csv(path))
    assert fit.resistance.value == pytest.approx(R, rel=1e-9) and fit.back_emf_constant.value == pytest.approx(Ke, rel=1e-9)
    assert fit.coulomb.value == pytest.approx(F, rel=1e-6) and fit.viscous.value == pytest.approx(B, rel=1e-6)
