"""Ready-made design recipes for scenarios: plant -> controller / estimator / reference.

Each recipe is a small frozen dataclass, called at run time with the plant
(so a scenario designs for whatever plant it runs on) and picklable (so
sweeps can ship scenarios to worker processes).

Designs use the plant's analytic model about upright with the winding
inductance neglected (:func:`design_model`): the current's pole (R/L, a few
hundred to thousands of 1/s) is far beyond any balancing loop, and the
seeds design on the four-state model too. The estimate they produce has
the four mechanical states. Every design recipe takes an optional
``model``: a function of the real plant giving the plant the design
believes in (to study a controller designed on a wrong model).

python-control is imported only when a design is computed: every design
goes through :mod:`invpend.design_cache`, keyed by the recipe and its
parameters, the design plant's content and the control period, so a run
whose designs are stored loads neither :mod:`invpend.design` nor control.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np

from invpend import design_cache
from invpend.controllers import IntegralTracking, OpenLoop, StateFeedbackControl, Switching
from invpend.errors import InvpendError
from invpend.estimators import DirtyDerivative, LinearObserver, NonlinearObserver
from invpend.model import linearize
from invpend.params import Plant
from invpend.swingup import EnergySwingUp, LyapunovCatch, WrappedFeedback

__all__ = [
    "DirtyDerivativeRecipe",
    "Hold",
    "Integral",
    "Kalman",
    "LQR",
    "Observer",
    "Piecewise",
    "PolePlacement",
    "Robust",
    "RobustKalman",
    "SquareWave",
    "Step",
    "SwingUp",
    "SwingUpObserver",
    "design_model",
    "design_plant",
    "measured_outputs",
]


def design_plant(plant: Plant, model: Callable[[Plant], Plant] | None = None) -> Plant:
    """The plant a design believes in: ``model(plant)`` (or the plant), winding inductance neglected.

    Args:
        plant: the real plant.
        model: the plant the design believes in, as a function of the real
            one (None: the real plant).
    """
    if not isinstance(plant, Plant):
        raise InvpendError(f"plant: got {type(plant).__name__} {plant!r:.60}; a recipe designs for a Plant, e.g. "
                           "invpend.load_plant('my_rig.toml')")
    if model is not None:
        plant = model(plant)
    if plant.has_current_state:  # an inductance range with it: the design believes in no winding at all
        plant = plant.without_uncertain("motor.inductance").with_values({"motor.inductance": 0.0})
    return plant


def design_model(plant: Plant, model: Callable[[Plant], Plant] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The four-state ``(A, B)`` about upright of :func:`design_plant`."""
    return linearize(design_plant(plant, model), "upright")


def _designed(recipe, plant: Plant, dt: float, compute: Callable, key_extra: dict | None = None, **resolved):
    """``compute(design, A, B)`` for the recipe's design plant, through the design cache.

    The key is the recipe's class and parameters, the design plant's content
    and ``dt`` [s]; a parameter that is a function enters by its result:
    ``model`` by the design plant (so it is left out), others by the value
    given for it in ``resolved``.
    """
    if isinstance(dt, bool) or not isinstance(dt, numbers.Real) or not math.isfinite(dt) or dt <= 0:
        raise InvpendError(f"{type(recipe).__name__}: the control period dt must be a finite number > 0 [s], got {dt!r}")
    believed = design_plant(plant, getattr(recipe, "model", None))
    parameters = {f.name: resolved.get(f.name, getattr(recipe, f.name)) for f in fields(recipe) if f.name != "model"}
    key = {"recipe": f"{type(recipe).__module__}.{type(recipe).__qualname__}", "parameters": parameters,
           "plant": design_cache.plant_content(believed), "control_period": dt, **(key_extra or {})}

    def compute_now():
        from invpend import design  # python-control: only when the design is not stored

        A, B = linearize(believed, "upright")
        return compute(design, A, B)

    return design_cache.cached(key, compute_now)


def _floats(values) -> np.ndarray:
    """``values`` as a float array, or a NaN (which every check refuses) when they are not numbers."""
    try:
        return np.asarray(values, float) if not isinstance(values, str) else np.array([math.nan])
    except (TypeError, ValueError):
        return np.array([math.nan])


def _weights(recipe, q, r, states: int) -> None:
    """Refuse LQ weights that cannot be: ``states`` finite q >= 0 (one per state) and a finite r > 0."""
    name, given = type(recipe).__name__, q
    q = _floats(q)
    if q.shape != (states,) or not np.all(np.isfinite(q)) or np.any(q < 0):
        raise InvpendError(f"{name}: q must be {states} finite weights >= 0, one per state, got {given!r}")
    if isinstance(r, bool) or not isinstance(r, numbers.Real) or not math.isfinite(r) or r <= 0:
        raise InvpendError(f"{name}: r must be a finite number > 0 (the input's weight), got {r!r}")


