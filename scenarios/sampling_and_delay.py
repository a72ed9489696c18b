"""The same balance at lower sample rates and with input delay: where it breaks.

Seed 000's final pole set balances the IP01 on 12-bit potentiometers with
the filtered derivative (as its rig did), from 0.05 rad, |u| ≤ 3.5 V.
Seed 000 argued that 1 ms was fast enough to treat the controller as
continuous. Here the same continuous design runs at 1 kHz, 200 Hz, 50 Hz,
and lower (down to 5 Hz), and at 1 kHz with a pure delay of 1 to 150 ms,
to find where it stops balancing. A run "holds" when it completes with |θ| under
0.01 rad over its last 0.5 s; the 1 kHz run must hold, the rest are
the finding. (On quanser_ip01 the filtered derivative's piecewise-constant
form, before the ramp-invariant one, read 1.37× a ramp's slope at 50 Hz and
2.87× at 12.5 Hz, and the loop broke at 12.5 Hz.)
"""

import functools
from dataclasses import replace

import numpy as np

from invpend.margins import DelayMargin, delay_margin
from invpend.metrics import Row, Spec
from invpend.runner import simulate
from invpend.recipes import DirtyDerivativeRecipe, PolePlacement
from invpend.reports import dry_friction_words
from invpend.scenario import Scenario, Variant, main
from invpend.seeds import POLES_FINAL, SEED000_DERIVATIVE_TAU, SEED000_VOLTAGE, rig_potentiometers

RATES = (1000, 200, 50, 20, 12.5, 10, 8, 5)  # Hz
DELAYS = (0.001, 0.002, 0.005, 0.02, 0.05, 0.08, 0.1, 0.15)  # s
HOLD = 0.01  # rad


def _label_rate(hz):
    return f"{hz:g} Hz"


def _label_delay(d):
    return f"1 kHz + {d * 1e3:g} ms delay"


VARIANTS = tuple(
    Variant(_label_rate(hz), {"control_period": 1.0 / hz}, informative=hz != 1000) for hz in RATES
) + tuple(Variant(_label_delay(d), {"delay": d}, informative=True) for d in DELAYS)


def _holds(run) -> bool:
    return run.trace.completed and run.values["final_theta"] < HOLD


def _first_failure(runs, labels):
    for label in labels:
        run = next(r for r in runs if r.label == label)
        if not _holds(run):
            return run
    return None


MARGIN_RUN = 30.0  # s: each bisection run
MARGIN_AMPLITUDE = 0.05  # rad: on quanser_ip01, beyond the margin the clamp holds the loop in a cycle of 0.06-0.1 rad


def _stays_small(plant, scenario, delay: float) -> bool:
    """The loop is stable with this delay: over the last 10 s of a 30 s run |θ| stays below MARGIN_AMPLITUDE."""
    trace, *_ = simulate(replace(scenario, delay=delay, duration=MARGIN_RUN), plant)
    late = trace.t > MARGIN_RUN - 10.0
    return trace.completed and float(np.abs(trace.state[late, 1]).max()) < MARGIN_AMPLITUDE


MARGIN_MOST = 1.0  # s: the longest delay the bisection tries; a loop that stays small beyond it has no margin shown


@functools.lru_cache(maxsize=8)
def _margins(plant, scenario, K: tuple[float, ...], lo: float, hi: float) -> tuple[float, DelayMargin | None] | None:
    """The delay margin measured in MuJoCo and predicted for the gain K from the linear loop
    (:func:`invpend.margins.delay_margin`); None when the loop stays small up to :data:`MARGIN_MOST`.

    Measured: bisection on whole ms between a delay that stays small and one that does not, by
    :func:`_stays_small` at both ends; ``lo`` and ``hi`` (the table's bracket, judged by the stricter
    end-of-run test) are where it starts: ``hi`` is doubled while it stays small, ``lo`` dropped to 0 if it
    does not. 0 when even the undelayed loop does not stay small.
    """
    steps_hi = max(1, round(hi * 1e3))
    while _stays_small(plant, scenario, steps_hi * 1e-3):
        if steps_hi >= round(MARGIN_MOST * 1e3):
            return None
        steps_hi = min(2 * steps_hi, round(MARGIN_MOST * 1e3))
    steps_lo = min(round(lo * 1e3), steps_hi - 1)
    if steps_lo > 0 and not _stays_small(plant, scenario, steps_lo * 1e-3):
        steps_lo = 0
    if steps_lo == 0 and not _stays_small(plant, scenario, 0.0):
        steps_hi = 1  # no delay is tolerated
    while steps_hi - steps_lo > 1:
        mid = (steps_lo + steps_hi) // 2
        steps_lo, steps_hi = (mid, steps_hi) if _stays_small(plant, scenario, mid * 1e-3) else (steps_lo, mid)
    try:
        predicted = delay_margin(plant, K, SEED000_DERIVATIVE_TAU, scenario.control_period)
    except ValueError:  # |L| never crosses 1 on this plant: no phase margin to turn into a delay
        predicted = None
    return steps_lo * 1e-3, predicted


