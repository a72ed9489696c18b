"""Scenarios: one experiment as typed data (run by :mod:`invpend.runner`, found by :mod:`invpend.catalogue`).

A scenario names a plant and says how to design its controller and
estimator *from the plant's analytic model at run time* (so ``--plant``
works for every scenario), what the sensors, reference, disturbances and
limits are, and the :class:`~invpend.metrics.Spec` that judges the run. A
scenario may run in several variants (other initial states, sample
rates, design models, ...), each judged by the spec; scenario-specific
``checks`` add rows computed from all runs, and ``findings`` state in
plain sentences what the runs show.

Scenario scripts live in ``scenarios/NAME.py``; each defines ``SCENARIO``
and ends with ``main(SCENARIO)``, so it runs as ``python scenarios/NAME.py``
and as ``invpend run NAME``, with the same options.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from invpend.errors import InvpendError
from invpend.interfaces import Controller, Estimator
from invpend.metrics import Row, Spec
from invpend.params import Plant
from invpend.sensors import Sensors
from invpend.sim import Disturbance, StopRules
from invpend.trace import Trace

__all__ = ["Scenario", "Variant", "main"]


@dataclass(frozen=True)
class Variant:
    """One run of a scenario with some of its fields changed.

    Attributes:
        label: short name, prefixed to the variant's rows ("5 deg: completed").
        changes: Scenario field -> value for this run.
        informative: its rows are shown but never fail the verdict (for
            variants that exist to find where something breaks).
    """

    label: str
    changes: Mapping[str, object] = field(default_factory=dict)
    informative: bool = False


@dataclass(frozen=True)
class Scenario:
    """One experiment.

    Attributes:
        name: the scenario's name (its script is ``scenarios/<name>.py``).
        summary: one line for ``invpend list``.
        plant: shipped plant name or path; ``--plant`` overrides it.
        duration: simulated time [s].
        controller: ``controller(plant, dt, limit) -> controller``, designed
            from the plant's analytic model; dt [s] is the control period,
            limit [V] the loop's input clamp.
        estimator: ``estimator(plant, dt) -> estimator``, or None for full state.
        x0: initial state [m, rad, m/s, rad/s], padded with zeros to the plant's size.
        sensors: how x and θ are measured: a Sensors, or ``sensors(plant) -> Sensors``.
        reference: cart position reference r(t) [m], or None for 0.
        step_time: when the reference step starts [s] (for the step figures).
        control_period: Ts [s].
        timestep: physics step [s]; None: Ts.
        input_limit: clamp on |u| [V]; None: the plant's limit (never above it).
        delay: pure input delay [s].
        disturbances: pushes on the cart, taps on the pendulum.
        stop: early-stop rules.
        seed: seed of all randomness in the run.
        plant_changes: ``(dotted field, SI value)`` pairs set on the plant the run uses, physics and design
            alike: an assumption of the experiment that the plant file does not state (e.g. a dry
            friction), printed with the run. Set after any other change, so a sweep of the same field
            sees it fixed.
        spec: what each run is judged by.
        expect_fail: rows this scenario exists to show failing (the verdict
            passes when exactly these fail); with variants, "label: metric".
        pendulum_band_floor: smallest pendulum settling band [rad].
        variants: runs with changed fields; none means one run as given.
        checks: ``checks(plant, runs) -> rows`` judged with the spec's rows.
        sample_checks: ``sample_checks(plant, trace) -> rows``: the checks that one run alone decides,
            judged with the spec's rows on each sample of a sweep (which runs no ``checks``: they may
            need every variant, or a campaign of runs). For a scenario whose verdict is in its checks.
        findings: ``findings(plant, runs) -> sentences`` stating the result.
        report: ``report(plant, runs) -> lines`` printed above the table.
        uses_uncertainty: the scenario reads the plant's ``[uncertainty]`` (a robust design or a campaign over
            the set), so ``--uncertain`` changes what it does; ``run`` refuses ``--uncertain`` for any other.
    """

    name: str
    summary: str
    plant: str
    duration: float
    controller: Callable[[Plant, float, float], Controller]
    estimator: Callable[[Plant, float], Estimator] | None = None
    x0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    sensors: Sensors | Callable[[Plant], Sensors] = Sensors()
    reference: Callable[[float], float] | None = None
    step_time: float = 0.0
    control_period: float = 1e-3
    timestep: float | None = None
    input_limit: float | None = None
    delay: float = 0.0
    disturbances: tuple[Disturbance, ...] = ()
    stop: StopRules = StopRules()
    seed: int = 0
    plant_changes: tuple[tuple[str, float], ...] = ()
    spec: Spec = Spec()
    expect_fail: tuple[str, ...] = ()
    pendulum_band_floor: float = 0.0
    variants: tuple[Variant, ...] = ()
    checks: Callable[[Plant, list], list[Row]] | None = None
    sample_checks: Callable[[Plant, Trace], list[Row]] | None = None
    findings: Callable[[Plant, list], list[str]] | None = None
    report: Callable[[Plant, list], list[str]] | None = None
    uses_uncertainty: bool = False

    def __post_init__(self):
        for what, piece, base, takes in (("controller", self.controller, Controller, "(plant, dt, limit)"),
                                         ("estimator", self.estimator, Estimator, "(plant, dt)")):
            if base in type(piece).__mro__:  # a designed piece subclasses the protocol
                raise InvpendError(f"scenario {self.name}: {what}= is a designed {type(piece).__name__}; give its "
                                   f"recipe, which designs it for each run's plant {takes} (e.g. LQR(...))")
            if isinstance(piece, type) and base in piece.__mro__:  # the class itself: its __init__ is no recipe
                raise InvpendError(f"scenario {self.name}: {what}= is the class {piece.__name__}; give a recipe, "
                                   f"called as {takes}, that returns a {piece.__name__}(...)")
            if piece is not None and not callable(piece):
                raise InvpendError(f"scenario {self.name}: {what}= must be a recipe called as {takes}, got "
                                   f"{type(piece).__name__}")


def main(scenario: Scenario, argv: list[str] | None = None) -> None:
    """Entry point of a scenario script: ``python scenarios/NAME.py [options]``, the options of ``invpend run``.

    Exits as ``invpend run`` does: 0 pass, 1 fail, 2 bad input (one line),
    130 interrupted (one line).
    """
    import sys

    from invpend.cli import scenario_script

    sys.exit(scenario_script(scenario, argv))
