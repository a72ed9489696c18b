"""A configuration's compiled kernel: its source specialised from the template, numba's compile, the caches.

:mod:`invpend.compiled` writes the per-step kernel once (:data:`~invpend.compiled.TEMPLATE`),
reading the run's configuration from its header. :func:`kernel` makes the kernel
of one configuration (the :data:`~invpend.compiled.SHAPE` slots' values): the
template's text with those reads replaced by their values and the branches
they decide dropped (:func:`kernel_source`, :mod:`invpend.specialise`), jitted
by numba (``@njit`` functions inlined into one ``@cfunc``), kept for the
process; :func:`pointer` is it as the ctypes pointer that
``mujoco.set_mjcb_control`` takes.

Compilation and its cache. numba is imported, and a configuration's kernel
compiled, only when the first compiled run of that configuration starts
(``import invpend`` does not import numba). The kernel's source is written
to ``kernels/invpend_kernel_<hash>.py`` in numba's cache folder and its
machine code cached there (numba's ``cache=True``): ``$NUMBA_CACHE_DIR`` if
set, else ``~/.cache/invpend/numba`` (``$XDG_CACHE_HOME`` respected), which
works for an installed, read-only package too. A compile takes about 3 s, a
load from the cache about 10 ms. A cache that cannot be written or read
costs a compile, never the run: the kernel is then compiled without it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import inspect
import logging
import os
import sys
import time
import types
import warnings

from invpend import compiled
from invpend.compiled import SHAPE, TEMPLATE, Unavailable

__all__ = ["kernel", "kernel_source", "pointer", "preload", "require"]

_JITTED = tuple(fn.__name__ for fn in TEMPLATE[:-1])  # numba njit functions; the last is the cfunc
_SLOT_NAMES = {value: name for name, value in vars(compiled).items() if name.startswith("H_") and name != "H_SIZE"}
_KERNELS: dict[tuple, object] = {}  # shape -> its numba cfunc (kept alive: MuJoCo holds its address)
_log = logging.getLogger("invpend")


def _cache_base() -> str:
    return os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
                        "invpend")


def _own_cache_dir() -> str:
    return os.path.join(_cache_base(), "numba")


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, f".probe-{os.getpid()}")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError:
        return False
    return True


@functools.lru_cache(maxsize=None)
def _warn_once(message: str) -> None:
    warnings.warn(message, RuntimeWarning, stacklevel=4)


def _cache_dir() -> str | None:
    """Where numba caches the compiled kernels: $NUMBA_CACHE_DIR, else ~/.cache/invpend/numba if writable."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    path = _own_cache_dir()
    return path if _writable(path) else None  # else numba's own default locations


@functools.lru_cache(maxsize=1)
def _texts() -> tuple[str, str]:
    """The kernel template's source and the specialiser's, read once per process."""
    from invpend import specialise

    return "\n\n".join(inspect.getsource(fn) for fn in TEMPLATE), inspect.getsource(specialise)


def kernel_source(shape: tuple[int, ...]) -> str:
    """The kernel module's text for one configuration: the values of the :data:`SHAPE` slots, in order."""
    from invpend.specialise import specialise

    constants = {name: value for name, value in vars(compiled).items() if name.isupper() and type(value) is int}
    body = specialise(_texts()[0], {_SLOT_NAMES[slot]: value for slot, value in zip(SHAPE, shape, strict=True)},
                      constants)
    return (f'"""invpend\'s compiled loop kernel for the header values {tuple(shape)} (written by invpend.kernels)."""'
            "\n\nimport math\n\nimport numpy as np\n\n\n" + body + "\n")


def _kernel_module(shape: tuple[int, ...]) -> tuple[types.ModuleType, bool]:
    """The kernel's module, executed afresh, and whether it is a file (numba caches only those).

    The file is ``kernels/invpend_kernel_<hash>.py`` in numba's cache folder (:func:`_cache_dir`; else
    ``~/.cache/invpend``), the hash of the shape, the template's text and the specialiser's (so a later
    invpend writes its own), written once and never rewritten (numba's cache index keys on the file's time
    stamp); without a writable folder the text is executed from memory, with a warning.
    """
    template, folding = _texts()
    name = "invpend_kernel_" + hashlib.sha256(f"{shape}\n{template}\n{folding}".encode()).hexdigest()[:16]
    folder = os.path.join(_cache_dir() or _cache_base(), "kernels")
    path = os.path.join(folder, name + ".py")
    try:
        if not os.path.exists(path):
            os.makedirs(folder, exist_ok=True)
            scratch = f"{path}.{os.getpid()}.tmp"
            with open(scratch, "w", encoding="utf-8") as f:
                f.write(kernel_source(shape))
            try:  # whole or not at all, and the first one written stays (its time stamp keys numba's cache)
                os.link(scratch, path)
                os.remove(scratch)
            except FileExistsError:
                os.remove(scratch)
            except OSError:  # no hard links here
                os.replace(scratch, path)
    except OSError as exc:
        _warn_once(f"invpend: the compiled kernels cannot be cached ({exc}); each process compiles its own, about "
                   "3 s a configuration (set NUMBA_CACHE_DIR to a writable folder)")
        module = types.ModuleType(name)
        exec(compile(kernel_source(shape), f"<{name}>", "exec"), module.__dict__)  # noqa: S102  (our own text)
        return module, False
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cache finds a function's module by name
    spec.loader.exec_module(module)
    return module, True


