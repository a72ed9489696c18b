"""Estimators judged in MuJoCo when the physics differs from their model (the check of ``robust_filtering``).

Each variant of the scenario (one estimator each, the same controller,
sensors and noise) is run again on the nominal plant with ``nominal_seeds``
noise seeds, and on ``samples`` plants drawn from the plant's
``[uncertainty]`` table (seeded Latin hypercube, as ``invpend sweep``), the
estimator designed on the nominal plant, sample i with noise seed
``seed + i`` for every variant. Per estimator: the RMS estimation error of
each velocity after ``after`` seconds — on the nominal plant the mean over
the seeds and its seed-to-seed standard deviation, across the set the mean
and the worst — and the success rate (the run completes and its final |θ| is
below ``theta_ok``) with its 95 % Wilson interval. The ratio rows compare
``robust`` with ``standard``. Then one mismatch at a time: each uncertain
field at the low and at the high end of its range, the others nominal, with
``ends_seeds`` noise seeds; the rows give both filters' errors at the end
where the standard filter errs most (its RMS errors summed relative to its
nominal ones), the clearest case of "the physics differs from the design
model".
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from invpend.errors import InvpendError
from invpend.metrics import Row, figures, rms
from invpend.params import Plant
from invpend.sampling import samples_for
from invpend.sweep_stats import wilson
from invpend.uncertainty import dimensions

__all__ = ["EstimatorCampaign", "EstimatorOutcome"]

_VELOCITIES = ((2, "dx/dt", "m/s"), (3, "dθ/dt", "rad/s"))


SAME = 0.02
"""Error ratios within this of 1 are "about the same" in the findings [-]."""


def _compared(ratios) -> str:
    """The robust filter's dx/dt and dθ/dt error ratios in words: lower, higher or about the same on each."""
    words = ["lower" if x < 1 - SAME else "higher" if x > 1 + SAME else "about the same" for x in ratios]
    if words[0] == words[1]:
        return f"{words[0]} on both"
    return f"{words[0]} on dx/dt, {words[1]} on dθ/dt"


@dataclass(frozen=True)
class EstimatorOutcome:
    """One estimator on the nominal plant and across the set.

    Attributes:
        nominal, nominal_spread: mean and standard deviation over the noise seeds of the RMS errors of
            (x, θ, dx/dt, dθ/dt) on the nominal plant [m, rad, m/s, rad/s].
        mismatched, worst: mean and largest RMS errors over the sampled plants.
        succeeded, samples: sampled plants that balanced, of how many.
        ends: ``(field, value, errors)`` for each uncertain field at each end of its range (the others
            nominal): the mean RMS errors of (x, θ, dx/dt, dθ/dt) over the end seeds.
    """

    nominal: tuple[float, ...]
    nominal_spread: tuple[float, ...]
    mismatched: tuple[float, ...]
    worst: tuple[float, ...]
    succeeded: int
    samples: int
    ends: tuple[tuple[str, float, tuple[float, ...]], ...] = ()

    @property
    def rate(self) -> float:
        return self.succeeded / self.samples


def _errors(trace, after: float) -> np.ndarray:
    keep = trace.t >= after
    err = trace.estimate[keep, :4] - trace.state[keep, :4]
    return np.array([rms(err[:, j]) for j in range(4)])


