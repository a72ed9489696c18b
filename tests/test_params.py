"""Plant files: the shipped ones load, and bad ones are refused in one line."""


import pytest

from conftest import GOOD_PLANT
from invpend import PlantError, load_plant, plant_names
from invpend.paths import plants_dir
from invpend.rigs import random_rig
from invpend.cli import main


def test_three_seed_rigs_are_shipped():
    assert {"quanser_ip01", "ifam_lqr", "usp_lasi"} <= set(plant_names())


def test_quanser_values_and_derived_quantities():
    p = load_plant("quanser_ip01")
    assert p.cart.mass == 0.45 and p.pendulum.mass == 0.21 and p.gravity == 9.8
    assert p.motor.transmission == pytest.approx(3.7 / 0.00635)
    # Seed 000, Appendix A: Mtc = mc + Jm·Kg²/r².
    assert p.cart_mass_total == pytest.approx(0.45 + 3.87e-7 * 3.7**2 / 0.00635**2)
    assert p.input_limit == 6.0
    assert p.state_names == ("x", "theta", "x_dot", "theta_dot")


def test_usp_lasi_is_force_driven_with_gain_8():
    p = load_plant("usp_lasi")
    assert p.motor is None and p.force.gain == 8.0
    assert p.input_limit == p.force.command_limit == 5.0


def test_ifam_has_inductance_so_current_is_a_state():
    p = load_plant("ifam_lqr")
    assert p.has_current_state and p.state_names[-1] == "current"


def test_default_inertia_is_a_uniform_rod(write_plant):
    p = load_plant(write_plant(GOOD_PLANT))
    assert p.pendulum.inertia == pytest.approx(0.2 * 0.6**2 / 12)


def test_with_values_changes_and_rechecks():
    p = load_plant("quanser_ip01")
    q = p.with_values({"pendulum.mass": 0.3, "motor.inductance": 1e-4})
    assert q.pendulum.mass == 0.3 and q.has_current_state and p.pendulum.mass == 0.21
    with pytest.raises(PlantError) as info:
        p.with_values({"pendulum.mass": -1.0})
    # The message says what was changed, so the plant file is not blamed for it.
    assert str(info.value).endswith("quanser_ip01.toml with pendulum.mass = -1: pendulum.mass: "
                                    "must be in [0.0001, 10000] kg, got -1")
    with pytest.raises(PlantError, match="no field 'force.gain'"):
        p.with_values({"force.gain": 1.0})


def _replace(text, old, new):
    assert old in text
    return text.replace(old, new)


BAD = {
    "unknown key": (_replace(GOOD_PLANT, "mass = 0.5", "mass = 0.5\ncolour = 1.0"), "unknown key 'cart.colour'"),
    "unknown section": (GOOD_PLANT + "[wheels]\nn = 4\n", "unknown key 'wheels'"),
    "missing key": (_replace(GOOD_PLANT, "travel = 0.8\n", ""), "cart.travel: missing"),
    "missing section": (GOOD_PLANT.split("[pendulum]")[0] + "[motor]" + GOOD_PLANT.split("[motor]")[1], "[pendulum]: missing"),
    "wrong type": (_replace(GOOD_PLANT, "resistance = 2.5", 'resistance = "2.5 ohm"'), "motor.resistance: must be a number"),
    "boolean as number": (_replace(GOOD_PLANT, "gravity = 9.81", "gravity = true"), "gravity: must be a number"),
    "non-finite": (_replace(GOOD_PLANT, "inductance = 0.0", "inductance = nan"), "motor.inductance: must be finite"),
    "infinite": (_replace(GOOD_PLANT, "voltage_limit = 6.0", "voltage_limit = inf"), "motor.voltage_limit: must be finite"),
    "negative mass": (_replace(GOOD_PLANT, "mass = 0.2", "mass = -0.2"),
                      "pendulum.mass: must be in [0.0001, 10000] kg, got -0.2"),
    "absurd mass": (_replace(GOOD_PLANT, "mass = 0.2", "mass = 1e300"),
                    "pendulum.mass: must be in [0.0001, 10000] kg, got 1e+300"),
    "tiny mass": (_replace(GOOD_PLANT, "mass = 0.5", "mass = 1e-300"), "cart.mass: must be in [0.001, 10000] kg, got 1e-300"),
    "integer too large for a float": (_replace(GOOD_PLANT, "gear_ratio = 4.0", "gear_ratio = " + "9" * 400),
                                      "motor.gear_ratio: must be in [0.001, 10000], got an integer of 400 digits"),
    "balanced pendulum without inertia": (_replace(GOOD_PLANT, "com_distance = 0.3", "com_distance = 0"),
                                          "pendulum.inertia: missing (needed when pendulum.com_distance = 0"),
    "travel too short": (_replace(GOOD_PLANT, "travel = 0.8", "travel = 0.0"), "cart.travel: must be in [0.01, 100] m, got 0"),
    "zero voltage limit": (_replace(GOOD_PLANT, "voltage_limit = 6.0", "voltage_limit = 0"),
                           "motor.voltage_limit: must be in (0, 100000] V, got 0"),
    "negative friction": (_replace(GOOD_PLANT, "viscous_friction = 0.1", "viscous_friction = -1.131e-5"),
                          "cart.viscous_friction: must be in [0, 10000] N·s/m, got -1.131e-05"),
    "both drives": (GOOD_PLANT + "[force]\ngain = 1.0\ncommand_limit = 5.0\n", "exactly one of [motor] or [force], found both"),
    "neither drive": (GOOD_PLANT.split("[motor]")[0], "exactly one of [motor] or [force], found neither"),
    "missing name": (GOOD_PLANT.replace('name = "test rig"\n', ""), "name: missing"),
    "name of two lines": (GOOD_PLANT.replace('name = "test rig"', 'name = "test\\nrig"'),
                          "name: must be one line of text without control characters, got 'test\\nrig'"),
    "not TOML": (GOOD_PLANT + "this is = = not toml\n", "not valid TOML"),
}


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_plant_file_gives_one_line_naming_file_and_field(kind, write_plant):
    text, expected = BAD[kind]
    path = write_plant(text)
    with pytest.raises(PlantError) as info:
        load_plant(path)
    message = str(info.value)
    assert expected in message
    assert message.startswith(str(path)) and "\n" not in message


