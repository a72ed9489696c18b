"""A sweep's figures, drawn with matplotlib (imported only when a figure is drawn)."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from invpend.metrics import FIGURES
from invpend.params import field_spec
from invpend.sweep_stats import is_valid

__all__ = ["scatter_png"]


def _axis_label(field: str) -> str:
    unit = field_spec(field).unit
    return f"{field} [{unit}]" if unit else field


def scatter_png(rows: list[dict], fx: str, fy: str | None, path: Path, *, nominal: dict[str, float] | None = None,
                limits: dict[str, tuple[float, bool]] | None = None, title: str = "", input_unit: str = "V") -> None:
    """The sweep's picture, written to ``path``.

    One parameter: each bounded spec figure against it (one panel each, its limit as a line, passing samples
    green, failing red, the nominal value as a vertical line). Two: the pass/fail map over both, the nominal
    point marked, each failing sample labelled by why it stopped early, or else the first spec row it fails.

    Args:
        rows: the sweep's rows (parameters, ``passed``, ``failed_on``, every figure).
        fx, fy: the parameters on the axes (``fy`` None for a one-parameter picture).
        nominal: the nominal plant's value of each parameter.
        limits: ``figure -> (limit, at_least)`` of the spec's bounded figures.
        title: what was swept (scenario, plant, rate).
        input_unit: the plant's input unit, "V" or "" (a force drive's command, labelled "[command]").
    """
    from matplotlib.figure import Figure

    valid = [r for r in rows if is_valid(r)]
    invalid = [r for r in rows if not is_valid(r)]
    nominal = nominal or {}
    figures = [f for f in (limits or {}) if f != "completed" and any(isinstance(r.get(f), float) for r in valid)]
    if fy is None and figures:
        fig = Figure(figsize=(7, 2.2 * len(figures) + 1), dpi=110, layout="constrained")
        axes = fig.subplots(len(figures), 1, sharex=True, squeeze=False)[:, 0]
        for ax, name in zip(axes, figures):
            for passed, color, label in ((True, "tab:green", "pass"), (False, "tab:red", "fail")):
                pts = [r for r in valid if bool(r["passed"]) == passed]
                ax.scatter([r[fx] for r in pts], [r.get(name, math.nan) for r in pts], c=color, s=16,
                           label=f"{label} ({len(pts)})")
            limit, at_least = limits[name]
            ax.axhline(limit, color="black", ls="--", lw=1, label=f"limit ({'≥' if at_least else '≤'} {limit:g})")
            if fx in nominal:
                ax.axvline(nominal[fx], color="tab:blue", ls=":", lw=1, label="nominal")
            unit = FIGURES.get(name, ("",))[0]
            unit = (input_unit or "command") if unit == "V" else unit
            ax.set_ylabel(f"{name} [{unit}]" if unit else name)
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=7)
        axes[-1].set_xlabel(_axis_label(fx))
    else:
        fig = Figure(figsize=(7, 5), dpi=110, layout="constrained")
        ax = fig.subplots()
        for passed, marker, color, label in ((True, "o", "tab:green", "pass"), (False, "x", "tab:red", "fail")):
            pts = [r for r in valid if bool(r["passed"]) == passed]
            ys = [r[fy] for r in pts] if fy else [0.0] * len(pts)
            ax.scatter([r[fx] for r in pts], ys, marker=marker, c=color, s=22, label=f"{label} ({len(pts)})")
            if not passed and fy:
                for r in pts:
                    why = r["stop_reason"].split(" at ")[0].split(":")[0] if r.get("stop_reason") else \
                        str(r.get("failed_on", "")).split("; ")[0]
                    ax.annotate(why, (r[fx], r[fy]), fontsize=5,
                                xytext=(3, 3), textcoords="offset points", color="tab:red")
        if invalid:
            ax.scatter([r[fx] for r in invalid], [r[fy] for r in invalid] if fy else [0.0] * len(invalid),
                       marker=".", c="tab:gray", label=f"invalid ({len(invalid)})")
        if fx in nominal and (fy is None or fy in nominal):
            ax.scatter([nominal[fx]], [nominal[fy] if fy else 0.0], marker="*", s=160, c="tab:blue", label="nominal",
                       zorder=5)
        ax.set_xlabel(_axis_label(fx))
        ax.set_ylabel(_axis_label(fy) if fy else "")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(textwrap.fill(title or "sweep", 90), fontsize=9)
    fig.savefig(path)
