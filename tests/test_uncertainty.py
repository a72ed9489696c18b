"""Uncertainty as data: the [uncertainty] table, --uncertain, the vertex polytope and the norm-bounded model."""

import dataclasses
import itertools
import json

import numpy as np
import pytest

from conftest import GOOD_PLANT
from invpend import PlantError, load_plant, plant_names
from invpend.cli import main
from invpend.model import linearize_discrete
from invpend.params import UncertainRange, uncertainty_set, with_uncertainty
from invpend.sampling import parse_vary, samples_for
from invpend.uncertainty import covers, dimensions, fit_norm_bounded, norm_bounded, polytope

TABLE = """
[uncertainty]
"pendulum.mass" = "0.7x..1.5x"
"cart.viscous_friction" = "0..5"
motor.resistance = "2 .. 3"
"""


def test_the_table_parses_into_si_ranges_in_file_order(write_plant):
    p = load_plant(write_plant(GOOD_PLANT + TABLE))
    assert [r.field for r in p.uncertainty] == ["pendulum.mass", "cart.viscous_friction", "motor.resistance"]
    mass = p.uncertain("pendulum.mass")
    assert mass.low == pytest.approx(0.14) and mass.high == pytest.approx(0.30) and mass.unit == "kg"
    assert p.uncertain("cart.viscous_friction") == UncertainRange("cart.viscous_friction", 0.0, 5.0)
    assert mass.relative == "0.7x..1.5x"
    assert p.uncertain("motor.resistance") == UncertainRange("motor.resistance", 2.0, 3.0)  # unquoted dotted key
    assert p.uncertain("cart.mass") is None


def test_the_table_leaves_the_plant_values_alone_and_with_values_keeps_it(write_plant):
    plain, ranged = load_plant(write_plant(GOOD_PLANT, "a.toml")), load_plant(write_plant(GOOD_PLANT + TABLE, "b.toml"))
    assert ranged == plain and plain.uncertainty == ()
    assert all(ranged.value(f) == plain.value(f) for f in ("pendulum.mass", "cart.viscous_friction", "motor.resistance"))
    changed = ranged.with_values({"cart.viscous_friction": 0.2, "motor.resistance": 2.8})
    assert changed.cart.viscous_friction == 0.2 and changed.uncertainty == ranged.uncertainty  # absolute: kept
    heavier = ranged.with_values({"pendulum.mass": 0.25})  # relative, 0.7x..1.5x: about the new value
    assert heavier.uncertain("pendulum.mass") == UncertainRange("pendulum.mass", 0.7 * 0.25, 1.5 * 0.25, "0.7x..1.5x")
    assert heavier.uncertainty[1:] == ranged.uncertainty[1:]


def _bad(write_plant, table: str) -> str:
    path = write_plant(GOOD_PLANT + "[uncertainty]\n" + table)
    with pytest.raises(PlantError) as info:
        load_plant(path)
    message = str(info.value)
    assert "\n" not in message
    return message.replace(str(path), "FILE")


FIELDS = ("gravity, cart.mass, cart.viscous_friction, cart.travel, cart.coulomb_friction, pendulum.mass, "
          "pendulum.com_distance, pendulum.inertia, pendulum.viscous_friction, pendulum.coulomb_friction, "
          "motor.torque_constant, motor.back_emf_constant, motor.resistance, motor.inductance, motor.rotor_inertia, "
          "motor.gear_ratio, motor.pinion_radius, motor.voltage_limit, motor.viscous_friction, "
          "motor.coulomb_friction")