def _two_numbers(recipe, what: str, values, *, zero_allowed: bool) -> None:
    """Refuse a noise pair (x, θ) that cannot be: two finite numbers > 0 (>= 0 with ``zero_allowed``)."""
    v = _floats(values)
    if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v < 0) or (not zero_allowed and np.any(v == 0)):
        raise InvpendError(f"{type(recipe).__name__}: {what} must be two finite numbers {'>=' if zero_allowed else '>'} "
                           f"0 (x, θ), got {values!r}")


def measured_outputs() -> np.ndarray:
    """``C`` of the two measured outputs, x and θ."""
    return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class PolePlacement:
    """State feedback placing the closed-loop poles (s-plane) [1/s].

    ``digital=True`` designs on the zero-order-hold model at the control period.
    """

    poles: tuple[complex, ...]
    digital: bool = False
    model: Callable[[Plant], Plant] | None = None

    def __call__(self, plant: Plant, dt: float, limit: float) -> StateFeedbackControl:
        gain = _designed(self, plant, dt,
                         lambda design, A, B: design.place(A, B, self.poles, dt=dt if self.digital else None))
        return StateFeedbackControl(gain)


@dataclass(frozen=True)
class LQR:
    """LQR with diagonal weights ``Q = diag(q)``, ``R = r``."""

    q: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    r: float = 1.0
    digital: bool = False
    model: Callable[[Plant], Plant] | None = None

    def __call__(self, plant: Plant, dt: float, limit: float) -> StateFeedbackControl:
        _weights(self, self.q, self.r, 4)
        digital = dt if self.digital else None
        gain = _designed(self, plant, dt, lambda design, A, B: design.lqr(A, B, np.diag(self.q), self.r, dt=digital))
        return StateFeedbackControl(gain)


@dataclass(frozen=True)
class Robust:
    """State feedback for the plant's uncertainty set (:mod:`invpend.robust`), on the discrete model at the
    control period, with the weights of a continuous LQR sampled: ``Q = diag(q)·dt``, ``R = r·dt`` per sample.

    ``method``: "lqr" (the nominal discrete LQR, the peer), "robust_lqr", "guaranteed_cost" or "hinf".
    ``integral``: track the cart reference with integral action, ``ξ[k+1] = ξ + dt·(r − x)`` (then q has a
    fifth weight, on ξ), as :class:`Integral` does.
    ``fallback``: a method to design instead when ``method`` has none for this set (an infeasible LMI); the
    design's ``note`` then says so and why. "" refuses (RobustDesignError).
    """

    method: str = "guaranteed_cost"
    q: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    r: float = 1.0
    integral: bool = False
    model: Callable[[Plant], Plant] | None = None
    fallback: str = ""

    def __call__(self, plant: Plant, dt: float, limit: float) -> StateFeedbackControl | IntegralTracking:
        from invpend import robust

        _weights(self, self.q, self.r, 5 if self.integral else 4)
        believed = design_plant(plant, self.model)
        box = {"uncertainty": believed.uncertainty_box}
        tracked = measured_outputs()[:1] if self.integral else None
        def compute(design, A, B):
            def made(method):
                return robust.design_for(method, believed, dt, np.diag(self.q) * dt, np.atleast_2d(self.r * dt),
                                         integral_of=tracked)

            try:
                return made(self.method)
            except robust.RobustDesignError as why:
                if not self.fallback:
                    raise
                return replace(made(self.fallback), note=f"{why}: this run uses the {self.fallback} design instead")

        gain = _designed(self, plant, dt, compute, key_extra=box)
        return IntegralTracking(gain, dt, limit) if self.integral else StateFeedbackControl(gain)


@dataclass(frozen=True)
class Integral:
    """Cart tracking with integral action, ``ξ̇ = r − x``, by pole placement (5 poles)
    or, when ``poles`` is empty, by LQR with ``Q = diag(q)`` (5 weights)."""

    poles: tuple[complex, ...] = ()
    q: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    r: float = 1.0
    model: Callable[[Plant], Plant] | None = None

    def __call__(self, plant: Plant, dt: float, limit: float) -> IntegralTracking:
        C = measured_outputs()[:1]
        if not self.poles:
            _weights(self, self.q, self.r, 5)

        def compute(design, A, B):
            if self.poles:
                return design.integral_place(A, B, C, self.poles, dt=dt)
            return design.integral_lqr(A, B, C, np.diag(self.q), self.r, dt=dt)

        return IntegralTracking(_designed(self, plant, dt, compute), dt, limit)


