"""Dot products summed in the written order: the arithmetic both loop paths share.

The compiled callback (:mod:`invpend.compiled`) and the Python loop must
give the same trace bit for bit: with quantised sensors one rounding of
difference in u can flip a reading by a count a few samples later, and the
two runs then part by millimetres. numpy's products go through BLAS, whose
order of summation is its own (and differs between builds and CPUs). These
sum left to right, ``((a0·b0 + a1·b1) + a2·b2) + …``, one rounding per
product and per sum and no fused multiply-add, which the compiled kernel
repeats (``compiled._dot``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

__all__ = ["dot", "matvec"]


@functools.lru_cache(maxsize=None)
def dot(n: int) -> Callable[[Sequence[float], Sequence[float]], float]:
    """``f(a, b) = a[0]·b[0] + a[1]·b[1] + … + a[n−1]·b[n−1]``, summed left to right (0.0 for n = 0).

    Written out as one expression for its length (Python's ``+`` associates
    to the left): for the observer's 5 × 7 product a loop over the terms
    costs 3.4 times numpy's product, the written-out expressions (:func:`matvec`)
    1.5 times.
    """
    if n == 0:
        return lambda a, b: 0.0
    return eval("lambda a, b: " + " + ".join(f"a[{i}] * b[{i}]" for i in range(n)))  # noqa: S307  (our own text)


@functools.lru_cache(maxsize=None)
def matvec(rows: int, cols: int) -> Callable[[Sequence[float], Sequence[float]], list[float]]:
    """``f(A, v)``: ``A·v`` for A ``rows × cols`` flattened row by row, each entry summed as :func:`dot`.

    One expression for the whole product: a call of :func:`dot` per row costs 1.4 times as much.
    """
    entries = (" + ".join(f"A[{i * cols + j}] * v[{j}]" for j in range(cols)) or "0.0" for i in range(rows))
    return eval("lambda A, v: [" + ", ".join(entries) + "]")  # noqa: S307  (our own text)
