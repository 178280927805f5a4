"""The master's step loop in C: ``libgearte_rigloop.so`` (``gearte_native/host/rig_loop.c``), through ctypes.

`cosim.master.Master` plans a topology once (:class:`StepPlan`: per component, in stepping order, the
runs of inputs it sets from the record array, its Real and Integer output blocks) and hands the plan,
the FMUs' own ``fmi2SetReal`` / ``fmi2DoStep`` / ``fmi2GetReal`` / ``fmi2GetInteger`` entry points and
instance handles, and the record arrays to :class:`CLoop`, which runs a chunk of steps in one call.
The C loop makes the same FMI calls with the same arguments in the same order as the master's
Python loop, so the same FMUs give the same record arrays, bit for bit (the FMUs do the arithmetic;
``tests/test_rig_loop.py``).

Which loop runs (:func:`resolve_loop`): the ``loop=`` argument of `cosim.master.Master`, else the
environment variable ``GEARTE_RIG_LOOP`` (:data:`LOOP_ENV`), ``c`` (the default) or ``python``. When
the C library cannot be loaded (another platform than linux x86_64, a missing or foreign binary) the
Python loop runs, with one warning per process saying why.

The call releases the GIL (``ctypes.CDLL``): other Python threads run while native FMUs step; a
pythonfmu FMU takes the GIL itself in each call, and the FMUs' logger callbacks take it too.
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: environment variable choosing the master's step loop: "c" (default) or "python"
LOOP_ENV = "GEARTE_RIG_LOOP"
#: the loops `cosim.master.Master` can run
LOOPS = ("c", "python")
#: file name of the C loop's library in ``gearte_native/binaries/linux64``
LIBRARY_NAME = "libgearte_rigloop.so"
#: the layout version of ``rl_component`` this module speaks (``gearte_rig_loop_abi()``)
ABI = 1
#: steps per C call: a chunk of one simulated second at 1e-4 s, so Ctrl-C is seen between chunks
CHUNK_STEPS = 10_000

_SIZE_P = ctypes.POINTER(ctypes.c_long)
_UINT_P = ctypes.POINTER(ctypes.c_uint)


class RlComponent(ctypes.Structure):
    """``rl_component`` of rig_loop.c (the same fields in the same order)."""

    _fields_ = [("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
                ("get_integer", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("n_runs", ctypes.c_long), ("run_row", _SIZE_P), ("run_col", _SIZE_P), ("run_len", _SIZE_P),
                ("run_vr", _UINT_P),
                ("n_out", ctypes.c_long), ("out_col", ctypes.c_long), ("out_vr", _UINT_P),
                ("n_iout", ctypes.c_long), ("iout_col", ctypes.c_long), ("iout_vr", _UINT_P)]


@dataclass(frozen=True)
class ComponentPlan:
    """One component's part of a step: its input runs, its output blocks (columns and value references).

    ``runs``: tuples ``(row, first column, value references)``, row 0 = the step's start row k,
    1 = its end row k + 1 (a source stepped earlier in the same step, Gauss-Seidel); ``out_vrs`` go to
    the Real record's columns ``out_col ...``, ``iout_vrs`` to the Integer record's ``iout_col ...``."""

    name: str
    runs: tuple[tuple[int, int, tuple[int, ...]], ...]
    out_col: int
    out_vrs: tuple[int, ...]
    iout_col: int
    iout_vrs: tuple[int, ...]


@dataclass(frozen=True)
class StepPlan:
    """The components of one communication step, in stepping order."""

    components: tuple[ComponentPlan, ...]


_lib_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_lib_reason: str | None = None
_warned = False


def library_path() -> Path | None:
    """Where ``libgearte_rigloop.so`` is (None when the gearte_native package is absent)."""
    try:
        import gearte_native
    except ImportError:
        return None
    return Path(gearte_native.__file__).resolve().parent / "binaries" / "linux64" / LIBRARY_NAME


def load_library() -> tuple[ctypes.CDLL | None, str]:
    """(the loaded C loop, "") or (None, why it cannot be used). Loaded once per process."""
    global _lib, _lib_reason
    with _lib_lock:
        if _lib is not None or _lib_reason is not None:
            return _lib, _lib_reason or ""
        reason = ""
        path = library_path()
        if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
            reason = f"it is built for linux x86_64 only, this is {sys.platform} {platform.machine()}"
        elif path is None:
            reason = "the gearte_native package is not installed"
        elif not path.is_file():
            reason = f"{path} is missing"
        else:
            try:
                lib = ctypes.CDLL(str(path))
                lib.gearte_rig_loop_abi.restype = ctypes.c_long
                abi = lib.gearte_rig_loop_abi()
                if abi != ABI:
                    raise OSError(f"its ABI is {abi}, this module needs {ABI}")
                lib.gearte_rig_loop.restype = ctypes.c_long
                lib.gearte_rig_loop.argtypes = [ctypes.POINTER(RlComponent), ctypes.c_long, ctypes.c_void_p,
                                                ctypes.c_long, ctypes.c_void_p, ctypes.c_long, ctypes.c_long,
                                                ctypes.c_long, ctypes.c_double, ctypes.c_double,
                                                ctypes.POINTER(ctypes.c_long), ctypes.POINTER(ctypes.c_int)]
                _lib = lib
            except (OSError, AttributeError) as exc:
                reason = f"{path} cannot be loaded ({exc})"
        _lib_reason = reason or None
        return _lib, reason


def resolve_loop(loop: str | None = None) -> str:
    """The loop to run: ``loop`` if given, else ``$GEARTE_RIG_LOOP``, else "c"; "c" becomes "python"
    (with one warning per process naming the reason) when the C library cannot be used.

    Raises ValueError for a value other than "c" or "python" (naming where it came from)."""
    global _warned
    if loop is None:
        raw = os.environ.get(LOOP_ENV, "").strip()
        where = f"{LOOP_ENV}={raw!r}"
        loop = raw.lower() or "c"
    else:
        where = f"loop={loop!r}"
    if loop not in LOOPS:
        raise ValueError(f"{where}: the master's step loop must be one of {', '.join(LOOPS)}")
    if loop == "python":
        return "python"
    lib, reason = load_library()
    if lib is None:
        if not _warned:
            _warned = True
            warnings.warn(f"the C rig loop ({LIBRARY_NAME}) is not used: {reason}; the Python master loop "
                          f"runs (slower; {LOOP_ENV}=python selects it without this warning)",
                          RuntimeWarning, stacklevel=3)
        return "python"
    return "c"


class CLoop:
    """A plan bound to FMU entry points, instance handles and record arrays, run in C.

    ``functions``: per component (the plan's order), ``(instance handle, fmi2SetReal, fmi2GetReal,
    fmi2GetInteger, fmi2DoStep)`` as integer addresses. ``rec`` (float64) and ``irec`` (int32): the
    C-contiguous record arrays, row k = the outputs at t_k, kept alive by this object."""

    def __init__(self, plan: StepPlan, functions, rec: np.ndarray, irec: np.ndarray) -> None:
        lib, reason = load_library()
        if lib is None:
            raise RuntimeError(f"the C rig loop is not available: {reason}")
        for name, arr, dtype in (("rec", rec, np.float64), ("irec", irec, np.int32)):
            if arr.dtype != dtype or arr.ndim != 2 or not arr.flags.c_contiguous:
                raise ValueError(f"{name} must be a C-contiguous 2-D {np.dtype(dtype).name} array")
        if len(functions) != len(plan.components):
            raise ValueError(f"functions: {len(plan.components)} components planned, {len(functions)} given")
        self._lib = lib
        self.rec, self.irec = rec, irec
        self._keep: list[object] = []
        comps = (RlComponent * len(plan.components))()
        for c, p, (handle, set_real, get_real, get_integer, do_step) in zip(comps, plan.components, functions):
            if not all((handle, set_real, get_real, do_step)) or (p.iout_vrs and not get_integer):
                raise ValueError(f"{p.name}: an FMI function or the instance handle is NULL")
            c.component, c.set_real, c.get_real, c.get_integer, c.do_step = (
                handle, set_real, get_real, get_integer, do_step)
            c.n_runs = len(p.runs)
            c.run_row = self._longs([r[0] for r in p.runs])
            c.run_col = self._longs([r[1] for r in p.runs])
            c.run_len = self._longs([len(r[2]) for r in p.runs])
            c.run_vr = self._uints([vr for r in p.runs for vr in r[2]])
            for r in p.runs:
                if r[0] not in (0, 1) or r[1] < 0 or r[1] + len(r[2]) > rec.shape[1]:
                    raise ValueError(f"{p.name}: input run {r} outside the record's {rec.shape[1]} columns")
            c.n_out, c.out_col, c.out_vr = len(p.out_vrs), p.out_col, self._uints(p.out_vrs)
            c.n_iout, c.iout_col, c.iout_vr = len(p.iout_vrs), p.iout_col, self._uints(p.iout_vrs)
            if p.out_vrs and p.out_col + len(p.out_vrs) > rec.shape[1]:
                raise ValueError(f"{p.name}: output block outside the record's {rec.shape[1]} columns")
            if p.iout_vrs and p.iout_col + len(p.iout_vrs) > irec.shape[1]:
                raise ValueError(f"{p.name}: Integer block outside the record's {irec.shape[1]} columns")
        self._comps = comps
        self._fail_comp = ctypes.c_long(-1)
        self._fail_status = ctypes.c_int(0)

    def _longs(self, values):
        arr = (ctypes.c_long * max(len(values), 1))(*values)
        self._keep.append(arr)
        return ctypes.cast(arr, _SIZE_P)

    def _uints(self, values):
        arr = (ctypes.c_uint * max(len(values), 1))(*values)
        self._keep.append(arr)
        return ctypes.cast(arr, _UINT_P)

    def run(self, k0: int, k1: int, t0: float, h: float) -> tuple[int, int, int]:
        """Steps k0 .. k1 - 1 (rows k0 + 1 .. k1 filled), in chunks of :data:`CHUNK_STEPS`.

        Returns ``(k, component index, status)`` as the Python loop does: ``(k1, -1, 0)`` when every
        step went through, else the step k in which that component's calls OR-ed above fmi2Warning."""
        if not (0 <= k0 <= k1 <= self.rec.shape[0] - 1 and k1 <= self.irec.shape[0] - 1):
            raise ValueError(f"steps {k0} .. {k1} do not fit a record of {self.rec.shape[0]} rows")
        rec_ptr, irec_ptr = self.rec.ctypes.data, self.irec.ctypes.data
        k = k0
        while k < k1:
            end = min(k + CHUNK_STEPS, k1)
            reached = self._lib.gearte_rig_loop(self._comps, len(self._comps), rec_ptr, self.rec.shape[1],
                                                irec_ptr, self.irec.shape[1], k, end, t0, h,
                                                ctypes.byref(self._fail_comp), ctypes.byref(self._fail_status))
            if reached < 0:   # pragma: no cover - the checks above make this impossible
                raise RuntimeError("gearte_rig_loop refused its arguments")
            if self._fail_comp.value >= 0:
                return int(reached), int(self._fail_comp.value), int(self._fail_status.value)
            k = end
        return k1, -1, 0