@dataclass(frozen=True)
class Hold:
    """Open loop: the input held at ``u`` [V, or force command] throughout."""

    u: float = 0.0

    def __call__(self, plant: Plant, dt: float, limit: float) -> OpenLoop:
        return OpenLoop(self.u)


@dataclass(frozen=True)
class DirtyDerivativeRecipe:
    """Velocities from s/(τ·s + 1) of the measured x and θ (seed 000: τ = 0.03 s)."""

    tau: float = 0.03

    def __call__(self, plant: Plant, dt: float) -> DirtyDerivative:
        return DirtyDerivative(self.tau, dt)


@dataclass(frozen=True)
class Observer:
    """Discrete full-order observer from x and θ, error poles (s-plane) [1/s]."""

    poles: tuple[complex, ...]
    model: Callable[[Plant], Plant] | None = None

    def __call__(self, plant: Plant, dt: float) -> LinearObserver:
        gain = _designed(self, plant, dt,
                         lambda design, A, B: design.observer(A, measured_outputs(), self.poles, B=B, dt=dt))
        return LinearObserver(gain)


@dataclass(frozen=True)
class Kalman:
    """Steady-state discrete Kalman filter from x and θ.

    Process noise: unmodelled accelerations of the cart and the pendulum
    with standard deviations ``acceleration_noise`` [m/s², rad/s²] — per
    sample they change the velocities by (σ·dt)². Measurement noise
    variances ``measurement_noise`` [m², rad²], or a function of the plant
    giving them (e.g. from its sensors' resolution and noise).
    """

    measurement_noise: tuple[float, float] | Callable[[Plant], tuple[float, float]]
    acceleration_noise: tuple[float, float] = (1.0, 1.0)
    model: Callable[[Plant], Plant] | None = None

    def noise_model(self, plant: Plant, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(G, Qn, Rn)``: how the process noise enters, its covariance per sample, the measurements'."""
        noise = self.measurement_noise(plant) if callable(self.measurement_noise) else self.measurement_noise
        _two_numbers(self, "measurement_noise", noise, zero_allowed=False)
        _two_numbers(self, "acceleration_noise", self.acceleration_noise, zero_allowed=True)
        G = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        return G, np.diag((np.asarray(self.acceleration_noise) * dt) ** 2), np.diag(noise)

    def __call__(self, plant: Plant, dt: float) -> LinearObserver:
        G, Qn, Rn = self.noise_model(plant, dt)

        def compute(design, A, B):
            return design.kalman(A, G, measured_outputs(), Qn, Rn, B=B, dt=dt)

        return LinearObserver(_designed(self, plant, dt, compute, measurement_noise=tuple(np.diag(Rn))))


@dataclass(frozen=True)
class RobustKalman(Kalman):
    """The robust filter of Sayed (2001) (:func:`invpend.robust.robust_kalman`) for the plant's uncertainty set.

    The noise model of :class:`Kalman` (the same Q, R and noise input), the same discrete model, and the
    norm-bounded model ``δF = H·Δ·E_F`` covering the vertices of the plant's ``[uncertainty]`` table at the
    control period (:func:`invpend.uncertainty.norm_bounded`); the input's uncertainty ``E_G`` is not
    used (the filter takes B as known). ``alpha`` sets ``λ̂ = (1 + α)·λ_low``. With no uncertainty it is
    the Kalman filter.
    """

    alpha: float = 0.5

    def __call__(self, plant: Plant, dt: float) -> LinearObserver:
        believed = design_plant(plant, self.model)
        G, Qn, Rn = self.noise_model(plant, dt)
        box = {"uncertainty": believed.uncertainty_box}

        def compute(design, A, B):
            from invpend import robust, uncertainty

            Ad, Bd = design.discretize(A, B, dt)
            if believed.uncertainty:
                nb = uncertainty.norm_bounded(uncertainty.polytope(believed, dt))
                M, EF = nb.H, nb.E_F
            else:  # the filter reduces to the Kalman filter
                M, EF = np.zeros((4, 1)), np.zeros((1, 4))
            return robust.robust_kalman(Ad, G, measured_outputs(), Qn, Rn, M, EF, np.zeros((EF.shape[0], G.shape[1])),
                                        B=Bd, dt=dt, alpha=self.alpha)

        return LinearObserver(_designed(self, plant, dt, compute, key_extra=box,
                                        measurement_noise=tuple(np.diag(Rn))))


@dataclass(frozen=True)
class SwingUp:
    """Energy swing-up, then a catch into LQR balance, and back if it falls.

    See :mod:`invpend.swingup`. The balancing LQR has ``Q = diag(q)``,
    ``R = r`` and every closed-loop pole left of ``−decay`` [1/s] (so that,
    caught anywhere on the guarded track, the cart is back near the centre
    within the catch's settling time on any rig); the catch region is
    ``catch_level`` times the largest LQR level set on which |K·e| stays
    within the input limit, and a catch is refused where the linear balance
    would take the cart beyond ``catch_room`` of the half-travel (None: no
    such check). The energy target is ``energy_margin`` of the energy the
    swing needs, or less (:meth:`arrival_margin`) so that the pendulum passes
    the top slowly enough to be caught. ``accel_fraction`` and
    ``energy_gain`` are :class:`~invpend.swingup.EnergySwingUp`'s.
    """

    q: tuple[float, ...] = (10.0, 10.0, 1.0, 1.0)
    r: float = 1.0
    catch_level: float = 2.0
    energy_margin: float = 0.05
    accel_fraction: float = 1.0
    decay: float = 0.6
    energy_gain: float = 10.0
    catch_room: float | None = 0.7
    arrival: float = 0.5

    def arrival_margin(self, plant: Plant, rule: LyapunovCatch) -> float:
        """The energy margin [-] at which the pendulum passes the top at ``arrival`` times the θ̇ that, alone,
        puts the state on the catch region's edge (``√(c_in/P₄₄)``): any faster and a small catch region lets
        it whirl by."""
        p = plant.pendulum
        rate = self.arrival * math.sqrt(rule.c_in / rule.P[3, 3])
        return 0.5 * (p.inertia + p.mass * p.com_distance**2) * rate**2 / (2 * p.mass * plant.gravity * p.com_distance)

    def __call__(self, plant: Plant, dt: float, limit: float) -> Switching:
        gain = _designed(self, plant, dt, lambda design, A, B: design.lqr(A, B, np.diag(self.q), self.r,
                                                                          decay=self.decay))
        room = None if self.catch_room is None else (*design_model(plant), self.catch_room * plant.cart.travel / 2)
        rule = LyapunovCatch(gain, limit, level=self.catch_level, track=room)
        swing = EnergySwingUp(plant, limit, energy_margin=min(self.energy_margin, self.arrival_margin(plant, rule)),
                              accel_fraction=self.accel_fraction,
                              gain=self.energy_gain)
        return Switching({"swing": swing, "balance": WrappedFeedback(gain)}, rule, "swing")


@dataclass(frozen=True)
class SwingUpObserver:
    """A :class:`~invpend.estimators.NonlinearObserver` for swing-up and balance, from x and θ.

    Its constant gain is the discrete observer with error poles ``poles``
    [1/s] designed at upright; the nonlinear model carries it across every angle.
    """

    poles: tuple[complex, ...] = (-40.0, -41.0, -42.0, -43.0)

    def __call__(self, plant: Plant, dt: float) -> NonlinearObserver:
        gain = _designed(self, plant, dt,
                         lambda design, A, B: design.observer(A, measured_outputs(), self.poles, B=B, dt=dt))
        return NonlinearObserver(design_plant(plant), gain.L, dt)


@dataclass(frozen=True)
class Step:
    """Cart reference: 0 before ``at`` [s], ``size`` [m] from then on."""

    size: float
    at: float = 0.0

    def __call__(self, t: float) -> float:
        return self.size if t >= self.at else 0.0


@dataclass(frozen=True)
class Piecewise:
    """Cart reference: ``levels`` = ((t0, r0), (t1, r1), ...): r_i [m] from t_i [s] on, 0 before t0."""

    levels: tuple[tuple[float, float], ...]

    def __call__(self, t: float) -> float:
        value = 0.0
        for start, level in self.levels:
            if t < start:
                break
            value = level
        return value


@dataclass(frozen=True)
class SquareWave:
    """Cart reference: ±``amplitude`` [m] about ``centre``, switching every half ``period`` [s]."""

    amplitude: float
    period: float
    centre: float = 0.0
    start: float = 0.0

    def __call__(self, t: float) -> float:
        if t < self.start:
            return self.centre
        half = int((t - self.start) // (self.period / 2))
        return self.centre + (self.amplitude if half % 2 == 0 else -self.amplitude)
