"""Seed 000's two modelling mistakes: a controller designed on the wrong model, run on the right physics.

Seed 000 designed on a model with (a) the pendulum inertia about the pivot
used where the centre-of-mass inertia belongs (m·l² counted twice) and (b)
the back-EMF force written with Kg instead of Kg². On its rig the
observer-based controller went unstable, though the filtered derivative
had balanced (oscillating). Here the final pole set and the observer are
designed on the correct model, on each mistake alone and on both, and run
on the MuJoCo physics from measured x and θ (12-bit potentiometers, 3.5 V),
balancing from 0.05 rad and taking the 0.30 m step at t = 1 s; a last
variant uses the filtered derivative with both mistakes, as the rig first
did. The correct design must balance; the mistakes' runs are the finding.
"""

import functools

import numpy as np

from invpend.metrics import Spec
from invpend.model import linearize
from invpend.recipes import DirtyDerivativeRecipe, Observer, PolePlacement, Step, design_model, measured_outputs
from invpend.scenario import Scenario, Variant, main
from invpend.seeds import (POLES_FINAL, SEED000_DERIVATIVE_TAU, SEED000_OBSERVER_POLES, SEED000_STEP, SEED000_VOLTAGE,
                           SeedMistakes, rig_potentiometers)

MODELS = {
    "correct model": SeedMistakes(),
    "inertia about the pivot": SeedMistakes(inertia_about_pivot=True),
    "back-EMF with Kg": SeedMistakes(back_emf_kg=True),
    "both mistakes": SeedMistakes(inertia_about_pivot=True, back_emf_kg=True),
}


def _variant(label, model, derivative=False):
    estimator = DirtyDerivativeRecipe(SEED000_DERIVATIVE_TAU) if derivative else Observer(SEED000_OBSERVER_POLES, model=model)
    return Variant(label, {"controller": PolePlacement(POLES_FINAL, model=model), "estimator": estimator},
                   informative=label != "correct model")


@functools.lru_cache(maxsize=32)  # asked for by the report and by the findings
def slowest_pole(plant, model, derivative=False) -> float:
    """Largest real part of the true linear closed loop [1/s] (full state for the derivative)."""
    A, B = design_model(plant)
    Aw, Bw = design_model(plant, model)
    K = PolePlacement(POLES_FINAL, model=model)(plant, 1e-3, 1.0).gain.K
    if derivative:
        return float(np.linalg.eigvals(A - B @ K).real.max())
    from invpend.design import observer

    C = measured_outputs()
    L = observer(Aw, C, SEED000_OBSERVER_POLES).L
    closed = np.block([[A, -B @ K], [L @ C, Aw - Bw @ K - L @ C]])
    return float(np.linalg.eigvals(closed).real.max())


BARELY = -0.5
"""A stable closed loop whose slowest pole is above this [1/s] (a time constant over 2 s) is called barely stable."""


def _held(run) -> bool:
    return run.trace.completed and run.values["final_theta"] < 0.05


def _clamp(plant, run) -> str:
    """How hard the run leaned on the clamp: its limit, the largest command and the time held there."""
    t = run.trace
    unit = f" {plant.input_unit}".rstrip()
    held = f", held there for {run.values['saturation_time']:.3g} s" if run.values["saturation_time"] > 0 else ""
    return f"the ±{t.input_limit:g}{unit} clamp (commanded up to {run.values['u_peak_commanded']:.3g}{unit}{held})"


def _over_the_edge(plant, run) -> str:
    """What took a run whose linear loop is stable over the edge: a reference beyond the end stops it met, the
    clamp it was held at, or else what the linear model leaves out."""
    half = plant.cart.travel / 2
    if "end stop" in (run.trace.stop_reason or "") and np.abs(run.trace.reference).max() >= half:
        return f"the step's reference lies at or beyond this rig's ±{half:g} m end stops (see the note)"
    if run.values["saturation_time"] >= 0.01:
        return f"{_clamp(plant, run)} and the step take it over the edge"
    return (f"the clamp hardly acted ({_clamp(plant, run)}), so what the linear model leaves out, the swing's "
            "nonlinearity and the sensors, takes it over the edge")