BAD_TABLES = {
    "unknown field": ('"pendulum.colour" = "0..1"\n',
                      f'FILE: uncertainty."pendulum.colour" = "0..1": unknown field \'pendulum.colour\' '
                      f"(expected one of {FIELDS})"),
    "a force field on a motor plant": ('"force.gain" = "1..2"\n',
                                       f'FILE: uncertainty."force.gain" = "1..2": unknown field \'force.gain\' '
                                       f"(expected one of {FIELDS})"),
    "bad range": ('"pendulum.mass" = "1.5x..0.7x"\n',
                  'FILE: uncertainty."pendulum.mass" = "1.5x..0.7x": the range must run from low to high'),
    "not a uniform range": ('"pendulum.mass" = "±10%"\n',
                            'FILE: uncertainty."pendulum.mass" = "±10%": expected a uniform range a..b (absolute) '
                            "or 0.8x..1.2x (relative to the nominal 0.2 kg)"),
    "relative about zero": ('"motor.inductance" = "0.5x..2x"\n',
                            'FILE: uncertainty."motor.inductance" = "0.5x..2x": the nominal motor.inductance is 0, '
                            "so a relative range is empty; give an absolute one, e.g. 0.1..0.3"),
    "an inductance range from 0": ('"motor.inductance" = "0..0.001"\n',
                                   'FILE: uncertainty."motor.inductance" = "0..0.001": the current is a state only '
                                   "when motor.inductance > 0, so this range mixes 4- and 5-state models; give a "
                                   "range above 0 on a plant with inductance"),
    "twice": ('"pendulum.mass" = "0.1..0.3"\npendulum.mass = "0.15..0.25"\n',
              'FILE: uncertainty."pendulum.mass": given twice; give each field once'),
    "twice, with a blank": ('"pendulum.mass" = "0.1..0.3"\n"pendulum.mass " = "0.15..0.25"\n',
                            'FILE: uncertainty."pendulum.mass": given twice; give each field once'),
    "out of physical range": ('"pendulum.mass" = "-0.1..0.3"\n',
                              'FILE: uncertainty."pendulum.mass" = "-0.1..0.3": the low end -0.1 is outside the '
                              "physical range (pendulum.mass: must be in [0.0001, 10000] kg, got -0.1)"),
    "high end out of physical range": ('"cart.viscous_friction" = "0..2e4"\n',
                                       'FILE: uncertainty."cart.viscous_friction" = "0..2e4": the high end 20000 is '
                                       "outside the physical range (cart.viscous_friction: must be in [0, 10000] "
                                       "N·s/m, got 20000)"),
    "a number, not a range": ('"pendulum.mass" = 0.2\n',
                              'FILE: uncertainty."pendulum.mass": must be a range string such as "0.8x..1.2x" or '
                              '"0.1..0.3", got 0.2'),
}


@pytest.mark.parametrize("kind", list(BAD_TABLES))
def test_a_bad_table_is_refused_in_one_line_naming_file_and_field(kind, write_plant):
    table, expected = BAD_TABLES[kind]
    assert _bad(write_plant, table) == expected


def test_an_uncertainty_that_is_not_a_table_is_refused(write_plant):
    path = write_plant('uncertainty = "pendulum.mass"\n' + GOOD_PLANT)
    with pytest.raises(PlantError) as info:
        load_plant(path)
    assert str(info.value) == (f'{path}: [uncertainty] must be a table of "FIELD" = "RANGE", '
                               'e.g. "pendulum.mass" = "0.8x..1.2x"')


