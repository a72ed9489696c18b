"""The swing-up on 20 generated rigs it was not tuned on (no shipped file).

Feasibility is decided before any swing-up runs, from the plant alone: the
swing-up's acceleration bound a_max (what the drive sustains at the
pendulum's frequency, what the track holds) and the time ideal bang-bang
pumping within it needs to bring the pendulum up; a rig is feasible when that
is at most half the 10 s deadline. Each rig then runs the ``swingup``
scenario's campaign of 50 random hanging starts.

Every feasible rig must pass every margin on at least 48 of the 50 (all 15 pass on 50 today).
The same holds, checked by hand, for seeds 1000–1019, 4000–4019 and twenty
force-driven rigs 2000–2019.
"""
from concurrent.futures import ProcessPoolExecutor

import json
import numpy as np
import pytest

from invpend.mjcf import build_model
from invpend.rigs import RANGES, random_rig

SEEDS = range(3000, 3020)


def campaign(seed: int) -> tuple[int, bool, float, int, str | None]:
    """(seed, feasible, ideal pumping time [s], starts of 50 that passed every margin, the finding's reason when infeasible)."""
    from invpend.catalogue import load_scenario
    from invpend.runner import run_scenario

    result = run_scenario(scenario=load_scenario("swingup"), plant=random_rig(seed))
    rows = {r.name: r.value for r in result.rows}
    run = result.runs[0]
    return (seed, bool(rows["feasible by the rule, ideal pumping ≤ half the deadline (1) or not (0)"]), rows["ideal pumping time within a_max"],
            int(rows["random hanging starts that passed every margin (of 50)"]),
            result.scenario.checks.infeasible(result.plant, run))


@pytest.fixture(scope="module")
def campaigns():
    with ProcessPoolExecutor(2) as pool:
        return {seed: out for seed, *out in pool.map(campaign, SEEDS)}


def test_random_rigs_are_seeded_plausible_and_build():
    assert random_rig(7) == random_rig(7) and random_rig(7) != random_rig(8)
    rig = random_rig(7)
    low, high, _ = RANGES["cart.travel"]
    assert low <= rig.cart.travel <= high and rig.motor.torque_constant == rig.motor.back_emf_constant
    assert build_model(rig).nu == 1 and random_rig(7, drive="force").force.gain == 1.0


def test_infeasible_rigs_are_reported_with_the_reason(campaigns):
    infeasible = {seed: out for seed, out in campaigns.items() if not out[0]}
    assert 3 <= len(infeasible) <= 8
    for seed, (_, needed, _, why) in infeasible.items():
        assert needed > 5.0 and why is not None
        assert "a swing-up within the 10 s allowed is not feasible by the rule: even ideal bang-bang pumping" in why


def test_feasible_rigs_are_swung_up_and_caught(campaigns):
    feasible = {seed: out[2] for seed, out in campaigns.items() if out[0]}
    assert len(feasible) >= 12
    caught = np.array(list(feasible.values()))
    print({seed: n for seed, n in feasible.items()})
    assert caught.min() >= 48


def test_dry_cart_friction_is_pushed_past_and_counted_in_the_pumping_bound():
    """A sticky cart (quanser_ip01 with 6 N·s/m and 0.8 N of dry friction, a new-user trial's rig): every small push
    of the energy pumping was held by the dry friction and the pendulum never left hanging (1.1 V of 6 V used); the
    swing-up adds the friction to its force and is caught in time. A drive weaker than the friction cannot pump
    at all: infeasible, and the finding says it is the dry friction."""
    from dataclasses import replace

    from invpend import load_plant
    from invpend.catalogue import load_scenario
    from invpend.runner import run_scenario

    quanser = load_plant("quanser_ip01")
    sticky = quanser.with_values({"cart.viscous_friction": 6.0, "cart.coulomb_friction": 0.8})
    base = load_scenario("swingup")
    scenario = replace(base, checks=replace(base.checks, campaign=0), duration=10.0)
    result = run_scenario(scenario=scenario, plant=sticky)
    rows = {r.name: r for r in result.rows}
    assert rows["caught (last switch to balance) at"].passed and rows["feasible by the rule, ideal pumping ≤ half the deadline (1) or not (0)"].value
    swing = result.runs[0].controller.modes["swing"]
    beta = quanser.motor.torque_constant * quanser.motor.transmission / quanser.motor.resistance
    w0 = (swing.m * swing.g * swing.l / swing.jp) ** 0.5
    assert swing.a_drive == pytest.approx((6.0 * beta - 0.8) / (swing.mass + (swing.friction + swing.gamma) / w0))
    held = quanser.with_values({"motor.voltage_limit": 2.5, "cart.coulomb_friction": 4.5})  # 2.5 V drive 4.3 N
    blocked = run_scenario(scenario=replace(scenario, duration=1.0), plant=held)
    assert "(the drive sustains 0 m/s² at the pendulum's frequency after the 4.5 N of the cart's dry friction" \
        in blocked.runs[0].scenario.checks.infeasible(held, blocked.runs[0])


def test_a_swing_up_the_rule_calls_infeasible_but_that_is_caught_says_so(capsys):
    """A weak, highly geared drive: ideal pumping needs 6.4 s, more than half the 10 s allowed, so the rule's row
    says infeasible; the pendulum is caught at 9.3 s all the same, which the findings left unexplained."""
    from invpend.cli import main

    sets = ("motor.torque_constant=0.002", "motor.back_emf_constant=0.002", "motor.resistance=8",
            "motor.rotor_inertia=1e-7", "motor.gear_ratio=30")
    assert main(["run", "swingup", *(a for s in sets for a in ("--set", s)), "--json", "-"]) == 0
    findings = json.loads(capsys.readouterr().out)["findings"]
    assert findings[1].startswith("The feasibility rule called this rig infeasible (ideal pumping needs 6.36 s, ")


def test_a_start_whose_energy_comes_after_the_deadline_is_too_slow_and_never_caught_is_not_inf(tmp_path, capsys):
    """random_rig(6009): start #1 reaches the energy of upright only at 14.6 s of its 15 s; the diagnosis said "the
    energy was there: the catch ... missed". The rows after a catch that never came printed "inf"."""
    from pathlib import Path

    from invpend.cli import main
    from invpend.rigs import random_rig

    rig = Path(tmp_path / "rig6009.toml")
    rig.write_text(random_rig(6009).to_toml(), encoding="utf-8")
    main(["run", "swingup", "--plant", str(rig)])
    out = capsys.readouterr().out
    assert "#1 (x0 = -0.026 m, θ0 = 3.05 rad, θ̇0 = +0.58 rad/s): the swing reached 101 % of the 2.55 J it needs to " \
           "reach the top; too slow: the energy needed was reached only at t = 14.58 s, after the 10 s deadline" in out
    assert " inf " not in out and "max |θ| from 5 s after the catch" in out
