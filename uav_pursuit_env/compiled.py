"""Compiled kernels beside their NumPy references, and the one switch between them.

Every loop that a control period runs over the batch is a :class:`Kernel`: a numba body and the
NumPy reference it stands in for, defined side by side in the module of its concept (vehicle
integration in :mod:`.sim.dynamics`, the observation in :mod:`.sim.observations`, the filter
update in :mod:`.estimation.ekf`, ...). Both compute the same equations in the same order;
``tests/test_kernels.py`` holds every pair to equality (bit for bit, or within 1e-12 where a
compiled solve rounds differently from LAPACK).

The switch: ``UAV_PURSUIT_KERNELS=reference`` in the environment, or :func:`use` /
:func:`using` at run time, sends every kernel call to its reference -- useful to debug a
kernel and to check a change of the physics against plain NumPy. The default is ``compiled``.
numba is a dependency either way (this module imports it to build the bodies); on the reference
path nothing is compiled. The switch only chooses an implementation; random numbers come from a
kernel of their own (:func:`.sim.streams.draw`: integer Philox rounds, the same uniforms on both
paths) and reach the other kernels as arrays.

Conventions of the compiled bodies: float64 C-contiguous arrays only (one compiled signature each,
cached on disk, ``cache=True``); outputs are written into arrays the caller owns.

Threads: the kernels that dominate a large batch are built with ``min_rows`` -- one body compiled
twice, serially and with numba's ``parallel=True`` over contiguous blocks of rows (its last
argument ``chunks``, see :func:`block`), used from ``min_rows`` rows per thread on. Rows are
independent and each is computed by the same instructions in either build, so results are
bit-identical whatever the thread count. ``numba.set_num_threads(1)`` (or ``NUMBA_NUM_THREADS=1``)
turns threading off; ``NUMBA_THREADING_LAYER`` is respected. GNU OpenMP, numba's first choice on
Linux, spins its idle threads by default; where another process holds a core (a training run
beside the env, a second env process) the spinning threads take the time the working ones need,
and a threaded step took 2.3x the serial one. Importing this module therefore sets
``OMP_WAIT_POLICY=PASSIVE`` unless the environment already sets it (idle threads sleep; read by
OpenMP when numba first starts its threads; docs/throughput.md#threads has the measurements):
set ``OMP_WAIT_POLICY=ACTIVE`` before the import to keep the spinning. A forked child process (process pools,
``AsyncVectorEnv``) runs every kernel serially: GNU OpenMP, numba's usual layer on Linux, does not
survive a fork, and the parent's threads would oversubscribe the cores anyway. A call made while
another thread is inside a threaded kernel runs serially (numba's ``workqueue`` layer does not
allow concurrent launches).

numba's disk cache keys a kernel on its own source file only: after editing a helper
that a kernel of *another* module calls (e.g. :func:`.sim.state.wrap`), delete the
``__pycache__`` directories so that the callers recompile.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import threading
import types
from collections.abc import Callable, Iterator

import numba
from numba import njit
from numba.core import event

#: Idle OpenMP threads sleep instead of spinning, unless the environment says otherwise (module
#: docs); OpenMP reads it when numba first starts its threads, at a threaded kernel's first call.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

PATHS = ("compiled", "reference")
#: Options of every compiled body: cached compilation, NumPy's floating-point error model (0/0 is
#: NaN, as in the NumPy references, instead of Python's ZeroDivisionError).
OPTIONS = {"cache": True, "error_model": "numpy"}


def _initial_path() -> str:
    path = os.environ.get("UAV_PURSUIT_KERNELS", "compiled")
    if path not in PATHS:
        raise ValueError(f"UAV_PURSUIT_KERNELS must be one of {PATHS}, got {path!r}")
    return path


_path = _initial_path()


def use(path: str) -> None:
    """Send every kernel call to its ``"compiled"`` body or its NumPy ``"reference"``."""
    global _path
    if path not in PATHS:
        raise ValueError(f"path must be one of {PATHS}, got {path!r}")
    _path = path


def current() -> str:
    """The path kernel calls take now: ``"compiled"`` or ``"reference"``."""
    return _path


@contextlib.contextmanager
def using(path: str) -> Iterator[None]:
    """Within the block, kernel calls take ``path`` (see :func:`use`)."""
    before = current()
    use(path)
    try:
        yield
    finally:
        use(before)


COMPILE_NOTICE = ("uav-pursuit-env: compiling its numba kernels, once after an install or an upgrade "
                  "(later runs load them from numba's on-disk cache)")


class _CompileNotice(event.Listener):
    """Writes :data:`COMPILE_NOTICE` to stderr once per process, when numba first compiles a body of
    this package (a cache miss; loading a cached kernel raises no compile event), so that a first
    run says why it waits rather than appear to hang."""

    def __init__(self) -> None:
        self.told = False

    def on_start(self, e: event.Event) -> None:
        module = getattr(getattr(e.data["dispatcher"], "py_func", None), "__module__", "") or ""
        if not self.told and module.startswith(__package__ + "."):
            self.told = True
            print(COMPILE_NOTICE, file=sys.stderr, flush=True)

    def on_end(self, e: event.Event) -> None:
        pass


event.register("numba:compile", _CompileNotice())

#: Cleared in a forked child (see the module docstring), so that it never starts threads.
_threads_allowed = True
#: Held while a threaded kernel runs: a concurrent caller runs the serial build instead.
_launch_lock = threading.Lock()


def _serial_after_fork() -> None:
    global _threads_allowed, _launch_lock
    _threads_allowed = False
    _launch_lock = threading.Lock()


os.register_at_fork(after_in_child=_serial_after_fork)


class _Threaded:
    """The two builds of a row-blocked body: ``serial`` and ``threaded`` (numba ``parallel=True``).

    A call picks ``min(numba.get_num_threads(), rows // min_rows)`` blocks of the leading axis of
    its first argument, and the serial build with one block when that is below 2, in a forked
    child, or while another call is threading."""

    def __init__(self, body: Callable, min_rows: int) -> None:
        self.serial = njit(**OPTIONS)(body)
        # numba's on-disk cache tells functions apart by qualified name, not by compile flags: the
        # threaded build gets a name of its own, or it would load the serial one (or vice versa)
        twin = types.FunctionType(body.__code__, body.__globals__, body.__name__ + "_threaded", body.__defaults__,
                                  body.__closure__)
        twin.__qualname__ = body.__qualname__ + "_threaded"
        self.threaded = njit(parallel=True, **OPTIONS)(twin)
        self.min_rows = min_rows

    def __call__(self, *args):
        if args[0].shape[0] >= 2 * self.min_rows and _threads_allowed:
            chunks = min(numba.get_num_threads(), args[0].shape[0] // self.min_rows)
            if chunks > 1 and _launch_lock.acquire(blocking=False):
                try:
                    return self.threaded(*args, chunks)
                finally:
                    _launch_lock.release()
        return self.serial(*args, 1)


class Kernel:
    """A compiled body and its NumPy reference; a call goes to the one :func:`current` selects.

    ``compiled`` is the numba dispatcher (a row-blocked body takes ``chunks`` last, filled in
    here); ``reference`` has the body's signature without ``chunks``. Every kernel is listed in
    :data:`KERNELS`.
    """

    def __init__(self, body: Callable, reference: Callable, min_rows: int | None = None) -> None:
        functools.update_wrapper(self, body)
        self.compiled = njit(**OPTIONS)(body) if min_rows is None else _Threaded(body, min_rows)
        self.reference = reference
        KERNELS.append(self)

    @property
    def threaded(self) -> bool:
        """Whether the compiled body is row-blocked and threaded."""
        return isinstance(self.compiled, _Threaded)

    def __call__(self, *args):
        if _path == "compiled":
            return self.compiled(*args)
        return self.reference(*args)


#: Every kernel of the package, in import order.
KERNELS: list[Kernel] = []


def kernel(reference: Callable, *, min_rows: int | None = None) -> Callable[[Callable], Kernel]:
    """Decorator: the function as the compiled body of a :class:`Kernel` with ``reference``;
    ``min_rows`` makes it row-blocked and threaded (see the module docstring)."""
    return lambda body: Kernel(body, reference, min_rows)


def helper(function: Callable) -> Callable:
    """A helper of compiled bodies, compiled once and called. numba links its machine code into each
    caller, where LLVM may inline it as it sees fit; forcing numba to inline it (``inline="always"``)
    re-types it at every call site, which made a fresh install's first episode compile about a
    third longer with no faster step (docs/throughput.md, "First run")."""
    return njit(**OPTIONS)(function)


@helper
def block(chunk: int, chunks: int, rows: int) -> tuple[int, int]:
    """Rows ``[lo, hi)`` of block ``chunk`` of ``chunks`` contiguous, near-equal blocks."""
    return chunk * rows // chunks, (chunk + 1) * rows // chunks