def test_unknown_plant_name_lists_the_shipped_ones():
    with pytest.raises(PlantError, match="no plant named 'nope'; shipped plants: .*quanser_ip01"):
        load_plant("nope")


def test_missing_file():
    with pytest.raises(PlantError, match="no such file"):
        load_plant("/nonexistent/rig.toml")


@pytest.mark.parametrize("kind", ["negative mass", "both drives", "not TOML"])
def test_cli_exits_2_with_one_line_and_no_traceback(kind, write_plant, capsys):
    path = write_plant(BAD[kind][0])
    assert main(["validate", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and str(path) in err and "Traceback" not in err


def test_a_file_that_is_not_utf8_is_refused_in_one_line(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD_PLANT.replace("test rig", "test rig \xe9").encode("latin-1"))
    with pytest.raises(PlantError) as info:
        load_plant(path)
    assert str(info.value) == f"{path}: not UTF-8 text (byte 0xe9 at position 17)"


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + GOOD_PLANT.encode())
    assert load_plant(path).name == "test rig"


def test_shipped_plants_lie_inside_every_range(shipped_plant):
    """The ranges are meant to hold every real rig: the shipped ones lie well inside (a decade from each end)."""
    from invpend.params import field_names, field_spec

    for dotted in field_names():
        section = dotted.rpartition(".")[0]
        if section and getattr(shipped_plant, section) is None:
            continue
        spec, value = field_spec(dotted), shipped_plant.value(dotted)
        if value > 0:
            assert spec.low * 10 <= value <= spec.high / 10, dotted


def test_an_uncertainty_table_is_a_known_section_and_leaves_the_values(write_plant):
    plain = load_plant(write_plant(GOOD_PLANT, "plain.toml"))
    ranged = load_plant(write_plant(GOOD_PLANT + '[uncertainty]\n"pendulum.mass" = "0.8x..1.2x"\n', "ranged.toml"))
    assert ranged == plain and [r.field for r in ranged.uncertainty] == ["pendulum.mass"]
    with pytest.raises(PlantError, match=r"unknown key 'wheels' \(expected one of .*uncertainty"):
        load_plant(write_plant(GOOD_PLANT + "[wheels]\nn = 4\n"))


def test_a_force_drive_is_limited_in_its_command_so_less_gain_is_less_force():
    """A worn drive (a sweep's or a campaign's sample with less gain) keeps |u| ≤ command_limit: its force falls."""
    p = load_plant("usp_lasi")
    worn = p.with_values({"force.gain": 0.15 * p.force.gain})
    assert worn.input_limit == p.input_limit == 5.0
    assert worn.force.gain * worn.input_limit == pytest.approx(0.15 * 40.0)


def test_an_old_force_limit_is_refused_with_the_command_limit_that_keeps_it(tmp_path):
    text = (plants_dir() / "usp_lasi.toml").read_text().replace("command_limit = 5.0", "limit = 40.0")
    path = tmp_path / "old.toml"
    path.write_text(text)
    with pytest.raises(PlantError, match=r"old.toml: force.limit \(a force, N\) is no longer read: give "
                                         r"force.command_limit.*; command_limit = 5 keeps 40 N at gain 8$"):
        load_plant(path)


@pytest.mark.parametrize("make", [lambda: load_plant("usp_lasi"), lambda: load_plant("ifam_lqr"),
                                  lambda: random_rig(77, drive="force"), lambda: random_rig(3)])
def test_a_plant_written_as_toml_loads_back_the_same(make, tmp_path):
    """`Plant.to_toml()`: a generated rig becomes a plant file the command line takes, every value and range kept."""
    plant = make()
    path = tmp_path / "rig.toml"
    path.write_text(plant.to_toml(), encoding="utf-8")
    again = load_plant(path)
    assert again == plant and again.uncertainty == plant.uncertainty
    assert again.uncertainty_sets == plant.uncertainty_sets


def test_a_relative_uncertain_range_follows_its_nominal_and_an_absolute_one_stays(write_plant):
    """`--set pendulum.mass=0.3` on a file whose pendulum mass is "0.8x..1.2x" uncertain: the range is 0.8–1.2 of
    0.3 kg, in the plant's set and in its named sets; an absolute range keeps its ends."""
    plant = load_plant(write_plant(GOOD_PLANT + '[uncertainty]\n"pendulum.mass" = "0.8x..1.2x"\n"cart.mass" = '
                                   '"0.4..0.6"\n[uncertainty_sets.heavy]\n"pendulum.mass" = "1x..2x"\n'))
    moved = plant.with_values({"pendulum.mass": 0.3, "cart.mass": 0.45})
    assert moved.uncertain("pendulum.mass").low == pytest.approx(0.24)
    assert moved.uncertain("pendulum.mass").high == pytest.approx(0.36)
    assert (moved.uncertain("cart.mass").low, moved.uncertain("cart.mass").high) == (0.4, 0.6)
    [(_, [heavy])] = moved.uncertainty_sets
    assert (heavy.low, heavy.high) == (0.3, 0.6)
    assert '"pendulum.mass" = "0.8x..1.2x"' in moved.to_toml()


def test_a_relative_range_about_a_changed_value_of_0_is_left_out_and_one_beyond_physics_refused(write_plant):
    plant = load_plant(write_plant(GOOD_PLANT.replace("inductance = 0.0", "inductance = 0.001")
                                   + '[uncertainty]\n"motor.inductance" = "0.5x..2x"\n"pendulum.mass" = "0.5x..2x"\n'))
    assert [r.field for r in plant.with_values({"motor.inductance": 0.0}).uncertainty] == ["pendulum.mass"]
    with pytest.raises(PlantError, match=r'uncertainty."pendulum.mass" = "0.5x..2x" about the changed value: the high '
                                         r"end 12000 is outside the physical range"):
        plant.with_values({"pendulum.mass": 6000.0})
    assert plant.without_uncertain("motor.inductance").uncertainty == (plant.uncertain("pendulum.mass"),)


def test_a_default_inertia_follows_the_rods_mass_and_length_and_a_given_one_stays(write_plant):
    """GOOD_PLANT gives no pendulum inertia: it is the uniform rod's, m·(2l)²/12, and a sweep's sample or a
    --set of the mass or length must get its own rod's, not the file's (it kept the file's)."""
    plant = load_plant(write_plant(GOOD_PLANT))
    assert not plant.pendulum.inertia_given and plant.pendulum.inertia == pytest.approx(0.2 * 0.6**2 / 12)
    longer = plant.with_values({"pendulum.com_distance": 0.4, "pendulum.mass": 0.3})
    assert longer.pendulum.inertia == pytest.approx(0.3 * 0.8**2 / 12) and not longer.pendulum.inertia_given
    given = plant.with_values({"pendulum.inertia": 0.01}).with_values({"pendulum.mass": 0.3})
    assert given.pendulum.inertia == 0.01 and given.pendulum.inertia_given
    again = load_plant(write_plant(longer.to_toml(), "again.toml"))
    assert again == longer and not again.pendulum.inertia_given