def test_a_bad_table_makes_the_cli_exit_2_with_one_line(write_plant, capsys):
    path = write_plant(GOOD_PLANT + '[uncertainty]\n"pendulum.mass" = "2x..1x"\n')
    assert main(["show", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == (f'invpend: error: {path}: uncertainty."pendulum.mass" = "2x..1x": '
                                 "the range must run from low to high\n")


SETS = """
[uncertainty_sets.hot]
"cart.viscous_friction" = "2..8"
"pendulum.inertia" = "0.9x..1.1x"
"""


def test_a_named_set_replaces_and_adds_to_the_table_and_survives_set_and_uncertain(write_plant, capsys):
    p = load_plant(write_plant(GOOD_PLANT + TABLE + SETS))
    hot = uncertainty_set(p, "hot")
    assert [r.field for r in hot.uncertainty] == ["pendulum.mass", "cart.viscous_friction", "motor.resistance",
                                                  "pendulum.inertia"]
    assert hot.uncertain("cart.viscous_friction") == UncertainRange("cart.viscous_friction", 2.0, 8.0)
    assert hot.uncertain("pendulum.mass") == p.uncertain("pendulum.mass") and hot == p  # the values untouched
    assert uncertainty_set(p.with_values({"cart.mass": 1.0}), "hot").uncertainty == hot.uncertainty
    narrowed = uncertainty_set(with_uncertainty(p, ["pendulum.mass=0.9x..1.1x"]), "hot")  # on the overridden table
    assert narrowed.uncertain("pendulum.mass").high == pytest.approx(0.22)
    with pytest.raises(PlantError, match=r"no uncertainty set 'cold' \(\[uncertainty_sets.cold\]\); it has: hot$"):
        uncertainty_set(p, "cold")
    assert main(["show", str(p.path)]) == 0
    assert ("uncertainty set hot ([uncertainty_sets.hot]): the above with cart.viscous_friction 2..8 N·s/m, "
            "pendulum.inertia") in capsys.readouterr().out


def test_a_bad_named_set_is_refused_in_one_line_naming_the_set_and_field(write_plant):
    path = write_plant(GOOD_PLANT + '[uncertainty_sets.hot]\n"cart.viscous_friction" = "8..2"\n')
    with pytest.raises(PlantError) as info:
        load_plant(path)
    assert str(info.value) == (f'{path}: uncertainty_sets.hot."cart.viscous_friction" = "8..2": '
                               "the range must run from low to high")
    path = write_plant('uncertainty_sets = "hot"\n' + GOOD_PLANT, "flat.toml")
    with pytest.raises(PlantError, match=r"uncertainty_sets must hold named tables, e.g. \[uncertainty_sets.worn_drive\]"):
        load_plant(path)


def test_usp_lasi_states_its_stressed_set_in_its_file():
    plant = load_plant("usp_lasi")
    gain = uncertainty_set(plant, "worn_drive").uncertain("force.gain")
    assert (gain.low, gain.high) == pytest.approx((0.15 * plant.force.gain, 1.2 * plant.force.gain))


def test_uncertain_replaces_and_adds_ranges():
    p = load_plant("quanser_ip01")
    q = with_uncertainty(p, ["pendulum.mass=0.5x..2x", "motor.resistance = 2..3"])
    fields = [r.field for r in q.uncertainty]
    assert fields == [r.field for r in p.uncertainty] + ["motor.resistance"]  # replaced in place, added at the end
    assert q.uncertain("pendulum.mass").low == pytest.approx(0.105) and q.uncertain("pendulum.mass").high == 0.42
    assert q.uncertain("cart.viscous_friction") == p.uncertain("cart.viscous_friction")
    assert q == p and p.uncertain("pendulum.mass").high == 0.24  # the original is unchanged


@pytest.mark.parametrize("item, expected", [
    ("pendulum.mass", "expected FIELD=RANGE, e.g. pendulum.mass=0.8x..1.2x"),
    ("pendulum.colour=0..1", "unknown field 'pendulum.colour'"),
    ("pendulum.mass=2x..1x", "the range must run from low to high"),
    ("pendulum.mass=0.5x...2x", "write a range with two dots, a..b or 0.8x..1.2x"),  # read as 0.5x to .2x
    ("pendulum.mass=0.1,0.2", "expected a uniform range a..b (absolute) or 0.8x..1.2x (relative to the nominal 0.21 kg)"),
    ("pendulum.mass=0..1", "the low end 0 is outside the physical range (pendulum.mass: must be in [0.0001, 10000] kg, got 0)"),
])
def test_uncertain_refuses_bad_items_in_one_line(item, expected):
    with pytest.raises(PlantError) as info:
        with_uncertainty(load_plant("quanser_ip01"), [item])
    assert str(info.value).startswith(f"--uncertain {item!r}: {expected}")


def test_uncertain_refuses_a_field_given_twice():
    with pytest.raises(PlantError) as info:
        with_uncertainty(load_plant("usp_lasi"), ["force.gain=1..2", "force.gain=3..4"])
    assert str(info.value) == ("--uncertain 'force.gain=3..4': force.gain is already given by "
                               "--uncertain 'force.gain=1..2'; give each field once")


def test_the_range_parser_is_the_one_of_sweep_vary():
    p = load_plant("quanser_ip01")
    for spec in ("0.8x..1.2x", "0.1..0.3", "0.9x..0.3"):
        d, r = parse_vary(f"pendulum.mass={spec}", p), with_uncertainty(p, [f"pendulum.mass={spec}"]).uncertain("pendulum.mass")
        assert (d.low, d.high) == (r.low, r.high)


def test_show_prints_the_uncertainty_table(capsys):
    assert main(["show", "quanser_ip01"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    head = lines.index(next(s for s in lines if s.startswith("uncertainty (")))
    assert lines[head + 1].split() == ["field", "nominal", "low", "high", "unit"]
    assert lines[head + 2].split() == ["pendulum.mass", "0.21", "0.2", "0.24", "kg"]
    assert lines[head + 5].split() == ["cart.viscous_friction", "0", "0", "5", "N·s/m"]
    assert "32 vertices" in lines[head + 7] and "covers every vertex" in lines[head + 7]


def test_show_with_uncertain_overrides_the_file(capsys):
    assert main(["show", "quanser_ip01", "--uncertain", "pendulum.mass=0.5x..2x",
                 "--uncertain", "motor.resistance=2..3"]) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert rows["pendulum.mass"][-4:] == ["0.21", "0.105", "0.42", "kg"]
    assert rows["motor.resistance"][-4:] == ["2.6", "2", "3", "Ω"]


def test_show_marks_a_range_that_does_not_hold_the_nominal(capsys):
    """A rig file copied and edited keeps its old absolute ranges: show says which no longer hold the value."""
    assert main(["show", "quanser_ip01", "--set", "pendulum.com_distance=0.45", "--json", "-"]) == 0
    rows = {r["field"]: r for r in json.loads(capsys.readouterr().out)["uncertainty"]}
    assert not rows["pendulum.com_distance"]["nominal_inside"] and rows["pendulum.mass"]["nominal_inside"]
    assert main(["show", "quanser_ip01", "--set", "pendulum.com_distance=0.45"]) == 0
    marked = [line.split()[0] for line in capsys.readouterr().out.splitlines() if "the nominal is outside" in line]
    assert marked == ["pendulum.com_distance"]


def test_show_says_when_nothing_is_uncertain(write_plant, capsys):
    assert main(["show", str(write_plant(GOOD_PLANT))]) == 0
    assert "uncertainty: none declared" in capsys.readouterr().out


def test_shipped_plants_declare_uncertainty_holding_their_nominal(shipped_plant):
    assert 3 <= len(shipped_plant.uncertainty) <= 6
    for r in shipped_plant.uncertainty:
        assert r.low <= shipped_plant.value(r.field) <= r.high, r.field


# --- the polytope and the norm-bounded model -------------------------------------------------------------------


def _generated_plant(write_plant):
    """A motor plant with inductance (5 states) and six uncertain fields, ranges drawn from a seeded generator."""
    rng = np.random.default_rng(14)
    fields = ["pendulum.mass", "pendulum.com_distance", "cart.mass", "motor.resistance", "motor.inductance",
              "pendulum.viscous_friction"]
    items = []
    for f in fields:
        lo, hi = sorted(rng.uniform(0.5, 1.6, 2))
        items.append(f"{f}={lo:.4f}x..{hi:.4f}x")
    p = load_plant(write_plant(GOOD_PLANT.replace("inductance = 0.0", "inductance = 0.002")))
    return with_uncertainty(p, items)


def test_the_polytope_has_2_to_the_k_vertices_from_linearize_discrete(shipped_plant):
    poly = polytope(shipped_plant, 1e-3)
    ranges = shipped_plant.uncertainty
    assert len(poly.vertices) == 2 ** len(ranges) and poly.fields == tuple(r.field for r in ranges)
    F0, G0 = linearize_discrete(shipped_plant, 1e-3, "upright")
    np.testing.assert_array_equal(poly.F, F0)
    np.testing.assert_array_equal(poly.G, G0)
    for vertex, ends in zip(poly.vertices, itertools.product(*((r.low, r.high) for r in ranges))):
        values = dict(zip(poly.fields, ends))
        assert vertex.values == values
        F, G = linearize_discrete(shipped_plant.with_values(values), 1e-3, "upright")
        np.testing.assert_array_equal(vertex.F, F)
        np.testing.assert_array_equal(vertex.G, G)
    assert len({tuple(v.values.values()) for v in poly.vertices}) == len(poly.vertices)


def test_the_polytope_about_hanging_uses_that_operating_point():
    p = load_plant("usp_lasi")
    poly = polytope(p, 2e-3, "hanging")
    F, G = linearize_discrete(p.with_values(poly.vertices[-1].values), 2e-3, "hanging")
    np.testing.assert_array_equal(poly.vertices[-1].F, F)
    np.testing.assert_array_equal(poly.vertices[-1].G, G)


def test_interior_samples_are_seeded_inside_the_box_and_are_the_sweeps_latin_hypercube():
    p = load_plant("usp_lasi")
    a, b = polytope(p, 1e-3, samples=20, seed=3), polytope(p, 1e-3, samples=20, seed=3)
    assert [s.values for s in a.samples] == [s.values for s in b.samples]
    assert [s.values for s in a.samples] == [s.values for s in samples_for(dimensions(p), 20, 3)]
    u = polytope(p, 1e-3, samples=20, seed=3, sampling="uniform")
    assert u.sampling == "uniform" and [s.values for s in u.samples] != [s.values for s in a.samples]
    for poly in (a, u):
        for s in poly.samples:
            assert all(r.low <= s.values[r.field] <= r.high for r in p.uncertainty)
            F, G = linearize_discrete(p.with_values(s.values), 1e-3, "upright")
            np.testing.assert_array_equal(s.F, F)
    # Latin hypercube: each field's 20 values fall one in each twentieth of its range
    for r in p.uncertainty:
        bins = sorted(int((s.values[r.field] - r.low) / (r.high - r.low) * 20) for s in a.samples)
        assert bins == list(range(20))


def _assert_covers(poly, model):
    cover = covers(model, poly)
    assert cover.covered
    assert cover.largest_delta <= 1 + 1e-9 and cover.largest_residual <= 1e-9
    assert cover.largest_delta == pytest.approx(1.0, abs=1e-9)  # scaled to the vertex that needs most
    for vertex, delta in zip(poly.vertices, cover.deltas):  # the Δ found reproduces the vertex model
        F, G = model.model(delta)
        scale = max(np.linalg.norm(np.hstack([v.F - poly.F, v.G - poly.G]), 2) for v in poly.vertices)
        assert np.linalg.norm(np.hstack([F - vertex.F, G - vertex.G]), 2) <= 1e-9 * scale
    return cover


def test_the_norm_bounded_model_covers_every_vertex_of_every_shipped_plant(shipped_plant):
    poly = polytope(shipped_plant, 1e-3)
    model = norm_bounded(poly)
    n = poly.F.shape[0]
    assert model.H.shape[0] == n and model.E_F.shape[1] == n and model.E_G.shape[1] == 1
    cover = _assert_covers(poly, model)
    assert all(d.shape == (model.H.shape[1], model.E.shape[0]) for d in cover.deltas)
    assert model.H.shape[1] <= n and np.linalg.matrix_rank(model.H) == model.H.shape[1]
    assert np.linalg.matrix_rank(model.E) == model.E.shape[0]


def test_the_norm_bounded_model_covers_a_generated_plant(write_plant):
    plant = _generated_plant(write_plant)
    poly = polytope(plant, 1e-3, samples=50, seed=1)
    assert poly.F.shape == (5, 5) and len(poly.vertices) == 64
    _assert_covers(poly, norm_bounded(poly))
    with_samples = norm_bounded(poly, include_samples=True)
    cover = covers(with_samples, poly.deviations("all"))
    assert cover.covered and cover.largest_delta <= 1 + 1e-9


def test_a_deviation_outside_the_model_is_not_covered():
    poly = polytope(load_plant("quanser_ip01"), 1e-3)
    model = norm_bounded(poly)
    D = poly.deviations()
    too_big = covers(model, 1.5 * D)
    assert not too_big.covered and too_big.largest_delta == pytest.approx(1.5)
    elsewhere = np.zeros_like(D[:1])
    elsewhere[0, 0, 0] = np.abs(D).max()  # δF[x, x]: no range moves it
    off = covers(model, np.concatenate([D, elsewhere]))
    assert not off.covered and off.largest_residual > 0.1


def test_zero_uncertainty_gives_a_zero_model(write_plant):
    for plant in (load_plant(write_plant(GOOD_PLANT)),
                  with_uncertainty(dataclasses.replace(load_plant("quanser_ip01"), uncertainty=()),
                                   ["cart.travel=0.5..1", "motor.voltage_limit=3..12"])):  # no effect on F, G
        poly = polytope(plant, 1e-3)
        model = norm_bounded(poly)
        np.testing.assert_array_equal(model.H @ model.E, np.zeros((4, 5)))
        cover = covers(model, poly)
        assert cover.covered and cover.largest_delta == 0 and cover.largest_residual == 0
    assert len(polytope(load_plant(write_plant(GOOD_PLANT)), 1e-3).vertices) == 1


def test_fit_norm_bounded_takes_any_deviations():
    rng = np.random.default_rng(0)
    F, G = np.eye(3), np.ones((3, 1))
    D = rng.normal(size=(7, 3, 4))
    model = fit_norm_bounded(F, G, D)
    cover = covers(model, D)
    assert cover.covered and cover.largest_delta == pytest.approx(1.0)


def test_the_model_module_does_not_import_python_control():
    import subprocess
    import sys

    code = "import sys, invpend.uncertainty; print('control' in sys.modules, 'scipy.signal' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


@pytest.mark.parametrize("name", plant_names())
def test_figures_per_shipped_plant(name):
    """The covering figures the README and the report quote (h = 1 ms, upright)."""
    poly = polytope(load_plant(name), 1e-3)
    cover = covers(norm_bounded(poly), poly)
    assert cover.largest_delta <= 1 + 1e-9 and cover.largest_residual < 1e-12


def test_uncertain_on_a_scenario_that_reads_no_uncertainty_is_refused(capsys):
    """`--uncertain` changes nothing for pole_placement: refused (exit 2), naming the scenarios it serves."""
    assert main(["run", "pole_placement", "--uncertain", "pendulum.mass=0.9x..1.1x"]) == 2
    assert capsys.readouterr().err == ("invpend: error: --uncertain: pole_placement does not use the plant's "
                                       "uncertainty (its runs would be the same); the scenarios that do: "
                                       "robust_balance, robust_filtering, robust_tracking\n")
