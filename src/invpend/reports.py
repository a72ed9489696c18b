"""The text reports the tool prints and writes: one place for every table and summary.

Each function returns lines (or prints to a stream); none computes anything
a report shows — the numbers come from the module that owns them.
"""

from __future__ import annotations

__all__ = ["sweep_summary_lines"]


def sweep_summary_lines(name: str, nominal, s: dict, stopped: bool, planned: int) -> list[str]:
    """The lines of a sweep's summary.txt (and what it prints): rate, invalid samples, influence, spread, worst."""
    lo, hi = s["rate_ci95"]
    valid = "valid " if s["invalid"] else ""
    if s["samples"]:
        lines = [f"{name} on {nominal.name}: {s['passed']} of {s['samples']} {valid}samples pass "
                 f"({100 * s['rate']:.1f} %, 95 % interval {100 * lo:.1f}–{100 * hi:.1f} %)"]
    else:
        lines = [f"{name} on {nominal.name}: no valid samples"]
    if s["invalid"]:
        lines.append(f"invalid: {s['invalid']} sample{'s' if s['invalid'] > 1 else ''} outside the plant's physical "
                     "range, not run and not counted "
                     "in the pass rate (valid = False in results.csv, with the reason)")
    if stopped:
        lines.append(f"stopped: {s['samples'] + s['invalid']} of {planned} samples finished (written)")
    if s["influence"]:
        lines.append("pass/fail correlates with: " + ", ".join(f"{f} ({c:+.2f})" for f, c in s["influence"]))
    for key, (lo_v, med, hi_v) in s["spread"].items():
        lines.append(f"  {key:<20} min {lo_v:.4g}  median {med:.4g}  max {hi_v:.4g}")
    if s["worst"] is not None:
        w = s["worst"]
        params = ", ".join(f"{k} = {v:.4g}" for k, v in w.items() if "." in k)
        lines.append(f"worst sample #{w['index']}: {params}; "
                     f"{'passed' if w['passed'] else 'failed'}{': ' + w['stop_reason'] if w['stop_reason'] else ''}")
    return lines
