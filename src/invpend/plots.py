"""Figures drawn with matplotlib (imported only when a figure is drawn)."""

from __future__ import annotations

from pathlib import Path

from invpend.sweep_stats import is_valid

__all__ = ["scatter_png"]


def scatter_png(rows: list[dict], fx: str, fy: str | None, path: Path) -> None:
    """Pass (o) / fail (x) over the one or two most influential parameters."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
    kinds = ((True, "o", "tab:green", "pass"), (False, "x", "tab:red", "fail"), (None, ".", "tab:gray", "invalid"))
    for passed, marker, color, label in kinds:
        pts = [r for r in rows if (bool(r["passed"]) == passed if is_valid(r) else passed is None)]
        if passed is None and not pts:
            continue
        xs = [r[fx] for r in pts]
        ys = [r[fy] for r in pts] if fy else [0.0] * len(pts)
        ax.scatter(xs, ys, marker=marker, c=color, label=f"{label} ({len(pts)})", s=18)
    ax.set_xlabel(fx)
    ax.set_ylabel(fy or "")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