@dataclass(frozen=True)
class EstimatorCampaign:
    """The check: every variant's estimator on the nominal plant and across the uncertainty set.

    Attributes:
        standard, robust: labels of the two variants compared by the ratio rows.
        samples: plants drawn from the uncertainty set; seed: their seed.
        nominal_seeds: noise seeds on the nominal plant (``seed`` onwards); ends_seeds: at each range's end.
        after: the RMS errors are taken after this time [s] (the start's transient left out).
        theta_ok: a run balances when its final |θ| is below this [rad].
    """

    standard: str = "Kalman"
    robust: str = "robust Kalman"
    samples: int = 100
    seed: int = 2017
    nominal_seeds: int = 20
    ends_seeds: int = 5
    after: float = 0.5
    theta_ok: float = 0.05

    def outcomes(self, plant: Plant, runs) -> dict[str, EstimatorOutcome]:
        """Each variant's outcome, by label (computed once per plant and scenario)."""
        if not plant.uncertainty:
            raise InvpendError(f"{plant.name}: {runs[0].scenario.name} needs the plant's [uncertainty] table "
                               "(or --uncertain)")
        scenarios = tuple((r.label, replace(r.scenario, checks=None, findings=None, report=None, variants=())) for r in runs)
        return _outcomes(self, plant, plant.uncertainty_box, scenarios)

    def __call__(self, plant: Plant, runs) -> list[Row]:
        found = self.outcomes(plant, runs)
        rows = []
        for label, o in found.items():
            rows += [Row.info(f"{label}: success_rate", o.rate),
                     Row.info(f"{label}: success_rate, 95 % interval low", wilson(o.succeeded, o.samples)[0]),
                     Row.info(f"{label}: success_rate, 95 % interval high", wilson(o.succeeded, o.samples)[1])]
            for j, name, unit in _VELOCITIES:
                rows += [Row.info(f"{label}: RMS {name} error, nominal plant", o.nominal[j], unit),
                         Row.info(f"{label}: RMS {name} error, nominal plant, spread over the seeds",
                                  o.nominal_spread[j], unit),
                         Row.info(f"{label}: RMS {name} error across the set, mean", o.mismatched[j], unit),
                         Row.info(f"{label}: RMS {name} error across the set, worst", o.worst[j], unit)]
        if self.standard in found and self.robust in found:
            s, r = found[self.standard], found[self.robust]
            for j, name, _ in _VELOCITIES:
                rows += [Row.info(f"{self.robust} / {self.standard}: RMS {name} error, nominal plant",
                                  r.nominal[j] / s.nominal[j]),
                         Row.info(f"{self.robust} / {self.standard}: RMS {name} error across the set, mean",
                                  r.mismatched[j] / s.mismatched[j])]
            harshest = self.harshest(s)
            if harshest is not None:
                i, (field, value, _) = harshest
                for label, o in ((self.standard, s), (self.robust, r)):
                    rows += [Row.info(f"{label}: RMS {name} error at {field} = {value:g}", o.ends[i][2][j], unit)
                             for j, name, unit in _VELOCITIES]
                rows += [Row.info(f"{self.robust} / {self.standard}: RMS {name} error at {field} = {value:g}",
                                  r.ends[i][2][j] / s.ends[i][2][j]) for j, name, _ in _VELOCITIES]
        return rows

    def harshest(self, standard: EstimatorOutcome):
        """``(index, end)`` of the range end where the standard filter's velocity errors grow most, or None."""
        growth = [sum(e[2][j] / standard.nominal[j] for j, *_ in _VELOCITIES) for e in standard.ends]
        if not any(map(math.isfinite, growth)):  # none, or a run too short to measure after ``after``
            return None
        i = int(np.nanargmax(growth))
        return i, standard.ends[i]

    def findings(self, plant: Plant, runs) -> list[str]:
        """What the campaign shows, in sentences."""
        found = self.outcomes(plant, runs)
        out = []
        for label, o in found.items():
            out.append(f"{label}: balanced {o.succeeded} of {o.samples} plants of the set; RMS dx/dt, dθ/dt "
                       f"errors {o.nominal[2]:.3g} m/s, {o.nominal[3]:.3g} rad/s on the nominal plant (±"
                       f"{o.nominal_spread[2]:.2g}, ±{o.nominal_spread[3]:.2g} over {self.nominal_seeds} noise "
                       f"seeds), {o.mismatched[2]:.3g} m/s, {o.mismatched[3]:.3g} rad/s on average across the "
                       f"set (worst {o.worst[2]:.3g}, {o.worst[3]:.3g}).")
        if self.standard not in found or self.robust not in found:
            return out
        s, r = found[self.standard], found[self.robust]
        across = [r.mismatched[j] / s.mismatched[j] for j, *_ in _VELOCITIES]
        if not all(map(math.isfinite, across)):
            return out + [f"The errors cannot be compared: nothing is measured after {self.after:g} s."]
        nominal = [(r.nominal[j] - s.nominal[j]) / max(s.nominal_spread[j], 1e-300) for j, *_ in _VELOCITIES]
        worst = [r.worst[j] / s.worst[j] for j, *_ in _VELOCITIES]
        out.append(f"Across the set the {self.robust} filter's mean RMS dx/dt and dθ/dt errors are {across[0]:.2f}× "
                   f"and {across[1]:.2f}× the {self.standard} filter's ({_compared(across)}), its worst-case errors "
                   f"{worst[0]:.2f}× and {worst[1]:.2f}×; on the nominal plant its errors differ from the "
                   f"{self.standard} filter's by {nominal[0]:+.1f} and {nominal[1]:+.1f} seed-to-seed standard "
                   "deviations.")
        harshest = self.harshest(s)
        if harshest is not None:
            i, (field, value, errs) = harshest
            at = [r.ends[i][2][j] / errs[j] for j, *_ in _VELOCITIES]
            grown = [errs[j] / s.nominal[j] for j, *_ in _VELOCITIES]
            out.append(f"One mismatch at a time, the {self.standard} filter errs most at {field} = {value:g} "
                       f"(its dx/dt, dθ/dt errors {grown[0]:.1f}× and {grown[1]:.1f}× its nominal ones); there the "
                       f"{self.robust} filter's are {at[0]:.2f}× and {at[1]:.2f}× the {self.standard} filter's "
                       f"({_compared(at)}).")
        names = [name for _, name, *_ in _VELOCITIES]
        dearer = [f"{name} {ratio:.2f}×" for name, ratio in zip(names, across) if ratio > 1 + SAME]
        costs = [where for where, higher in ((f"on average ({', '.join(dearer)})", bool(dearer)),
                                              ("on the nominal plant", max(nominal) > 2)) if higher]
        if min(s.succeeded, r.succeeded) < s.samples / 2:
            out.append(f"Few of the runs balanced ({s.succeeded} and {r.succeeded} of {s.samples}): the errors are "
                       "of runs that mostly did not balance, each over the time it ran, so they say little about "
                       "either filter.")
        if costs:
            gain = "a little in the worst case" if min(worst) < 1 - SAME else "nothing measured here"
            out.append("Why: Sayed's filter minimises, at each step, the worst case of a regularised residual over "
                       "the whole norm-bounded set, not the error variance on the plants one meets; it shrinks the "
                       f"model it predicts with (F̂ = (F − …)·(I − λ̂·P̂·E_FᵀE_F)), which buys {gain} and costs "
                       f"{' and '.join(costs)}.")
        return out


