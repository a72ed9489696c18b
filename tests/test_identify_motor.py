"""`invpend identify motor`: least squares with honest uncertainty."""

import numpy as np
import pytest

from invpend.cli import main
from invpend.identify import BenchData, fit_motor, read_bench_csv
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


def test_cli_prints_estimates_warning_and_toml(capsys):
    assert main(["identify", "motor", str(QUADRO1)]) == 0
    out = capsys.readouterr().out
    assert "Ke (= Kt)              0.006189" in out and "warning: R is poorly determined" in out and "[motor]" in out


BAD = {
    "missing column": ("voltage,current\n1,0.5\n2,0.6\n3,0.7\n", "missing column speed"),
    "non-numeric cell": ("voltage,current,speed\n1,0.5,10\n2,abc,20\n3,0.7,30\n", "row 3, column current: not a number"),
    "too few rows": ("voltage,current,speed\n1,0.5,10\n2,0.6,20\n", "2 data rows; the fit needs at least 3"),
    "constant column": ("voltage,current,speed\n5,0.5,10\n5,0.6,20\n5,0.7,30\n", "column voltage is constant"),
    "empty cell": ("voltage,current,speed\n1,0.5,10\n2,0.6\n3,0.7,30\n", "row 3, column speed: not a number"),
}


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_bench_data_one_line_exit_2(kind, tmp_path, capsys):
    text, expected = BAD[kind]
    path = tmp_path / "bench.csv"
    path.write_text(text)
    assert main(["identify", "motor", str(path)]) == 2
    err = capsys.readouterr().err
    assert expected in err and str(path) in err and err.count("\n") == 1