def _measured_and_predicted(plant, runs) -> tuple[float, DelayMargin | None] | None:
    """The 1 kHz run's delay margin, measured and predicted, or None when no delay breaks the loop (of those
    tested, or up to :data:`MARGIN_MOST`)."""
    bracket = _delay_bracket(runs)
    if bracket is None:
        return None
    run = runs[0]
    K = tuple(np.ravel(run.controller.gain.K))
    return _margins(plant, replace(run.scenario, checks=None, findings=None, variants=()), K, *bracket)


def _delay_bracket(runs) -> tuple[float, float] | None:
    """The longest tested delay that holds and the first longer one that does not."""
    by_label = {r.label: r for r in runs}
    held = [d for d in DELAYS if _holds(by_label[_label_delay(d)])]
    failed = [d for d in DELAYS if not _holds(by_label[_label_delay(d)]) and d > max(held, default=0.0)]
    return (max(held, default=0.0), min(failed)) if failed else None


def margin_rows(plant, runs) -> list[Row]:
    margins = _measured_and_predicted(plant, runs)
    if margins is None:
        return []
    measured, predicted = margins
    rows = [Row.info("delay_margin_measured", measured, "s")]
    if predicted is not None:
        gap = abs(measured - predicted.margin)
        rows += [Row.info("delay_margin_predicted", predicted.margin, "s"),
                 # a linear prediction is held to the measurement only where the loop is linear
                 Row.info("delay margin, |measured − predicted|", gap, "s") if _nonlinear(plant, runs[0]) else
                 Row.bound("delay margin, |measured − predicted|", gap, 0.002, "s")]
    return rows


def _nonlinear(plant, run) -> bool:
    """The 1 kHz loop is clamped much of the time, or the rig has dry friction: the linear margin is not held to
    the measured one."""
    return _clamped(run) > CLAMPED or any(plant.coulomb_limits)


CLAMPED = 0.05
"""Above this fraction of the 1 kHz run at the clamp, the linear delay margin is shown, not checked."""


SWING_TAIL = 3.0  # s: the window the swing of a sampled loop is compared over


def _swing(run) -> float:
    """The largest |θ| over the run's last SWING_TAIL seconds [rad]."""
    tr = run.trace
    return float(np.abs(tr.state[tr.t >= tr.t[-1] - SWING_TAIL, 1]).max())


def _clamped(run) -> float:
    return run.values["saturation_time"] / run.scenario.duration


