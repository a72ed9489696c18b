"""The MJCF: built from the plant by name, clean to step, deterministic."""

import mujoco
import numpy as np
import pytest

from invpend import build_model, build_spec, load_plant
from invpend.paths import models_dir
from invpend.sim import rollout


def test_every_element_is_named():
    spec = mujoco.MjSpec.from_file(str(models_dir() / "cartpole.xml"))
    for kind in ("bodies", "joints", "geoms", "sites", "actuators"):
        for element in getattr(spec, kind):
            if element.name != "world":
                assert element.name, f"unnamed element among {kind}"


def test_values_come_from_the_plant():
    plant = load_plant("quanser_ip01")
    model = build_model(plant)
    mot = plant.motor
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.gravity[2] == -plant.gravity
    assert model.body("cart").mass[0] == plant.cart.mass
    pend = model.body("pendulum")
    assert pend.mass[0] == plant.pendulum.mass
    assert pend.ipos[2] == plant.pendulum.com_distance
    assert pend.inertia[1] == pytest.approx(plant.pendulum.inertia)
    assert list(model.joint("slider").range) == [-plant.cart.travel / 2, plant.cart.travel / 2]
    assert model.joint("hinge").limited[0] == 0
    drive = model.actuator("drive")
    assert drive.gear[0] == pytest.approx(mot.gear_ratio / mot.pinion_radius)
    assert model.actuator_armature[drive.id] == mot.rotor_inertia
    # The native dcmotor, also without inductance (then it has no activation state).
    assert drive.dyntype[0] == mujoco.mjtDyn.mjDYN_DCMOTOR and drive.gaintype[0] == mujoco.mjtGain.mjGAIN_DCMOTOR
    assert drive.biastype[0] == mujoco.mjtBias.mjBIAS_DCMOTOR and model.na == 0
    assert drive.gainprm[0] == mot.resistance and drive.gainprm[1] == mot.torque_constant
    assert list(drive.ctrlrange) == [-mot.voltage_limit, mot.voltage_limit]


def test_changing_the_plant_changes_the_model():
    plant = load_plant("quanser_ip01").with_values({"pendulum.mass": 0.5, "cart.viscous_friction": 2.0})
    model = build_model(plant)
    assert model.body("pendulum").mass[0] == 0.5
    assert model.dof_damping[model.joint("slider").dofadr[0]] == 2.0


def test_inductance_adds_the_current_state():
    model = build_model(load_plant("ifam_lqr"))
    assert model.na == 1
    assert model.actuator_dynprm[0, 0] == pytest.approx(0.00428 / 0.88)  # L/R [s]


def test_force_plant_gets_a_plain_motor():
    plant = load_plant("usp_lasi")
    model = build_model(plant)
    drive = model.actuator("drive")
    assert model.na == 0 and drive.gear[0] == 1.0 and drive.gainprm[0] == plant.force.gain
    assert drive.ctrlrange[1] == pytest.approx(plant.force.command_limit)


def test_scene_compiles():
    model = mujoco.MjModel.from_xml_path(str(models_dir() / "scene.xml"))
    assert model.nq == 2 and model.nu == 1


@pytest.mark.parametrize("name", ["quanser_ip01", "ifam_lqr", "usp_lasi"])
def test_steps_without_warnings_and_is_deterministic(name):
    plant = load_plant(name)
    model = build_model(plant)
    data = mujoco.MjData(model)
    data.qpos[model.joint("hinge").qposadr[0]] = 0.3
    for _ in range(3000):
        data.ctrl[0] = 0.5 * plant.input_limit
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning)
    _, X1 = rollout(plant, [0, 0.3, 0, 0], 2.0)
    _, X2 = rollout(plant, [0, 0.3, 0, 0], 2.0)
    assert np.array_equal(X1, X2)


def test_timestep_option():
    assert build_spec(load_plant("quanser_ip01"), timestep=2.5e-4).compile().opt.timestep == 2.5e-4


def test_mujoco_warnings_become_python_warnings_and_no_log_file(tmp_path, monkeypatch):
    """MuJoCo's own handler would append to MUJOCO_LOG.TXT in the working folder."""
    monkeypatch.chdir(tmp_path)
    from invpend.errors import MujocoWarning

    model = build_model(load_plant("quanser_ip01"))
    data = mujoco.MjData(model)
    data.ctrl[0] = np.nan
    with pytest.warns(MujocoWarning, match="MuJoCo: Nan, Inf or huge value in CTRL at ACTUATOR 0"):
        mujoco.mj_step(model, data)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_balanced_pendulum_builds(write_plant):
    """com_distance = 0 (centre of mass on the pivot): the rod is drawn at its shortest visual length."""
    from conftest import GOOD_PLANT
    from invpend.mjcf import ROD_MIN_LENGTH

    plant = load_plant(write_plant(GOOD_PLANT.replace("com_distance = 0.3", "com_distance = 0\ninertia = 0.002")))
    model = build_model(plant)
    assert model.body("pendulum").ipos[2] == 0.0 and model.site("tip").pos[2] == ROD_MIN_LENGTH
