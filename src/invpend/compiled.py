"""The closed loop of a linear controller as one compiled MuJoCo control callback.

:class:`invpend.sim.ClosedLoop` runs its per-step work in Python (a
callback that MuJoCo calls every physics step, taking the GIL each time).
When the controller and the estimator are linear pieces — they return a
:class:`LinearProgram` from ``program()`` — the same work runs here instead,
in one C function compiled by numba (``@cfunc``) and handed to
``mujoco.set_mjcb_control`` as a ctypes pointer, which the bindings install
as the raw C callback without taking the GIL (MuJoCo's Python docs,
``doc/python.rst``, "Callbacks"). Per physics step it does what
``ClosedLoop.physics_step`` and ``ClosedLoop.sample`` do, in the same order
and with the same arithmetic: disturbances into ``qfrc_applied``; every
``sub`` steps a sample — the NaN check, the sensors (offset, the noise
drawn before the run from the run's seeded generator, clip, quantisation
rounding half to even like Python's ``round``), the estimator (full state,
filtered derivative, linear observer / Kalman filter in the current form,
or the observer with the state feedback folded in), the feedback (state
feedback, integral tracking with conditional-integration anti-windup), the
trace row and the estimate, the clamp and the hold, the end-stop and fall
checks; then the delay line.

How a run's numbers reach the callback. A C callback is process-global and
gets only ``(const mjModel* m, mjData* d)``. Each run owns a small int64
header array (:class:`Run`): the addresses of its other arrays (the loop's
own trace buffers, the noise, the reference, the parameters and the work
state), its sizes and indices, and the counters the stepping loop reads.
The header's address sits in ``d->userdata[0]`` (the loop's model is
compiled with ``nuserdata = 1``; the int64 is stored in the double's bits),
so every mjData carries its own run and several can step at once. On
``mujoco.rollout``'s threads, where an mjData serves one sample after
another, the batched sweep (:mod:`invpend.batch`) passes the address as the
rollout's control (``mjSTATE_USERDATA``), which rollout writes before every
step; a run's first step zeroes ``ctrl`` and ``qfrc_applied``, which the
previous sample on that mjData left behind (a no-op on a fresh mjData).
The callback reaches ``d->qpos``, ``qvel``, ``act``, ``ctrl``,
``qfrc_applied`` and ``userdata`` through their byte
offsets in ``struct mjData_`` (``include/mujoco/mjdata.h`` of MuJoCo 4.0),
written below as constants and checked against the live arrays of every
run's mjData before the callback is used: a MuJoCo whose layout differs is
refused (:class:`Unavailable`), and the run falls back to the Python path.

How a stop is signalled. The callback cannot raise: on a stop it writes a
code and the sample index into the header and ignores the rest of the
``mj_step`` call. The stepping loop reads them between chunks of
``mj_step(m, d, nstep)`` (at most :data:`invpend.sim.POLL_SECONDS` of simulated time,
which is also what keeps Ctrl-C prompt) and turns the code into the Python
path's stop text.

A kernel per configuration. The functions below are written once for every
configuration, reading it from the header (``H[H_CTRL]``, ``H[H_NE]``, ...).
A run's configuration — the :data:`SHAPE` slots: which controller and
estimator, their sizes, where their numbers sit, the sensors ideal or not —
gets a kernel of its own, made from that source with those reads replaced by
their values and the branches they decide dropped
(:mod:`invpend.specialise`; only integer bookkeeping is folded, the
arithmetic is as written). Its loops then have fixed counts and it has no
dispatch on kinds: inside ``mj_step`` it costs about 20 ns a step where the
generic kernel cost 75–100 ns. The test suite's runs take ten
configurations; a sweep, one.

Compiling a configuration's kernel and caching it on disk is
:mod:`invpend.kernels`' job.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["KINDS", "SHAPE", "TEMPLATE", "LinearProgram", "Run", "Unavailable", "prepare", "programs"]

KINDS = ("constant", "feedback", "integral", "derivative", "observer")
"""What a :class:`LinearProgram` can describe: three controllers, two estimators."""

_EMPTY = np.zeros(0)


def _frozen(a) -> np.ndarray:
    out = np.array(a, dtype=float)  # a copy, C-contiguous
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class LinearProgram:
    """A runtime piece's per-sample arithmetic as small, read-only numbers (from its ``program()``).

    ``kind`` says which fields matter:

    - ``"constant"`` (open loop): ``u = c`` [V].
    - ``"feedback"`` (state feedback): ``u = c + k0·r − K·x̂`` [V]; K [V per
      state unit] acts on the first ``len(K)`` entries of x̂, r [m].
    - ``"integral"`` (integral tracking): ``u = c − K·(x̂ − x0) + ki·ξ`` with
      ``ξ ← ξ + dt·(r − C·x̂)`` unless, with ``limit`` set, ``|u| > limit``
      and ``ki·(r − C·x̂)·u ≥ 0`` (conditional integration); ``c`` is u0 [V],
      ``ki`` [V/(m·s)], ``dt`` [s], ``limit`` [V] (None: no anti-windup).
    - ``"derivative"`` (filtered derivative, ramp-invariant): ``n`` estimate entries, velocities
      ``((1 − b0)·y − s)/tau``, ``s ← a·(s + b0·y) + b1·y`` with ``(a, b0, b1)`` of
      :func:`invpend.estimators.ramp_coefficients` (tau, dt) [s]; ``decay = a = e^(−dt/tau)``.
    - ``"observer"`` (current-form observer / Kalman filter, in deviations from
      ``x0``, ``u0``): first ``x̂ = x̄ + L·(y − y0 − C·x̄)`` with
      ``x̄ = initial − x0``, then ``x̂ = M·[x̂; u_prev − u0; y − y0]``, ``M``
      ``n × (n + 3)``, ``y0 = C·x0``; the estimate returned is ``x̂ + x0``.

    ``ξ``, ``w`` and ``x̂`` are state, not program: a run starts them afresh.
    """

    kind: str
    c: float = 0.0
    k0: float = 0.0
    K: np.ndarray = field(default_factory=lambda: _EMPTY)
    ki: float = 0.0
    C: np.ndarray = field(default_factory=lambda: _EMPTY)
    x0: np.ndarray = field(default_factory=lambda: _EMPTY)
    dt: float = 0.0
    limit: float | None = None
    tau: float = 0.0
    decay: float = 0.0
    n: int = 0
    M: np.ndarray = field(default_factory=lambda: _EMPTY)
    L: np.ndarray = field(default_factory=lambda: _EMPTY)
    u0: float = 0.0
    y0: np.ndarray = field(default_factory=lambda: _EMPTY)
    initial: np.ndarray = field(default_factory=lambda: _EMPTY)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"LinearProgram kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("K", "C", "x0", "M", "L", "y0", "initial"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))


class Unavailable(Exception):
    """The compiled path cannot run this loop; the message says why (the loop then runs in Python).

    ``surprising`` is True when it should have been available (numba missing,
    a compile failure, an unknown mjData layout), so that the loop warns.
    """

    def __init__(self, reason: str, *, surprising: bool = False):
        super().__init__(reason)
        self.surprising = surprising


# ---------------------------------------------------------------------------------------------------
# The layout of struct mjData_ in include/mujoco/mjdata.h (MuJoCo 4.0): byte offsets of the pointers
# the callback follows. They come after the info header (sizes, stack/arena pointers, solver
# statistics of mjNISLAND·mjNSOLVER = 4000 mjSolverStat, warnings, timers, variable sizes, flags,
# time, energy) and the buffer and arena pointers. Checked against the live arrays by _check_layout.
OFF_QPOS, OFF_QVEL, OFF_ACT = 160688, 160696, 160704
OFF_CTRL, OFF_QFRC_APPLIED = 160744, 160752
OFF_USERDATA = 160808
_FIELDS = {"qpos": OFF_QPOS, "qvel": OFF_QVEL, "act": OFF_ACT, "ctrl": OFF_CTRL,
           "qfrc_applied": OFF_QFRC_APPLIED, "userdata": OFF_USERDATA}

# Header slots (int64). Addresses of the run's arrays:
A_LOG, A_EST, A_NOISE, A_REF, A_UAPP, A_RING, A_PUSH, A_PAR, A_WORK = range(9)
# Written by the callback, read between chunks:
H_STEP, H_K, H_STOP, H_STOP_K, H_PUSH_I, H_FIRST = range(9, 15)
# Fixed for the run:
(H_SUB, H_DELAY, H_SAMPLES, H_NPUSH, H_NLOG, H_NE, H_XQ, H_TQ, H_XD, H_TD, H_ACT, H_DRIVE, H_IDEAL,
 H_CTRL, H_EST, H_FUSED, H_OFFSET, H_AW, H_MK, H_PC, H_PE, H_NQ, H_NV, H_NA, H_NU, H_NPAR, H_NWORK,
 H_WX, H_WD, H_WZ, H_WT) = range(15, 46)
H_SIZE = 46

# Codes: controller and estimator kinds, stops.
C_CONSTANT, C_FEEDBACK, C_FUSED, C_INTEGRAL = range(4)
E_FULL, E_DERIVATIVE, E_OBSERVER = range(3)
STOP_NONE, STOP_NAN_STATE, STOP_NAN_COMMAND, STOP_END, STOP_FALL = range(5)

# Parameter slots (float64): the sensors (offset, low, high, quantum per channel), then the loop's.
P_LIMIT, P_XSTOP, P_FALL = 8, 9, 10
P_FIXED = 11
# Work slots (float64): u_prev, ξ, the derivative filter's w, the observer's first innovation and C·x̄,
# then x̂, the observer's x̂ − x0 (and K·(x̂ − x0)), z and a scratch vector.
W_UPREV, W_XI, W_W0, W_W1, W_E = 0, 1, 2, 3, 4
W_CX = 6
W_FIXED = 8


# ---------------------------------------------------------------------------------------------------
# The kernel's template: plain Python functions, never called here. invpend.kernels specialises their text
# to a configuration and jits that; names starting with _nb_ are numba intrinsics it binds.

_nb_field = _nb_peek = _nb_f64 = _nb_i64 = _nb_carray = _kernel = None  # bound in each kernel module


def _read(value, noise, P, base):
    """One sensor channel: offset and noise, clip, quantise (round half to even, as Python's round)."""
    v = value + P[base] + noise
    if v < P[base + 1]:
        v = P[base + 1]
    elif v > P[base + 2]:
        v = P[base + 2]
    q = P[base + 3]
    if q != 0.0:
        v = np.rint(v / q) * q
    return v


def _dot(P, start, x, count):
    """``P[start:start+count]·x[:count]`` summed left to right, as :func:`invpend.inorder.dot` (0.0 for none)."""
    if count == 0:
        return 0.0
    s = P[start] * x[0]
    for i in range(1, count):
        s = s + P[start + i] * x[i]
    return s


def _gemv(P, start, rows, cols, x, y):
    """``y[:rows] = A·x[:cols]``, A row-major at ``P[start:]``, each row as :func:`_dot`."""
    for i in range(rows):
        y[i] = _dot(P, start + i * cols, x, cols)


def _observe(H, P, W, y0, y1, u_prev, xh):
    """The linear observer's estimate into xh (and, fused, K·(x̂ − x0) into W[wd + n])."""
    n, rows, pe = H[H_NE], H[H_NE] + H[H_FUSED], H[H_PE]
    u0, y00, y01 = P[pe], P[pe + 1], P[pe + 2]
    pm = pe + 3
    pl = pm + rows * (n + 3)
    pc = pl + 2 * n
    pb = pc + 2 * n
    px = pb + n
    pk = px + n
    wd, wz, wt = H[H_WD], H[H_WZ], H[H_WT]
    dev = W[wd:wd + rows]
    if H[H_FIRST]:  # x̂ − x0 = x̄ + L·(y − y0 − C·x̄)
        H[H_FIRST] = 0
        bar = P[pb:pb + n]
        cx = W[W_CX:W_CX + 2]
        _gemv(P, pc, 2, n, bar, cx)
        W[W_E] = (y0 - y00) - cx[0]
        W[W_E + 1] = (y1 - y01) - cx[1]
        tmp = W[wt:wt + n]
        _gemv(P, pl, n, 2, W[W_E:W_E + 2], tmp)
        for i in range(n):
            dev[i] = bar[i] + tmp[i]
        if H[H_FUSED]:
            dev[n] = _dot(P, pk, dev, n)
    else:  # x̂ − x0 = M·[x̂ − x0; u_prev − u0; y − y0]
        for i in range(n):
            W[wz + i] = dev[i]
        W[wz + n] = u_prev - u0
        W[wz + n + 1] = y0 - y00
        W[wz + n + 2] = y1 - y01
        _gemv(P, pm, rows, n + 3, W[wz:wz + n + 3], dev)
    for i in range(n):
        xh[i] = W[wd + i] + P[px + i] if H[H_OFFSET] else W[wd + i]


def _estimate(H, P, W, act, x, th, xd, td, y0, y1, xh):
    """The estimate x̂ into xh: the true state, the filtered derivative or the observer."""
    kind = H[H_EST]
    if kind == E_FULL:
        xh[0], xh[1], xh[2], xh[3] = x, th, xd, td
        if H[H_ACT] >= 0:
            xh[4] = act[H[H_ACT]]
    elif kind == E_DERIVATIVE:  # DirtyDerivative.step, ramp-invariant: s = a·w[k−1] + b1·y[k−1] in W
        pe = H[H_PE]
        tau, a, b0, b1 = P[pe], P[pe + 1], P[pe + 2], P[pe + 3]
        if H[H_FIRST]:
            H[H_FIRST] = 0
            W[W_W0], W[W_W1] = (1 - b0) * y0, (1 - b0) * y1
        xh[0], xh[1] = y0, y1
        xh[2] = ((1 - b0) * y0 - W[W_W0]) / tau
        xh[3] = ((1 - b0) * y1 - W[W_W1]) / tau
        W[W_W0] = a * (W[W_W0] + b0 * y0) + b1 * y0
        W[W_W1] = a * (W[W_W1] + b0 * y1) + b1 * y1
    else:
        _observe(H, P, W, y0, y1, W[W_UPREV], xh)


def _control(H, P, W, xh, r):
    """The command u [V] before the clamp."""
    kind, pc = H[H_CTRL], H[H_PC]
    if kind == C_CONSTANT:
        return P[pc]
    if kind == C_FEEDBACK:
        return P[pc] + P[pc + 1] * r - _dot(P, pc + 2, xh, H[H_NE])
    if kind == C_FUSED:
        return P[pc] + P[pc + 1] * r - W[H[H_WD] + H[H_NE]]
    m = H[H_MK]
    u0, ki, dt, limit = P[pc], P[pc + 1], P[pc + 2], P[pc + 3]
    pk, px, pcr = pc + 4, pc + 4 + m, pc + 4 + 2 * m
    dx = W[H[H_WT]:H[H_WT] + m]
    for i in range(m):
        dx[i] = xh[i] - P[px + i]
    u = u0 - _dot(P, pk, dx, m) + ki * W[W_XI]
    error = r - _dot(P, pcr, xh, m)
    if not H[H_AW] or abs(u) <= limit or ki * error * u < 0:
        W[W_XI] += dt * error
    return u


def _stop(H, code, k):
    H[H_STOP] = code
    H[H_STOP_K] = k
    return False


def _sample(H, P, W, qpos, qvel, act, ctrl, log, est, noise, ref):
    """One control sample (ClosedLoop.sample); False when the run stops here."""
    k = H[H_K]
    H[H_K] = k + 1
    x, th, xd, td = qpos[H[H_XQ]], qpos[H[H_TQ]], qvel[H[H_XD]], qvel[H[H_TD]]
    if x + th + xd + td != x + th + xd + td:  # NaN
        return _stop(H, STOP_NAN_STATE, k)
    if H[H_IDEAL]:
        y0, y1 = x, th
    else:
        y0, y1 = _read(x, noise[k, 0], P, 0), _read(th, noise[k, 1], P, 4)
    ne, wx = H[H_NE], H[H_WX]
    xh = W[wx:wx + ne]
    _estimate(H, P, W, act, x, th, xd, td, y0, y1, xh)
    u = _control(H, P, W, xh, ref[k])
    for i in range(ne):
        est[k, i] = xh[i]
    log[k, 0], log[k, 1], log[k, 2], log[k, 3] = x, th, xd, td
    j = 4
    if H[H_ACT] >= 0:
        log[k, 4] = act[H[H_ACT]]
        j = 5
    log[k, j], log[k, j + 1], log[k, j + 2] = y0, y1, u
    if not math.isfinite(u):  # NaN or ±inf, as the Python path
        return _stop(H, STOP_NAN_COMMAND, k)
    limit = P[P_LIMIT]
    W[W_UPREV] = limit if u > limit else (-limit if u < -limit else u)  # noqa: FURB136  (as ClosedLoop.sample)
    if H[H_DELAY] == 0:
        ctrl[H[H_DRIVE]] = W[W_UPREV]
    if x >= P[P_XSTOP] or x <= -P[P_XSTOP]:
        return _stop(H, STOP_END, k)
    fall = P[P_FALL]
    if (th > fall or th < -fall) and abs((th + np.pi) % (2 * np.pi) - np.pi) > fall:
        return _stop(H, STOP_FALL, k)
    return True


def _physics_step(H, P, W, qpos, qvel, act, ctrl, qfrc, log, est, noise, ref, uapp, ring, push):
    """One physics step (ClosedLoop.physics_step): disturbances, a sample every sub steps, the delay line."""
    if H[H_STOP] != STOP_NONE:
        return
    step = H[H_STEP]
    if step == 0:  # a run's first step starts from no command and no push, also on a reused mjData (rollout)
        for j in range(H[H_NU]):
            ctrl[j] = 0.0
        for j in range(H[H_NV]):
            qfrc[j] = 0.0
    i = H[H_PUSH_I]
    while i < H[H_NPUSH] and push[i, 0] <= step:
        if push[i, 0] == step:
            qfrc[H[H_XD]] += push[i, 1]
            qfrc[H[H_TD]] += push[i, 2]
        i += 1
    H[H_PUSH_I] = i
    sub = H[H_SUB]
    on = sub == 1 or step % sub == 0  # (an integer division costs more than the rest of a step's bookkeeping)
    if on and not _sample(H, P, W, qpos, qvel, act, ctrl, log, est, noise, ref):
        return
    delay = H[H_DELAY]
    if delay > 0:
        slot = step % delay
        ctrl[H[H_DRIVE]] = ring[slot]
        if on:
            uapp[step // sub] = ring[slot]
        ring[slot] = W[W_UPREV]
    H[H_STEP] = step + 1


def _callback(m, d):
    """``mjcb_control``: find the run through ``d->userdata[0]`` and do one physics step of it."""
    ud = _nb_field(d, OFF_USERDATA)
    if ud == 0:
        return
    hdr = _nb_peek(ud)
    if hdr == 0:
        return
    H = _nb_carray(_nb_i64(hdr), (H_SIZE,))
    samples = H[H_SAMPLES]
    _kernel(H, _nb_carray(_nb_f64(H[A_PAR]), (H[H_NPAR],)), _nb_carray(_nb_f64(H[A_WORK]), (H[H_NWORK],)),
            _nb_carray(_nb_f64(_nb_field(d, OFF_QPOS)), (H[H_NQ],)),
            _nb_carray(_nb_f64(_nb_field(d, OFF_QVEL)), (H[H_NV],)),
            _nb_carray(_nb_f64(_nb_field(d, OFF_ACT)), (H[H_NA],)),
            _nb_carray(_nb_f64(_nb_field(d, OFF_CTRL)), (H[H_NU],)),
            _nb_carray(_nb_f64(_nb_field(d, OFF_QFRC_APPLIED)), (H[H_NV],)),
            _nb_carray(_nb_f64(H[A_LOG]), (samples, H[H_NLOG])),
            _nb_carray(_nb_f64(H[A_EST]), (samples, H[H_NE])),
            _nb_carray(_nb_f64(H[A_NOISE]), (samples, 2)),
            _nb_carray(_nb_f64(H[A_REF]), (samples,)),
            _nb_carray(_nb_f64(H[A_UAPP]), (samples,)),
            _nb_carray(_nb_f64(H[A_RING]), (max(H[H_DELAY], 1),)),
            _nb_carray(_nb_f64(H[A_PUSH]), (max(H[H_NPUSH], 1), 3)))


TEMPLATE = (_read, _dot, _gemv, _observe, _estimate, _control, _stop, _sample, _physics_step, _callback)
"""The kernel as written: the functions every configuration's kernel is specialised from (the last, the callback)."""

SHAPE = tuple(slot for slot in range(H_SUB, H_SIZE) if slot not in (H_SUB, H_DELAY, H_SAMPLES, H_NPUSH))
"""The header slots a kernel is specialised to: what its controller and estimator are, their sizes and
where their numbers sit. The slots left out (sub-steps, delay, samples, pushes) are read at run time."""

# ---------------------------------------------------------------------------------------------------
# One run: its arrays, packed from the programs and the loop's settings.

_VERIFIED: set[str] = set()  # fields found where _FIELDS says: the layout is the library's, checked once each


def _check_layout(data) -> None:
    """Refuse an mjData whose pointers are not at the byte offsets above (mjdata.h of MuJoCo 4.0)."""
    import mujoco

    if data.qpos.dtype != np.float64:
        raise Unavailable("MuJoCo's mjtNum is not a double", surprising=True)
    if data.userdata.size < 1:
        raise Unavailable("the model has no userdata slot for the run's header (nuserdata = 0)")
    for name, offset in _FIELDS.items():
        if name in _VERIFIED:
            continue
        array = getattr(data, name)
        if array.size:
            if ctypes.c_int64.from_address(data._address + offset).value == array.ctypes.data:
                _VERIFIED.add(name)
                continue
            raise Unavailable(f"mjData.{name} is not at byte {offset}, where MuJoCo 4.0's mjdata.h puts it "
                              f"(this is MuJoCo {mujoco.__version__}): the compiled loop does not know "
                              "this layout", surprising=True)


def _program(piece, what: str, kinds: tuple[str, ...]) -> LinearProgram:
    """``piece.program()``, unless it has none, or a subclass overrides ``step`` but inherits ``program``."""
    prog = piece.program()
    if prog is None or prog.kind not in kinds:
        raise Unavailable(f"the {what} ({type(piece).__name__}) is not a linear piece with a program")
    for cls in type(piece).__mro__:
        if "program" in cls.__dict__:
            break
        if "step" in cls.__dict__:  # its own step, someone else's program: the program may not say what it does
            raise Unavailable(f"the {what} ({type(piece).__name__}) overrides step() but not program()")
    return prog


def programs(controller, estimator) -> tuple[LinearProgram, LinearProgram | None]:
    """The controller's and the estimator's programs, or :class:`Unavailable` naming the piece without one."""
    ctrl = _program(controller, "controller", ("constant", "feedback", "integral"))
    return ctrl, None if estimator is None else _program(estimator, "estimator", ("derivative", "observer"))


def _estimator_block(est: LinearProgram | None, folded: tuple | None, n: int):
    """(kind code, estimate length, fused, parameters) of the estimator; ``folded``: a state feedback folded into
    an observer (:func:`invpend.estimators.fold_feedback`'s result)."""
    if est is None:
        return E_FULL, n, False, []
    if est.kind == "derivative":
        if est.n < 4:
            raise Unavailable(f"a filtered derivative of {est.n} entries cannot carry the four states")
        from invpend.estimators import ramp_coefficients  # the Python path's own coefficients

        a, b0, b1 = ramp_coefficients(est.tau, est.dt)
        return E_DERIVATIVE, est.n, False, [est.tau, a, b0, b1]
    m = est.M.shape[0]
    K, rows = (np.zeros(m), est.M) if folded is None else folded[2:]
    block = [est.u0, est.y0[0], est.y0[1], *rows.ravel(), *est.L.ravel(), *est.C.ravel(),
             *(est.initial - est.x0), *est.x0, *K]
    return E_OBSERVER, m, folded is not None, block


def _controller_block(ctrl: LinearProgram, folded: tuple | None, ne: int):
    """(kind code, gain length, anti-windup flag, parameters) of the controller; ``folded`` as for the estimator."""
    if ctrl.kind == "constant":
        return C_CONSTANT, 0, False, [ctrl.c]
    m = ctrl.K.size
    if folded is not None:  # the feedback is the observer's last row
        c_dev, k0, _, _ = folded
        return C_FUSED, m, False, [c_dev, k0]
    if m > ne:
        raise Unavailable(f"the controller's gain has {m} entries, the estimate {ne}")
    if ctrl.kind == "feedback":
        return C_FEEDBACK, m, False, [ctrl.c, ctrl.k0, *ctrl.K, *np.zeros(ne - m)]
    if ctrl.C.size != m or ctrl.x0.size != m:
        raise Unavailable("the integral controller's output row and operating point do not match its gain")
    aw = ctrl.limit is not None
    return C_INTEGRAL, m, aw, [ctrl.c, ctrl.ki, ctrl.dt, ctrl.limit if aw else 0.0, *ctrl.K, *ctrl.x0, *ctrl.C]


def _sensor_block(readout) -> list[float]:
    out = []
    for ch in readout.channels:
        out += [ch.offset, -math.inf if ch.low is None else ch.low, math.inf if ch.high is None else ch.high,
                ch.quantum]
    return out


class Run:
    """One closed-loop run on the compiled callback: the arrays it reads and writes, and its header.

    Built from a :class:`invpend.sim.ClosedLoop` (its settings, state map,
    readout, reference and trace buffers, which the callback fills in place)
    and the pieces' programs. :meth:`attach` puts the header's address in
    ``data.userdata[0]``; :meth:`pull` reads the counters and the stop back.

    Raises:
        Unavailable: the loop cannot run compiled (the message says why).
    """

    def __init__(self, loop, ctrl: LinearProgram, est: LinearProgram | None):
        _check_layout(loop.data)
        s, smap, model = loop.settings, loop.smap, loop.model
        folded = None
        if ctrl.kind == "feedback" and est is not None and est.kind == "observer":
            # the Python path's own fold, for the same numbers
            from invpend.estimators import fold_feedback

            folded = fold_feedback(est.M, est.x0, (ctrl.c, ctrl.k0, ctrl.K))
        e_code, ne, fused, e_block = _estimator_block(est, folded, smap.size)
        c_code, m, aw, c_block = _controller_block(ctrl, folded, ne)
        fixed = _sensor_block(loop.readout) + [s.limit, loop._x_stop, loop._fall]
        self.params = np.array(fixed + c_block + e_block, float)
        self.work = np.zeros(W_FIXED + 4 * ne + 5)
        self.estimate = np.empty((s.samples, ne))  # as the loop's log: rows past the samples taken unset
        self.ring = np.zeros(max(s.delay_steps, 1))
        pushes = [(step, f, t) for step, items in sorted(loop.pushes.items()) for f, t in items]
        self.push = np.array(pushes, float).reshape(-1, 3) if pushes else np.zeros((1, 3))
        self.noise = loop.readout.noise
        self._keep = (loop.log, loop.ref, loop.u_app)  # the loop's own buffers, filled in place
        for a in self._keep:
            assert a.flags.c_contiguous and a.dtype == np.float64
        H = self.header = np.zeros(H_SIZE, np.int64)
        for slot, a in ((A_LOG, loop.log), (A_EST, self.estimate), (A_NOISE, self.noise), (A_REF, loop.ref),
                        (A_UAPP, loop.u_app), (A_RING, self.ring), (A_PUSH, self.push), (A_PAR, self.params),
                        (A_WORK, self.work)):
            H[slot] = a.ctypes.data
        act = -1 if smap.current_act is None else smap.current_act
        values = {H_FIRST: 1, H_SUB: s.sub, H_DELAY: s.delay_steps, H_SAMPLES: s.samples, H_NPUSH: len(pushes),
                  H_NLOG: loop.log.shape[1], H_NE: ne, H_XQ: smap.x_qpos, H_TQ: smap.theta_qpos, H_XD: smap.x_dof,
                  H_TD: smap.theta_dof, H_ACT: act, H_DRIVE: smap.drive, H_IDEAL: loop.readout.ideal,
                  H_CTRL: c_code, H_EST: e_code, H_FUSED: fused, H_OFFSET: est is not None and bool(np.any(est.x0)),
                  H_AW: aw, H_MK: m, H_PC: len(fixed), H_PE: len(fixed) + len(c_block), H_NQ: model.nq,
                  H_NV: model.nv, H_NA: model.na, H_NU: model.nu, H_NPAR: self.params.size,
                  H_NWORK: self.work.size, H_WX: W_FIXED, H_WD: W_FIXED + ne, H_WZ: W_FIXED + 2 * ne + 1,
                  H_WT: W_FIXED + 3 * ne + 4}
        for slot, value in values.items():
            H[slot] = int(value)
        self.shape = tuple(int(H[slot]) for slot in SHAPE)  # which kernel runs it
        self._data = loop.data

    def attach(self) -> None:
        """Point ``data.userdata[0]`` at this run's header (the callback finds the run there)."""
        self._data.userdata.view(np.int64)[0] = self.header.ctypes.data

    def detach(self) -> None:
        """Clear ``data.userdata[0]``: the callback then does nothing for this mjData."""
        self._data.userdata.view(np.int64)[0] = 0

    def pull(self) -> tuple[int, int, float, int, int]:
        """``(next sample, physics step, u_prev [V], stop code, stop sample)`` as the callback left them."""
        H = self.header
        return int(H[H_K]), int(H[H_STEP]), float(self.work[W_UPREV]), int(H[H_STOP]), int(H[H_STOP_K])


def prepare(loop) -> Run:
    """The compiled run of ``loop`` (its configuration's kernel compiled or loaded), or :class:`Unavailable`."""
    ctrl, est = programs(loop.controller, loop.estimator)
    run = Run(loop, ctrl, est)
    from invpend import kernels  # the machine code: made or loaded only now

    run.callback = kernels.pointer(run.shape)
    return run
