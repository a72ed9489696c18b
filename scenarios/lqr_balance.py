"""Seed 001's LQR (Q = I, R = 0.1) balancing its rig from several initial angles.

Seed 001 designed its LQR on a model whose B is about eight orders of
magnitude too small and published K ≈ 1e11·[0, 1.1458, 0, 0.3032]. This
scenario designs the same weights on the corrected model
(models/plants/ifam_lqr.toml), prints K, P and the closed-loop poles next to
what seed 001 published (models/published/ifam_lqr.toml), and balances the
rig from 2°, 5° and 10°; 15° shows where this gain stops catching it
inside the (assumed) 0.8 m track.
"""

import math

import numpy as np

from invpend.metrics import Spec
from invpend.paths import models_dir
from invpend.published import compare, load_published
from invpend.recipes import LQR
from invpend.gains import poles_text
from invpend.scenario import Scenario, Variant, main
from invpend.seeds import SEED001_Q, SEED001_R

PUBLISHED = models_dir() / "published" / "ifam_lqr.toml"


def _published():
    return load_published(PUBLISHED)


def _is_seed_rig(plant) -> bool:
    """Seed 001's numbers only mean something next to its own rig."""
    return plant.path is not None and plant.path.stem == _published().plant


def report(plant, runs):
    gain = runs[0].controller.gain
    lines = [
        "LQR with Q = I, R = 0.1 on the plant's model:",
        "  K (tool)        = [" + ", ".join(f"{k:.4g}" for k in np.ravel(gain.K)) + "]",
        "  P (tool)        = " + "; ".join("[" + ", ".join(f"{v:.4g}" for v in row) + "]" for row in gain.P),
        f"  closed-loop poles (tool): {poles_text(gain.poles)}",
        f"  eig(A) (tool): {poles_text(np.linalg.eigvals(_design_A(plant)))}",
    ]
    if _is_seed_rig(plant):
        pub = _published()
        K_pub = pub.K @ pub.to_tool()
        lines += [
            "next to what seed 001 published (mapped to the tool's angle convention):",
            "  K (seed 001)    = [" + ", ".join(f"{k:.4g}" for k in K_pub) + "]  (its printout: 1e11·[0 1.1458 0 0.3032])",
            "  P (seed 001)    : not published",
            f"  eig(A) (seed 001): {', '.join(f'{e:g}' for e in pub.eigenvalues)}",
        ]
    return lines


def _design_A(plant):
    from invpend.recipes import design_model

    return design_model(plant)[0]


def findings(plant, runs):
    gain = runs[0].controller.gain
    caught = [r.label for r in runs if r.trace.completed and r.values["final_theta"] < 0.01]
    lost = [f"{r.label} ({r.trace.stop_reason})" for r in runs if not r.trace.completed]
    tail = f"; from {', '.join(lost)} it does not" if lost else ""
    gain_is = "that gain" if _is_seed_rig(plant) else "the LQR's gain (Q = I, R = 0.1 on this rig)"
    out = [f"With {gain_is} the rig balances from {', '.join(caught) or 'none of the angles'}{tail}."]
    if _is_seed_rig(plant):
        b = {e.what: e for e in compare(_published(), plant).entries}["B[x_dot]"]
        out.insert(0,
            f"Seed 001's B is {b.published:.3g} where its own formula with its own numbers gives {b.own:.3g} "
            f"(and the corrected plant {b.corrected:.3g}), about 10^{math.log10(abs(b.own / b.published)):.0f} too small, "
            f"so its LQR needed gains near 1e11 to make R = 0.1 matter; with the right B the same weights give "
            f"|K| ≤ {np.abs(gain.K).max():.3g} and closed-loop poles at {poles_text(gain.poles)} 1/s.")
    return out


SCENARIO = Scenario(
    name="lqr_balance",
    summary="seed 001's LQR (Q = I, R = 0.1) on ifam_lqr from 2°, 5°, 10° (15°: where it stops); K, P vs published",
    plant="ifam_lqr",
    duration=6.0,
    controller=LQR(q=SEED001_Q, r=SEED001_R),
    spec=Spec(final_theta=0.01, info=("u_peak_commanded", "x_peak")),
    variants=tuple(
        Variant(f"{deg}°", {"x0": (0.0, math.radians(deg), 0.0, 0.0)}, informative=deg > 10) for deg in (2, 5, 10, 15)
    ),
    report=report,
    findings=findings,
)

if __name__ == "__main__":
    main(SCENARIO)