def findings(plant, runs):
    rate_fail = _first_failure(runs, [_label_rate(hz) for hz in RATES])
    delay_fail = _first_failure(runs, [_label_delay(d) for d in DELAYS])
    held_rates = [r.label for r in runs if r.label in {_label_rate(hz) for hz in RATES} and _holds(r)]
    held_delays = [r for r in runs if r.label in {_label_delay(d) for d in DELAYS} and _holds(r)]

    def why(run):
        return run.trace.stop_reason or f"|θ| {run.values['final_theta']:.3g} rad at the end, over the {HOLD:g} rad " \
            "it must end within"

    rate = (f"it breaks at {rate_fail.label} ({why(rate_fail)})" if rate_fail else "no tested rate breaks it")
    alike = []
    if rate_fail is not None:
        slower = [r for r in runs if r.label in held_rates and r.scenario.control_period > rate_fail.scenario.control_period]
        alike = [r for r in slower if rate_fail.trace.completed and _swing(r) >= 0.8 * _swing(rate_fail)]
        if alike:  # the last 0.5 s's mean fell inside the band by chance: they swing as far as the failing rate
            rate += (f"; {', '.join(r.label for r in alike)} end{'s' if len(alike) == 1 else ''} within the band only "
                     f"by where the last 0.5 s falls: over the last {SWING_TAIL:g} s "
                     f"{'it swings' if len(alike) == 1 else 'they swing'} as far "
                     f"({', '.join(f'{_swing(r):.3g}' for r in alike)} rad, against {_swing(rate_fail):.3g} rad)")
        elif slower:
            rate += f", yet balances again at {', '.join(r.label for r in slower)}: the limit is not a single rate"
    delay = (f"it breaks with {delay_fail.label.split('+ ')[1]} ({why(delay_fail)})" if delay_fail
             else "no tested delay breaks it")
    longest = max((r.scenario.delay for r in held_delays), default=0.0)
    period = runs[0].scenario.control_period
    margins = _measured_and_predicted(plant, runs)
    room = (margins[0] if margins else longest) / period  # the bisected margin where a tested delay breaks it
    inside = ("far inside that margin" if room >= 10 else f"within that margin, which is only {room:g} periods"
              if room >= 1 else "not within it: even one period of delay breaks the loop")
    if not _holds(runs[0]):  # the undelayed 1 kHz run: every delay is measured against it
        inside = (f"not what limits this rig: the undelayed 1 kHz run does not hold either ({why(runs[0])}), so "
                  "the delays tried are judged against a loop that already fails")
    balanced = [r for r in held_rates if r not in {a.label for a in alike}]
    return [
        f"The continuous design balances at {', '.join(balanced)}; {rate}. The velocities come from the "
        "ramp-invariant filtered derivative, which reads a sampled ramp's slope exactly at every rate, so this is "
        "the sampling's limit, not the filter's." if balanced else
        f"The continuous design holds at none of the rates tried, 1 kHz included ({why(runs[0])}): on this rig "
        "the sampling is not what limits it.",
        f"At 1 kHz, of the delays tried, it tolerates up to {longest * 1e3:g} ms; {delay}. "
        f"Seed 000's {period * 1e3:g} ms sampling period is {inside}.",
    ] + _margin_finding(plant, runs)


def _margin_finding(plant, runs) -> list[str]:
    margins = _measured_and_predicted(plant, runs)
    if margins is None:
        return []
    measured, predicted = margins
    if predicted is None:
        return [f"Bisected in MuJoCo, the delay margin is {measured * 1e3:.0f} ms; the linear loop's gain never "
                "crosses 1 on this plant, so it gives no phase margin to predict it from."]
    base = runs[0]
    unit = f" {plant.input_unit}".rstrip()
    why = []
    if _clamped(base) > CLAMPED:
        why.append(f"the input sits at its ±{base.trace.input_limit:g}{unit} clamp {100 * _clamped(base):.0f} % of the "
                   f"time even without delay (commanded up to {base.values['u_peak_commanded']:.3g}{unit})")
    if dry := dry_friction_words(plant):
        why.append(f"the rig has dry friction ({dry}), which the linear loop leaves out")
    caveat = (f" The prediction is of the linear loop; here {' and '.join(why)}, so the two need not agree: their gap "
              "is shown, not checked." if why else "")
    predicts = (f"the linear loop predicts {predicted.margin * 1e3:.1f} ms (phase margin {predicted.phase_margin:.1f}° "
                f"at the {predicted.crossover:.2f} rad/s crossover, python-control's stability_margins; PM/ω)"
                if predicted.phase_margin > 0 else
                f"the linear loop is unstable without any delay (phase margin {predicted.phase_margin:.1f}° at the "
                f"{predicted.crossover:.2f} rad/s crossover, python-control's stability_margins), so it predicts "
                "no margin")
    return [f"Bisected in MuJoCo, the delay margin is {measured * 1e3:.0f} ms (the longest whole-ms delay with "
            f"|θ| under {MARGIN_AMPLITUDE:g} rad over the last 10 s of {MARGIN_RUN:g} s); {predicts}." + caveat]


SCENARIO = Scenario(
    name="sampling_and_delay",
    summary="seed 000's balance at 1 kHz, 200 Hz, 50 Hz and lower, and with 1-150 ms input delay: where it breaks",
    plant="quanser_ip01",
    duration=10.0,
    x0=(0.0, 0.05, 0.0, 0.0),
    controller=PolePlacement(POLES_FINAL),
    estimator=DirtyDerivativeRecipe(SEED000_DERIVATIVE_TAU),
    sensors=rig_potentiometers,
    timestep=1e-3,
    input_limit=SEED000_VOLTAGE,
    spec=Spec(final_theta=HOLD, info=()),
    variants=VARIANTS,
    checks=margin_rows,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