@functools.lru_cache(maxsize=1)
def _intrinsics():
    """Pointer arithmetic as numba intrinsics (LLVM inttoptr and load)."""
    from llvmlite import ir
    from numba import types as nb
    from numba.extending import intrinsic

    i64 = ir.IntType(64)

    @intrinsic
    def field_(typingctx, base, offset):
        """The int64 at byte ``offset`` of the struct at pointer ``base``."""
        def codegen(context, builder, sig, args):
            addr = builder.add(builder.ptrtoint(args[0], i64), args[1])
            return builder.load(builder.inttoptr(addr, i64.as_pointer()))
        return nb.int64(base, offset), codegen

    @intrinsic
    def peek(typingctx, addr):
        """The int64 at address ``addr``."""
        def codegen(context, builder, sig, args):
            return builder.load(builder.inttoptr(args[0], i64.as_pointer()))
        return nb.int64(addr), codegen

    def pointer(kind):
        @intrinsic
        def cast(typingctx, addr):
            ptr = nb.CPointer(kind)

            def codegen(context, builder, sig, args):
                return builder.inttoptr(args[0], context.get_value_type(ptr))
            return ptr(addr), codegen
        return cast

    return field_, peek, pointer(nb.float64), pointer(nb.int64)


def _compile(shape: tuple[int, ...], cache: bool):
    """Load the kernel module, bind the intrinsics, jit its functions and compile its callback."""
    from numba import carray, cfunc, njit
    from numba import types as nb

    module, is_file = _kernel_module(shape)
    module._nb_field, module._nb_peek, module._nb_f64, module._nb_i64 = _intrinsics()
    module._nb_carray = carray
    jit = njit(cache=cache and is_file, inline="always", error_model="numpy")
    for name in _JITTED:
        setattr(module, name, jit(getattr(module, name)))
    module._kernel = module._physics_step
    return cfunc(nb.void(nb.voidptr, nb.voidptr), cache=cache and is_file)(module._callback)


def require():
    """numba, imported with invpend's cache folder; :class:`Unavailable` when it is not installed."""
    where = _cache_dir()
    if where is not None and "numba" not in sys.modules:
        os.environ.setdefault("NUMBA_CACHE_DIR", where)
    try:
        import numba
    except ImportError as exc:
        raise Unavailable(f"numba is not installed ({exc})", surprising=True) from None
    if not numba.config.CACHE_DIR and where is not None:  # numba was imported before us
        numba.config.CACHE_DIR = where
    return numba


def preload() -> None:
    """Import numba now, when many runs follow (a sweep, a campaign), so that they take the compiled path;
    without numba they take the Python path, with the loop's own warning."""
    try:
        require()
    except Unavailable:
        pass


def kernel(shape: tuple[int, ...]):
    """The compiled callback for one configuration (a numba cfunc; ``.ctypes`` is what
    ``mujoco.set_mjcb_control`` takes), compiled once per process, loaded from the disk cache when there.

    Raises :class:`Unavailable` when numba is missing or the compile fails.
    """
    shape = tuple(int(v) for v in shape)
    if shape in _KERNELS:
        return _KERNELS[shape]
    numba = require()
    started = time.perf_counter()
    try:
        _texts()
    except OSError as exc:  # no source to read (an installation without .py files)
        raise Unavailable(f"the kernel's source cannot be read ({type(exc).__name__}: {exc})", surprising=True) from exc
    try:
        _KERNELS[shape] = _compile(shape, cache=True)
    except Exception as first:  # noqa: BLE001  (a damaged or unwritable cache: start it afresh, or do without)
        own = numba.config.CACHE_DIR == _own_cache_dir()
        if own:  # our own folder, damaged: start it afresh
            import shutil

            shutil.rmtree(_own_cache_dir(), ignore_errors=True)
        for cache in (True, False) if own else (False,):
            try:
                _KERNELS[shape] = _compile(shape, cache=cache)
                break
            except Exception as exc:
                if not cache:
                    raise Unavailable(f"the callback did not compile: {type(exc).__name__}: {exc}",
                                      surprising=True) from exc
        if not own:
            warnings.warn(f"invpend: numba's cache is not usable ({type(first).__name__}: {first}); "
                          "compiled without it", RuntimeWarning, stacklevel=2)
    how = "loaded from the cache" if _KERNELS[shape].cache_hits else "compiled (once per machine)"
    _log.info("the closed loop's kernel for this configuration: %s in %.2f s", how, time.perf_counter() - started)
    return _KERNELS[shape]


_POINTERS: dict[tuple, object] = {}


def pointer(shape: tuple[int, ...]):
    """The shape's kernel as a ctypes function pointer for ``mujoco.set_mjcb_control``, callable from Python too.

    MuJoCo takes the pointer itself; Python code that wraps the installed
    callback (a test raising Ctrl-C at a chosen step, say) may call it with
    the MjModel and MjData, which go in as their addresses.
    """
    if shape not in _POINTERS:
        cf = kernel(shape)
        base = type(cf.ctypes)

        class Pointer(base):
            _argtypes_, _restype_, _flags_ = base._argtypes_, base._restype_, base._flags_

            def __call__(self, m, d):
                return base.__call__(self, getattr(m, "_address", m), getattr(d, "_address", d))

        _POINTERS[shape] = Pointer(cf.address)
    return _POINTERS[shape]