def findings(plant, runs):
    out = []
    correct = runs[0]
    if not _held(correct):  # nothing to blame the mistakes against
        clamp = f", {_clamp(plant, correct)}" if correct.values["saturation_time"] > 0 else ""
        out.append(f"The correct model's design fails too on this rig ({correct.trace.stop_reason or 'it does not settle'}; "
                   f"slowest closed-loop pole {slowest_pole(plant, MODELS['correct model']):+.2f} 1/s{clamp}): "
                   "the mistakes' runs below say nothing about the mistakes.")
    for run in runs[1:]:
        model = MODELS[run.label.replace(", derivative", "")]
        derivative = run.label.endswith("derivative")
        pole = slowest_pole(plant, model, derivative)
        how = "the filtered derivative" if derivative else "the observer"
        name = run.label[0].upper() + run.label[1:]
        if model.back_emf_kg and plant.motor is None:
            name += " (no motor on this rig: the back-EMF mistake does not apply)"
        elif model.back_emf_kg and plant.motor.gear_ratio == 1:
            name += " (Kg = 1 on this rig: Kg and Kg² are one, so the back-EMF mistake is no mistake here)"
        if _held(run):
            out.append(f"{name}, with {how}: still balances (slowest closed-loop pole {pole:+.2f} 1/s).")
        elif pole > 0:
            out.append(f"{name}, with {how}: unstable — the real closed loop has a pole at {pole:+.2f} 1/s "
                       f"({run.trace.stop_reason or 'it does not settle'}).")
        else:
            margin = "barely stable" if pole > BARELY else "stable"
            out.append(f"{name}, with {how}: fails ({run.trace.stop_reason or 'it does not settle'}) though its linear "
                       f"closed loop is {margin} (slowest pole {pole:+.2f} 1/s): {_over_the_edge(plant, run)}.")
    if not _held(correct):
        return out
    alone = [r for r in runs[1:3] if not _held(r)]  # each mistake on its own, where it failed
    unstable = [r.label for r in alone if slowest_pole(plant, MODELS[r.label]) > 0]
    if unstable:
        out.append(f"Alone, only {' and '.join(f'“{label}”' for label in unstable)} explains the instability seed 000 "
                   "met with its observer.")
    else:
        failed = [f"“{r.label}”" for r in alone]
        out.append("Neither mistake alone destabilises this loop" + (
            f"; {' and '.join(failed)} fail{'s' if len(failed) == 1 else ''} on this rig with a stable linear loop "
            "(see above)." if failed else "."))
    return out


def report(plant, runs):
    A, _ = linearize(plant)
    lines = ["closed loop of the real plant under each design (linear, observer-based unless noted):"]
    for run in runs:
        model = MODELS[run.label.replace(", derivative", "")]
        pole = slowest_pole(plant, model, run.label.endswith("derivative"))
        lines.append(f"  {run.label:<34} slowest pole {pole:+.3f} 1/s")
    return lines


SCENARIO = Scenario(
    name="model_mismatch",
    summary="seed 000's modelling mistakes (m·l² twice; Kg for Kg²) alone and together, observer-based, on the right physics",
    plant="quanser_ip01",
    duration=20.0,
    x0=(0.0, 0.05, 0.0, 0.0),
    controller=PolePlacement(POLES_FINAL),
    sensors=rig_potentiometers,
    reference=Step(SEED000_STEP, at=1.0),
    step_time=1.0,
    input_limit=SEED000_VOLTAGE,
    spec=Spec(final_theta=0.05, info=("u_peak_commanded", "x_peak")),
    variants=tuple(_variant(label, model) for label, model in MODELS.items())
    + (_variant("both mistakes, derivative", MODELS["both mistakes"], derivative=True),),
    report=report,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
