"""Limit cycles of a balancing loop: measured in a trace, and predicted by a describing function.

The prediction treats the cart's dry friction as the loop's one
nonlinearity: the ideal Coulomb law ``f = −F_c·sign(ẋ)``, a relay of height
``F_c`` [N] on the cart's velocity, fed back around the linear closed loop
``G(s)`` from a force on the cart to the cart's velocity (the plant's
linearisation about upright, the state feedback ``u = −K·x̂`` and the
filtered derivative ``s/(τs + 1)`` of the measured x and θ for the
velocities; continuous time, which at 1 kHz and a cycle of a few seconds is
exact to well within the measurement). A cycle of velocity amplitude ``a``
and frequency ω satisfies ``G(jω)·N(a) = −1`` with ``N(a) = 4F_c/(π·a)``;
python-control's :func:`control.describing_function_response` finds the
crossing. The cart's position then swings ``a/ω`` either side.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from invpend.metrics import Row
from invpend.model import linearize, mass_matrix
from invpend.params import Plant

__all__ = ["Cycle", "LimitCycleCheck", "force_to_velocity", "measure_cycle", "predict_cycle"]


@dataclass(frozen=True)
class Cycle:
    """A limit cycle of the cart.

    Attributes:
        amplitude: half the cart's peak-to-peak swing [m].
        period: [s].
        cycles: how many whole cycles the measurement saw (0 for a prediction).
    """

    amplitude: float
    period: float
    cycles: int = 0


def measure_cycle(t: np.ndarray, x: np.ndarray, after: float) -> Cycle:
    """The cart's cycle after ``after`` seconds: mean period between upward crossings, mean half swing.

    A crossing counts only when x goes from below ``mean − h`` to above ``mean + h``, ``h`` a third of
    the half swing, so that sensor noise and quantisation steps do not make crossings of their own. NaN
    (and 0 cycles) when fewer than two crossings are seen.
    """
    keep = t >= after
    if keep.sum() < 3:
        return Cycle(math.nan, math.nan, 0)
    t, x = t[keep], x[keep] - np.mean(x[keep])
    h = (np.max(x) - np.min(x)) / 6
    ups, below = [], False
    for k in range(len(x)):
        if x[k] < -h:
            below = True
        elif x[k] > h and below:
            ups.append(k)
            below = False
    if len(ups) < 2:
        return Cycle(math.nan, math.nan, 0)
    swings = [(x[a:b].max() - x[a:b].min()) / 2 for a, b in zip(ups, ups[1:])]
    return Cycle(float(np.mean(swings)), float(np.mean(np.diff(t[ups]))), len(ups) - 1)


def force_to_velocity(plant: Plant, K, tau: float):
    """``G(s)``: the balancing loop's transfer from a force on the cart [N] to the cart's velocity [m/s]."""
    import control

    A, B = linearize(plant, "upright")
    force = np.r_[0.0, 0.0, np.linalg.inv(mass_matrix(plant))[:, 0]][:, None]
    K = np.ravel(K)
    P = control.ss(A[:4, :4], np.hstack([B[:4], force]), np.eye(4)[:3], 0, inputs=["u", "f"],
                   outputs=["x", "th", "xd"], name="plant")
    D = control.tf([1.0, 0.0], [tau, 1.0])
    cx = control.ss(control.tf2ss(-(K[0] + K[2] * D)), inputs="x", outputs="ux", name="cart")
    ct = control.ss(control.tf2ss(-(K[1] + K[3] * D)), inputs="th", outputs="ut", name="pendulum")
    total = control.summing_junction(["ux", "ut"], "u", name="sum")
    return control.interconnect([P, cx, ct, total], inputs="f", outputs="xd")


def predict_cycle(plant: Plant, K, tau: float) -> Cycle | None:
    """The describing function's cycle of the cart (see the module docstring), or None when there is none.

    Args:
        plant: the rig; its cart's dry friction :attr:`~invpend.params.Plant.coulomb_limits` ``[0]`` is F_c.
        K: the state feedback gain (u = −K·x̂) [V per state unit].
        tau: the filtered derivative's time constant [s].
    """
    import control

    friction = plant.coulomb_limits[0]
    if friction <= 0:
        return None
    G = force_to_velocity(plant, K, tau)
    with warnings.catch_warnings():  # Nyquist's notes on the contour, irrelevant here
        warnings.simplefilter("ignore")
        found = control.describing_function_response(
            G, lambda v: friction * np.sign(v), np.logspace(-4, 1, 120), omega=np.logspace(-2, 3, 4000))
    if not found.intersections:
        return None
    velocity, omega = min(found.intersections, key=lambda c: c[0])
    return Cycle(float(velocity / omega), float(2 * np.pi / omega))


CLAMPED = 0.05
"""Above this fraction of the run at the input clamp, the describing function's cycle is shown, not checked."""