@functools.lru_cache(maxsize=4)
def _outcomes(campaign: EstimatorCampaign, plant: Plant, box: tuple, scenarios: tuple) -> dict[str, EstimatorOutcome]:
    from invpend import kernels
    from invpend.runner import simulate

    kernels.preload()  # hundreds of runs: the compiled loop pays for its load
    draws = samples_for(dimensions(plant), campaign.samples, campaign.seed)
    found = {}
    for label, sc in scenarios:
        if sc.estimator is None:
            continue

        def trace_on(physics: Plant, k: int):
            """The run on ``physics`` with noise seed ``seed + k``, the estimator designed on the nominal plant."""
            return simulate(replace(sc, seed=campaign.seed + k), physics, design_plant=plant)[0]

        nominal = np.array([_errors(trace_on(plant, k), campaign.after) for k in range(campaign.nominal_seeds)])
        errors, succeeded = [], 0
        for i, draw in enumerate(draws):
            trace = trace_on(plant.with_values(draw.values), i)
            errors.append(_errors(trace, campaign.after))
            succeeded += bool(trace.completed and figures(trace)["final_theta"] < campaign.theta_ok)
        errors = np.array(errors)
        ends = []
        for r in plant.uncertainty:
            for value in (r.low, r.high):
                at = plant.with_values({r.field: value})
                errs = [_errors(trace_on(at, k), campaign.after) for k in range(campaign.ends_seeds)]
                ends.append((r.field, value, tuple(np.mean(errs, axis=0))))
        found[label] = EstimatorOutcome(
            nominal=tuple(nominal.mean(0)), nominal_spread=tuple(nominal.std(0, ddof=1)),
            mismatched=tuple(errors.mean(0)), worst=tuple(errors.max(0)), succeeded=succeeded, samples=len(draws),
            ends=tuple(ends))
    return found