def clamped(run) -> float:
    """The fraction of the run, as long as it ran, at the input clamp [-]."""
    tr = run.trace
    return run.values["saturation_time"] / max(float(tr.t[-1]) + tr.control_period, tr.control_period)


@dataclass(frozen=True)
class LimitCycleCheck:
    """The check of ``limit_cycle``: the first run's cycle measured and predicted; the others' measured.

    Rows ``amplitude_measured``, ``amplitude_predicted`` [m], ``period_measured``, ``period_predicted`` [s]
    for the first run, and the relative differences, each judged against ``tolerance``; the other runs'
    measured cycle, informative (they show which effect makes it).

    Attributes:
        after: the cycle is measured after this time [s] (the start's transient left out).
        tolerance: largest |measured / predicted − 1| [-].
    """

    after: float = 10.0
    tolerance: float = 0.3

    def cycles(self, plant: Plant, runs) -> list[tuple[str, Cycle, Cycle | None]]:
        """(label, measured, predicted) for each run; the prediction on the run's own plant and design."""
        out = []
        for r in runs:
            rig = plant.with_values(dict(r.scenario.plant_changes))
            measured = measure_cycle(r.trace.t, r.trace.state[:, 0], self.after)
            tau = getattr(r.estimator, "tau", None)
            predicted = None if tau is None else predict_cycle(rig, r.controller.gain.K, tau)
            out.append((r.label, measured, predicted))
        return out

    def __call__(self, plant: Plant, runs) -> list[Row]:
        (label, measured, predicted), *others = self.cycles(plant, runs)
        name = f"{label}: " if label else ""
        rows = [Row.info(f"{name}amplitude_measured", measured.amplitude, "m"),
                Row.info(f"{name}period_measured", measured.period, "s")]
        if predicted is not None:
            # the describing function is of the unclamped loop: held to a run that is, shown beside one that is not
            unclamped = clamped(runs[0]) <= CLAMPED

            def judged(row_name: str, value: float) -> Row:
                return Row.bound(row_name, value, self.tolerance) if unclamped else Row.info(row_name, value)

            rows += [Row.info(f"{name}amplitude_predicted", predicted.amplitude, "m"),
                     Row.info(f"{name}period_predicted", predicted.period, "s"),
                     judged(f"{name}amplitude: |measured / predicted − 1|",
                            abs(measured.amplitude / predicted.amplitude - 1)),
                     judged(f"{name}period: |measured / predicted − 1|",
                            abs(measured.period / predicted.period - 1))]
        for other, cycle, _ in others:
            rows += [Row.info(f"{other}: amplitude_measured", cycle.amplitude, "m"),
                     Row.info(f"{other}: period_measured", cycle.period, "s")]
        return rows

    def stuck(self, trace) -> float:
        """Fraction of the time after ``after`` that the cart stands still (|ẋ| < 1 mm/s) [-]."""
        keep = trace.t >= self.after
        return float(np.mean(np.abs(trace.state[keep, 2]) < 1e-3)) if keep.any() else math.nan

    def findings(self, plant: Plant, runs) -> list[str]:
        """Which of friction and quantisation makes the cycle, and how well the describing function predicts it."""
        out, dry, smooth = [], [], []
        cycles = self.cycles(plant, runs)
        for (label, measured, predicted), r in zip(cycles, runs):
            friction = plant.with_values(dict(r.scenario.plant_changes)).coulomb_limits[0]
            (dry if friction > 0 else smooth).append((label, measured, self.stuck(r.trace)))
            what = f"{label}: " if label else ""
            if r.trace.stop_reason:  # nothing after `after` to measure, or less than was asked for
                out.append(f"{what}the run stopped at t = {r.trace.t[-1]:.3f} s ({r.trace.stop_reason}), so no cycle "
                           f"is measured (dry friction {friction:g} N).")
                continue
            if not math.isfinite(measured.amplitude):
                out.append(f"{what}no cycle of the cart after {self.after:g} s (dry friction {friction:g} N).")
                continue
            line = (f"{what}the cart swings ±{1000 * measured.amplitude:.2g} mm every {measured.period:.3g} s "
                    f"({measured.cycles} cycles; dry friction {friction:g} N; standing still "
                    f"{100 * self.stuck(r.trace):.0f} % of the time)")
            if predicted is not None:
                line += (f"; the describing function of its friction predicts ±{1000 * predicted.amplitude:.2g} mm "
                         f"every {predicted.period:.3g} s ({100 * (measured.amplitude / predicted.amplitude - 1):+.0f} %, "
                         f"{100 * (measured.period / predicted.period - 1):+.0f} %)")
            out.append(line + ".")
        if cycles[0][2] is not None and not runs[0].trace.stop_reason and clamped(runs[0]) > CLAMPED:
            base, unit = runs[0], f" {plant.input_unit}".rstrip()
            out.append(f"The describing function is of the unclamped loop; the {base.label or 'first'} run sits at its "
                       f"±{base.trace.input_limit:g}{unit} clamp {100 * clamped(base):.0f} % of the time (commanded up "
                       f"to {base.values['u_peak_commanded']:.3g}{unit}), so its cycle and the prediction need not "
                       "agree: their gaps are shown, not checked.")
        rig = cycles[0][1].amplitude  # the first run: the rig as it is, friction and quantised readings
        if math.isfinite(rig) and rig > 0 and smooth and cycles[0][0] not in [label for label, *_ in smooth]:
            jitter = max((m.amplitude for _, m, _ in smooth if math.isfinite(m.amplitude)), default=0.0)
            pct = 100 * jitter / rig
            share = f"±{1000 * jitter:.2g} mm, {pct:{'.0f' if pct >= 1 else '.1g'}} % of the rig's swing"
            if jitter < rig / 2:
                out.append(f"The dry friction makes the cycle: without it the quantised readings alone move the cart "
                           f"by {share} (the relay's describing function makes the swing proportional to F_c and "
                           "its period independent of it).")
            else:
                out.append(f"The quantised readings make the cycle as much as the dry friction: without the friction "
                           f"they alone move the cart by {share}.")
        if len(dry) > 1:
            (l0, m0, s0), (l1, m1, s1) = max(dry, key=lambda d: d[2]), min(dry, key=lambda d: d[2])
            predicted = cycles[0][2]
            off = rig / predicted.amplitude - 1 if predicted is not None else math.nan
            late = cycles[0][1].period / predicted.period - 1 if predicted is not None else math.nan
            if abs(off) <= self.tolerance and abs(late) <= self.tolerance:
                close = ", which brings the rig's cycle close to the prediction."
            elif math.isfinite(off) and math.isfinite(late):  # both said: the swing may be close and the period not
                close = (f"; the rig's cycle is still {100 * off:+.0f} % off the prediction in its swing and "
                         f"{100 * late:+.0f} % in its period.")
            else:
                close = "."
            if m0.period > m1.period:
                out.append(f"Where the cart sticks longer at each reversal ({l0}: {100 * s0:.0f} % of the time, "
                           f"against {100 * s1:.0f} % for {l1}) — until the controller's force exceeds F_c — the "
                           f"period lengthens ({m0.period:.3g} s against {m1.period:.3g} s): a dwell the relay model "
                           "does not have. The sensors' noise and quantisation keep the drive moving" + close)
        return out
