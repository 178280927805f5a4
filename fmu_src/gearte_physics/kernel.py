"""The compiled step kernel of :class:`~gearte_physics.dynamics.GearPairSimulator` (ctypes, C99).

This module owns the loading of ``_kernel/libgearte_step.so`` (built from ``_kernel/step_kernel.c``,
``_kernel/step_kernel.h``, the exact exponential ``_kernel/expm.c``, ``_kernel/expm.h``, the exact step's table
core ``_kernel/exact_step.c``, ``_kernel/eigen.c``, the equilibrium's ``_kernel/linsolve.c`` and the tip-corner
gap's interpolant ``_kernel/corner_gap.c`` (with their headers; all shared with the native GearPair, so both
builds make the same tables, corner and gap tables and start states to the bit) by ``_kernel/build.sh``; the linux x86_64 binary ships with the package, so no user needs a compiler),
the refusal of a binary that does not match its source, and the flat arrays the kernel reads: one
:class:`ModelKernel` per :class:`~gearte_physics.mesh_model.MeshModel` (segments, node grids, slot
stiffnesses, error coefficients, corner tables, tip relief), one table descriptor per
:class:`~gearte_physics.exact_step.Tables` (:func:`bind_tables`: pointers to its transition matrices),
and the layout of the per-simulator scalar array ``S`` (the ``S_*`` indices, as ``GK_S_*`` in the C).

The kernel runs ``GearPairSimulator.step`` and ``output_values``: the fast path, and the careful path
(``stepping.Stepper._substep_events``: segment crossings, contact events) in either direction of
rotation, over a broken tooth's gap segments too, with the exact exponentials the careful path takes
where a Taylor series is not accurate (``taylor_ok`` false, a remainder with ``|r| omega_max > 1``); it
hands a substep back to Python only where the tables carry stiff modes (``CAREFUL``); tables not yet built are
built by Python on request and the substep retried (``TABLES``). The Python code stays the definition (same
operations in the same order, ``-ffp-contract=off``) and the tests compare the two paths
(``tests/test_kernel.py``). ``GEARTE_KERNEL=fast`` keeps the careful path in Python.
:class:`KernelDriver` is the simulator's side of it (buffers, the step through the kernel).

:data:`LIB` is None (the simulator runs the Python path) when

- ``GEARTE_KERNEL=0`` is set in the environment,
- the binary is missing or fails to load (another platform),
- the binary is stale: its embedded SHA-256 (``gk_source_sha256()``) differs from :func:`source_sha256`
  of the shipped sources :data:`STAMPED_SOURCES` (a warning, once), or its struct
  layout differs from this module's.

:data:`STATUS` says which, in words (``benchmarks/fmu_step.py`` prints it).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import warnings
from collections import OrderedDict
from pathlib import Path

import numpy as np

from .errors import StateError
from .exact_step import BUILD_LOCK
from .mesh_model import BACK

__all__ = ["LIB", "STATUS", "ModelKernel", "KernelDriver", "bind_tables", "source_sha256", "binary_sha256",
           "enabled", "careful_enabled", "TableCore", "rows_times", "solve", "corner_gap_series"]

_DIR = Path(__file__).resolve().parent / "_kernel"
SOURCE_PATH = _DIR / "step_kernel.c"
HEADER_PATH = _DIR / "step_kernel.h"
EXPM_HEADER_PATH = _DIR / "expm.h"
EXPM_SOURCE_PATH = _DIR / "expm.c"
#: the sources the binary's stamp covers, in hashing order (build.sh's SOURCES): the step, the exact
#: exponential, the exact step's table core (exact_step.Tables' arrays: system_matrices.h, exact_step.h/.c,
#: eigen.h/.c), the static equilibrium's linear algebra (linsolve.h/.c) and the tip-corner gap's Chebyshev
#: interpolant (corner_gap.h/.c: contact.CornerTable and GapTable), all shared with gearte_native
STAMPED_SOURCES = (HEADER_PATH, SOURCE_PATH, EXPM_HEADER_PATH, EXPM_SOURCE_PATH) + tuple(
    _DIR / f for f in ("system_matrices.h", "exact_step.h", "exact_step.c", "eigen.h", "eigen.c", "linsolve.h",
                       "linsolve.c", "corner_gap.h", "corner_gap.c"))
LIBRARY_PATH = _DIR / "libgearte_step.so"

# the scalar array S (GK_S_* in step_kernel.h)
S_G, S_BASE, S_CONFIG, S_CLOCK, S_LAG_TAU, S_RING, S_FAST_CONTACT, S_EXC_ON = range(8)
S_EXC = 8            # 15 values: slot j (e, e', e'') at S_EXC + 3 j, back flank at S_EXC + 12
S_EXC_PRES = 23      # 4 flags
S_LV, S_K, S_MAX_ANGLE, S_CHANGED, S_USE_CAREFUL = 27, 28, 29, 30, 31
S_NEED_CFG, S_NEED_G = 32, 33
S_TAU_IN, S_TAU_LOAD, S_H, S_K0, S_LV_IN, S_MODE = range(34, 40)
S_SIZE = 40
# gk_step return codes (GK_* in step_kernel.h)
DONE, CAREFUL, PYTHON, NONFINITE, OMEGA, RETRY, PYREST, TABLES, SWITCH, BADSTATE = range(10)
#: why gk_step / gk_outputs returned BADSTATE (the code in S[S_K]; BAD_* in step_kernel.h)
BAD_STATE_REASONS = {1: "segment index not an integer in [0, n_seg)",
                     2: "contact configuration not one of 0..15 or 16 (back flank)",
                     3: "state vector not finite",
                     4: "theta_p out of the model range",
                     5: "segment base out of the model range",
                     6: "scalars (clock, lag, ring, excitation, step size) not finite or out of range",
                     7: "resume point of the step (mode, level, substep) out of range"}

_I = ctypes.c_int64
_D = ctypes.c_double
_P = ctypes.c_void_p


class _Model(ctypes.Structure):
    _fields_ = ([(f, _I) for f in ("n n_seg z1 n_err has_sources extended has_runout has_gap flex_in flex_out "
                                   "a_in va_in a_out va_out has_obs corner_n n_relief").split()]
                + [(f, _D) for f in ("beta backlash mu Rb1 Rb2 P D two_pi runout_p runout_g runout_ph_p "
                                     "runout_ph_g mp mg kp cp kg cg corner_span corner_dx corner_inv_dx "
                                     "omega_limit theta_limit").split()]
                + [("relief", _P)]
                + [(f, _P) for f in ("seg_n seg_a seg_start seg_end seg_slots seg_has_k seg_corner seg_gap "
                                     "nominal node_off node_phi slot_k err_coef corner c_obs c_bear").split()]
                + [("gap_n", _I)] + [(f, _D) for f in "gap_P gap_D gap_W gap_dx gap_inv_dx".split()]
                + [("gap", _P), ("scale", _P)])


class _Tables(ctypes.Structure):
    _fields_ = [("n_nodes", _I), ("direction", _I), ("has_stiff", _I), ("taylor_ok", _I), ("nt", _I), ("nb", _I),
                ("h", _D), ("quantum", _D), ("omega_max", _D),
                ("phi", _P * 7), ("dphi", _P * 5), ("t_stack", _P), ("built", _P), ("r_end", _P), ("r_start", _P),
                ("A", _P), ("K", _P), ("Kf", _P),
                ("seg_start", _P), ("seg_invdx", _P), ("seg_end", _P), ("seg_mmax", _P), ("seg_off", _P)]


class Sim(ctypes.Structure):
    """The one argument of gk_step / gk_outputs: a simulator's model, table registry and buffers."""
    _fields_ = [("M", _P), ("reg", _P), ("z", _P), ("S", _P), ("out", _P)]


def source_sha256() -> str | None:
    """SHA-256 (hex) of the shipped kernel sources: the bytes of :data:`STAMPED_SOURCES` in order,
    ``step_kernel.h``, ``step_kernel.c``, ``expm.h``, ``expm.c``, then the table core's and the
    equilibrium's sources (None if one is missing)."""
    h = hashlib.sha256()
    try:
        for path in STAMPED_SOURCES:
            h.update(path.read_bytes())
    except OSError:
        return None
    return h.hexdigest()


def binary_sha256(lib) -> str:
    """The source SHA-256 a loaded kernel binary was built from (its stamp)."""
    return lib.gk_source_sha256().decode()


#: the values of ``GEARTE_KERNEL`` and what they mean (unset or empty = "1")
KERNEL_SWITCH = {"1": "kernel", "on": "kernel", "true": "kernel", "yes": "kernel",
                 "0": "python", "off": "python", "false": "python", "no": "python",
                 "fast": "kernel fast path only"}
_warned_switch: set = set()


def _switch() -> str:
    """The meaning of ``GEARTE_KERNEL`` (:data:`KERNEL_SWITCH`); an unknown value warns once, names
    the allowed ones and keeps the default (an environment variable must never stop an FMU)."""
    raw = os.environ.get("GEARTE_KERNEL", "").strip()
    value = raw.lower() or "1"
    if value not in KERNEL_SWITCH:
        if raw not in _warned_switch:
            _warned_switch.add(raw)
            warnings.warn(f"gearte_physics: GEARTE_KERNEL={raw!r} is not one of "
                          f"{', '.join(KERNEL_SWITCH)} (or unset); using the kernel", RuntimeWarning, stacklevel=3)
        value = "1"
    return KERNEL_SWITCH[value]


def enabled() -> bool:
    """False when the environment disables the kernel (``GEARTE_KERNEL=0``, ``off``, ``false``, ``no``)."""
    return _switch() != "python"


def careful_enabled() -> bool:
    """False with ``GEARTE_KERNEL=fast``: the kernel hands every careful substep back to Python."""
    return _switch() == "kernel"


def _load():
    if not enabled():
        return None, f"disabled (GEARTE_KERNEL={os.environ.get('GEARTE_KERNEL', '').strip()}): Python path"
    if not LIBRARY_PATH.is_file():
        return None, f"no kernel binary ({LIBRARY_PATH.name} missing): Python path"
    try:
        lib = ctypes.CDLL(str(LIBRARY_PATH))
        lib.gk_source_sha256.restype = ctypes.c_char_p
        lib.gk_source_sha256.argtypes = []
        lib.gk_abi.restype = _I
        lib.gk_abi.argtypes = []
    except (OSError, AttributeError) as e:
        return None, f"kernel binary failed to load ({e}): Python path"
    src = source_sha256()
    stamp = binary_sha256(lib)
    if src is None or stamp != src:
        warnings.warn(f"gearte_physics: {LIBRARY_PATH.name} is stale (built from source sha256 {stamp[:12]}, "
                      f"the kernel sources ({', '.join(p.name for p in STAMPED_SOURCES)}) have "
                      f"{(src or 'none')[:12]}); using the Python path. Rebuild with "
                      f"bash {_DIR / 'build.sh'}", RuntimeWarning, stacklevel=3)
        return None, "stale kernel binary (source hash differs): Python path"
    if lib.gk_abi() != ctypes.sizeof(_Model) * 1000000 + ctypes.sizeof(_Tables) * 1000 + ctypes.sizeof(Sim):
        return None, "kernel binary has another struct layout: Python path"
    lib.gk_step.restype = _I
    lib.gk_step.argtypes = [_P]
    lib.gk_outputs.restype = _I
    lib.gk_outputs.argtypes = [_P]
    # the entries a C caller initialises a simulator with (step_kernel.h; tests/test_kernel.py checks
    # them against the Python they follow)
    lib.gk_excitation_state.restype = None
    lib.gk_excitation_state.argtypes = [_P, _I, _I, _I, _D, _D, _D, _D, _D, _P]
    for name in ("gk_refresh_excitation", "gk_switch_config"):
        getattr(lib, name).restype = _I
        getattr(lib, name).argtypes = [_P, _I]
    lib.gk_first_negative_margin.restype = _I
    lib.gk_first_negative_margin.argtypes = [_P, _D]
    lib.gk_config_after.restype = _I
    lib.gk_config_after.argtypes = [_I, _I]
    # the exact step's table core (exact_step.h: exact_step.Tables' arrays) and the equilibrium's
    # linear algebra (linsolve.h)
    lib.ge_tables_init.restype = ctypes.c_int
    lib.ge_tables_init.argtypes = [_P, ctypes.c_int, _P, _P, _P, _P, ctypes.c_size_t, ctypes.c_int, _D, ctypes.c_int,
                                   _P, _P, ctypes.c_char_p, ctypes.c_size_t]
    lib.ge_tables_block.restype = None
    lib.ge_tables_block.argtypes = [_P, _P, _P, _P, _P, _P, ctypes.c_int, ctypes.c_size_t, ctypes.c_size_t, _P, _P,
                                    _P, _P, _P, _P]
    lib.ge_rows_times.restype = None
    lib.ge_rows_times.argtypes = [_P, _P, ctypes.c_int, ctypes.c_int, _P, _P]
    lib.ge_solve.restype = ctypes.c_int
    lib.ge_solve.argtypes = [_P, _P, ctypes.c_int]
    # the tip-corner gap's Chebyshev interpolant (corner_gap.h)
    lib.ge_corner_gap_series.restype = ctypes.c_int
    lib.ge_corner_gap_series.argtypes = [_P, ctypes.c_int, ctypes.c_int, _D, _P]
    return lib, f"compiled kernel {LIBRARY_PATH.name} (source sha256 {stamp[:12]})"


LIB, STATUS = _load()


def _arr(x, dtype):
    return np.ascontiguousarray(np.asarray(x, dtype=dtype))


class GmMatrices(ctypes.Structure):
    """system_matrices.h: the system matrices' parts the table core reads (A0, AK, Af, Afp, Afg, scale)."""
    _fields_ = [(f, _P) for f in "A0 AK Af Afp Afg C_bearing C_obs seat_rows m_row md_row w_row scale".split()] \
        + [("beta_s", _D)]


class GeTablesInfo(ctypes.Structure):
    """exact_step.h's GeTablesInfo: what Tables.__init__ decides for one configuration and direction."""
    _fields_ = [("n", ctypes.c_int), ("N", ctypes.c_size_t), ("h", _D), ("tq", _D), ("omega_max", _D),
                ("taylor_ok", ctypes.c_int), ("nt", ctypes.c_int), ("same", ctypes.c_int), ("stiff", ctypes.c_int),
                ("state_scale", _P)]


class TableCore:
    """The C table core (exact_step.c: ge_tables_init, ge_tables_block) for one :class:`Tables`: the sample's
    spectral radius, the state scaling, the Taylor decisions and free flight's single exponential at
    construction, then each block's system matrices, boundary and per-node Taylor stacks and transition
    levels into the Tables' own arrays. ``K, Kf, Kfp, Kfg``: the nodes' forward coefficients (``direction``
    < 0 reverses friction, as Tables does). :meth:`make` gives None (the numpy definition then builds the
    tables) without the kernel's library, or where the C refuses (a non-finite coefficient, an eigenvalue
    iteration that did not converge)."""

    def __init__(self, lib, mm, h, K, Kf, Kfp, Kfg, direction, free_config):
        self._lib = lib
        self._keep = keep = [_arr(getattr(mm, f), np.float64) for f in ("A0", "AK", "Af", "Afp", "Afg", "scale")]
        self.mats = GmMatrices(*[a.ctypes.data for a in keep[:5]], None, None, None, None, None, None,
                               keep[5].ctypes.data, float(mm.beta))
        self.coef = [_arr(c, np.float64) for c in (K, Kf, Kfp, Kfg)]
        self.direction = int(direction)
        n = self.n = mm.n
        self.state_scale = np.zeros(n)
        self.info = GeTablesInfo(state_scale=self.state_scale.ctypes.data)
        msg = ctypes.create_string_buffer(400)
        work = np.empty(4 * n * n + 3 * n)
        self.rc = lib.ge_tables_init(ctypes.byref(self.mats), n, *(c.ctypes.data for c in self.coef), len(self.coef[0]),
                                     self.direction, float(h), int(bool(free_config)), ctypes.byref(self.info),
                                     work.ctypes.data, msg, len(msg))
        self.message = msg.value.decode()

    @classmethod
    def make(cls, mm, h, K, Kf, Kfp, Kfg, direction, free_config):
        if LIB is None:
            return None
        core = cls(LIB, mm, h, K, Kf, Kfp, Kfg, direction, free_config)
        return core if core.rc >= 0 else None

    def block(self, a, b, A, R_start, R_end, T_stack, Phi):
        """Tables._ensure's arrays of the block of nodes [a, b) (ge_tables_block): A (N n n), R_start and R_end
        (nb n x n), T_stack (N nt n n, or None), Phi[1:] (N n n each): C-contiguous float64."""
        n = self.n
        ptrs = (_P * len(Phi))(None, *[P.ctypes.data for P in Phi[1:]])
        work = np.empty(6 * (b - a) * n * n + 3 * n * n)
        self._lib.ge_tables_block(ctypes.byref(self.mats), ctypes.byref(self.info), *(c.ctypes.data for c in self.coef),
                                  self.direction, a, b, A.ctypes.data, R_start.ctypes.data, R_end.ctypes.data,
                                  None if T_stack is None else T_stack.ctypes.data, ptrs, work.ctypes.data)


def rows_times(a: np.ndarray, rows, x: np.ndarray) -> np.ndarray:
    """``a[rows] @ x`` (``rows`` None: every row): through linsolve.c (sums in index order, as the native
    build) when the kernel's library is loaded, else numpy."""
    a = _arr(a, np.float64)
    x = _arr(x, np.float64)
    if LIB is None:
        return (a if rows is None else a[list(rows)]) @ x
    m = a.shape[0] if rows is None else len(rows)
    idx = None if rows is None else _arr(rows, np.intc)
    out = np.zeros(m)
    LIB.ge_rows_times(a.ctypes.data, None if idx is None else idx.ctypes.data, m, a.shape[1], x.ctypes.data,
                      out.ctypes.data)
    return out


def solve(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``M^-1 b`` for a small square M: linsolve.c's Gaussian elimination with partial pivoting (as the
    native build) when the kernel's library is loaded, else ``numpy.linalg.solve``; a singular M raises
    numpy.linalg.LinAlgError either way."""
    if LIB is None:
        return np.linalg.solve(M, b)
    Mc = np.array(M, dtype=np.float64, order="C")
    x = np.array(b, dtype=np.float64)
    if Mc.ndim != 2 or Mc.shape[0] != Mc.shape[1] or x.shape != (Mc.shape[0],):
        raise ValueError(f"solve needs a square matrix and a matching vector, got {Mc.shape} and {x.shape}")
    if LIB.ge_solve(Mc.ctypes.data, x.ctypes.data, x.size):
        raise np.linalg.LinAlgError("Singular matrix")
    return x


class MeshLine(ctypes.Structure):
    """corner_gap.h's ge_mesh_line: the scalars of a gear pair the tip-corner gap reads."""
    _fields_ = [(f, _D) for f in "rb1_m rb2_m centre_distance_m pressure_angle_rad loa_start_m loa_end_m".split()]


#: the largest degree corner_gap_series takes (GE_CHEB_MAX_DEG in corner_gap.h)
CHEB_MAX_DEG = 63


def corner_gap_series(pair, side: str, deg: int, width_rad: float):
    """The ``deg + 1`` Chebyshev coefficients of ``Chebyshev.interpolate(lambda d:
    geometry.corner_gap_m(pair, clip(d, 0, None), side), deg, domain=[0, width_rad])`` from corner_gap.c
    (libm's trigonometry, the sums over the nodes in index order: the native build's corner and gap
    tables to the bit), or None without the kernel's library (numpy's interpolation is then the
    definition: equal to rounding)."""
    if LIB is None:
        return None
    if not 1 <= int(deg) <= CHEB_MAX_DEG:
        raise ValueError(f"deg must be an integer in 1..{CHEB_MAX_DEG}, got {deg!r}")
    line = MeshLine(pair.pinion.base_radius_m, pair.gear.base_radius_m, pair.centre_distance_m,
                    pair.pressure_angle_rad, pair.loa_start_m, pair.loa_end_m)
    coef = np.zeros(int(deg) + 1)
    LIB.ge_corner_gap_series(ctypes.byref(line), {"leave": 0, "enter": 1}[side], int(deg), float(width_rad),
                             coef.ctypes.data)
    return coef


class ModelKernel:
    """The flat arrays of one MeshModel the kernel reads (built once per model, kept alive here)."""

    def __init__(self, mm, omega_limit, theta_limit):
        prm = mm.params
        keep = []

        def ptr(x, dtype=np.float64):
            a = _arr(x, dtype)
            keep.append(a)
            return a.ctypes.data

        n_seg = mm.n_seg
        sizes = [len(x) for x in mm.node_phi]
        node_off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        tot = int(node_off[-1])
        slot_k = np.zeros((4, tot))
        for g, sl in enumerate(mm.node_slot):
            for j, t in enumerate(sl):
                if t is not None:
                    slot_k[j, node_off[g]:node_off[g + 1]] = t[0]
        nominal = [(1 if hk[0] else 0) | (2 if (sl[1] and not cn and hk[1]) else 0)
                   for sl, cn, hk in zip(mm.seg_slots, mm.seg_corner, mm.seg_has_k)]
        m = _Model()
        m.n, m.n_seg, m.z1 = mm.n, n_seg, mm.z1
        m.n_err = mm._err_n if mm._err_coef is not None else 0
        m.has_sources, m.extended, m.has_runout = int(mm.has_sources), int(mm.extended), int(mm.has_runout)
        m.has_gap = int(mm.gap is not None)
        m.flex_in, m.flex_out = int(mm.flex_in), int(mm.flex_out)
        m.a_in, m.va_in = (mm.A_IN, mm.VA_IN) if mm.flex_in else (0, 0)
        m.a_out, m.va_out = (mm.A_OUT, mm.VA_OUT) if mm.flex_out else (0, 0)
        m.has_obs = int(bool(mm.n_obs))
        m.beta, m.backlash, m.mu = mm.beta, mm.backlash, mm.mu
        m.Rb1, m.Rb2, m.P, m.D, m.two_pi = mm.Rb1, mm.Rb2, mm.P, mm.D, 2.0 * np.pi
        if mm.has_runout:
            m.runout_p, m.runout_g = prm.runout_pinion_m, prm.runout_gear_m
            m.runout_ph_p, m.runout_ph_g = prm.runout_phase_pinion_rad, prm.runout_phase_gear_rad
        m.mp, m.mg, m.kp, m.cp, m.kg, m.cg = mm.mp, mm.mg, mm.kp_, mm.cp_, mm.kg_, mm.cg_
        m.omega_limit = omega_limit
        m.theta_limit = theta_limit
        m.seg_n = ptr([s[0] for s in mm.segments], np.int64)
        m.seg_a = ptr([s[1] for s in mm.segments])
        m.seg_start = ptr(mm.seg_start)
        m.seg_end = ptr(mm.seg_end)
        m.seg_slots = ptr([[int(bool(v)) for v in sl] for sl in mm.seg_slots], np.int64)
        m.seg_has_k = ptr([[int(bool(v)) for v in hk] for hk in mm.seg_has_k], np.int64)
        m.seg_corner = ptr([int(bool(c)) for c in mm.seg_corner], np.int64)
        m.seg_gap = ptr([int(v) for v in mm.seg_gap], np.int64)
        m.nominal = ptr(nominal, np.int64)
        m.node_off = ptr(node_off, np.int64)
        m.node_phi = ptr(np.concatenate(mm.node_phi))
        m.slot_k = ptr(slot_k)
        rel = mm._relief or ()
        m.n_relief = len(rel)
        m.relief = ptr(np.asarray(rel, dtype=float).reshape(-1) if rel else np.zeros(4))
        m.err_coef = ptr(np.asarray(mm._err_coef, dtype=float).reshape(-1) if mm._err_coef is not None
                         else np.zeros(8))
        if mm.corner is not None:
            c = mm.corner
            rows = [c.tab["leave"][i] for i in range(3)] + [c.tab["enter"][i] for i in range(3)]
            m.corner = ptr(rows)
            m.corner_n = len(rows[0]) - 1
            m.corner_span, m.corner_dx, m.corner_inv_dx = c.span, c.dx, c.inv_dx
        else:
            m.corner = ptr(np.zeros(6))
        if mm.gap is not None:     # contact.GapTable: branch 1 (leave), branch 2 (enter)
            gp = mm.gap
            rows = [gp.tab[1][i] for i in range(3)] + [gp.tab[2][i] for i in range(3)]
            m.gap = ptr(rows)
            m.gap_n = len(rows[0]) - 1
            m.gap_P, m.gap_D, m.gap_W, m.gap_dx, m.gap_inv_dx = gp.P, gp.D, gp.W, gp.dx, gp.inv_dx
        else:
            m.gap = ptr(np.zeros(6))
        m.c_obs = ptr(mm.C_obs[0] if mm.n_obs else np.zeros(mm.n))
        m.c_bear = ptr(mm.C_bearing)
        m.scale = ptr(mm.scale)
        self._keep = keep
        self.struct = m
        self.ptr = ctypes.addressof(m)


#: registries of (h, direction) a simulator keeps (their Tables in use, outside the table cache's bound):
#: the current step size and the one before (a communication step that is not a multiple of the
#: nominal step alternates between two); the native GearPair keeps as many (simulator.h GS_N_REGS)
KERNEL_REGISTRIES = 2


def bind_tables(tab) -> int:
    """The address of the kernel's descriptor of Tables ``tab`` (built once, kept on ``tab``)."""
    d = tab.kernel_desc
    if d is not None:
        return d[0]
    with BUILD_LOCK:               # two threads binding one Tables must share one descriptor
        return tab.kernel_desc[0] if tab.kernel_desc is not None else _bind_tables(tab)


def _bind_tables(tab) -> int:
    keep = []

    def ptr(x, dtype=np.float64):
        a = _arr(x, dtype)
        keep.append(a)
        return a.ctypes.data

    t = _Tables()
    t.n_nodes = tab.A.shape[0]
    t.direction = tab.direction
    # tables with stiff real modes (projected or not) leave their careful path to Python, which never
    # steps back over them (stepping._BACKWARD_X_MAX)
    t.has_stiff = int(tab.stiff_S is not None or tab.stiff_seen)
    t.h = tab.h
    t.quantum = tab.quantum
    t.omega_max = tab.omega_max
    t.taylor_ok = int(bool(tab.taylor_ok))
    t.nt = tab._nt
    t.nb = tab._nb
    for lv in range(1, 7):
        P = tab.Phi[lv]
        if not P.flags.c_contiguous:
            raise ValueError("transition tables must be C-contiguous for the kernel")
        t.phi[lv] = P.ctypes.data
    for lv in range(1, 5):
        D = tab.dPhi(lv)
        if not D.flags.c_contiguous:
            raise ValueError("transition tables must be C-contiguous for the kernel")
        t.dphi[lv] = D.ctypes.data
    if tab.T_stack is not None and tab.T_stack.flags.c_contiguous:
        t.t_stack = tab.T_stack.ctypes.data
    t.built = tab.built_flags.ctypes.data
    t.r_end = tab.R_end_addr.ctypes.data
    t.r_start = tab.R_start_addr.ctypes.data
    if not tab.A.flags.c_contiguous:
        raise ValueError("system matrices must be C-contiguous for the kernel")
    t.A = tab.A.ctypes.data
    t.K = ptr(tab.K)
    t.Kf = ptr(tab.Kf)
    info = tab.seginfo
    t.seg_start = ptr([s[0] for s in info])
    t.seg_invdx = ptr([s[1] for s in info])
    t.seg_mmax = ptr([s[2] for s in info], np.int64)
    t.seg_off = ptr([s[3] for s in info], np.int64)
    t.seg_end = ptr([s[4] for s in info])
    addr = ctypes.addressof(t)
    tab.kernel_desc = (addr, t, keep)
    return addr


class KernelDriver:
    """Mixin of GearPairSimulator: the kernel's buffers and the step through the kernel.

    While the kernel runs, the state ``self._z`` is one persistent array the kernel advances in place,
    and the scalars it changes (clock, lag, ring, segment, configuration, excitation polynomials)
    travel in the array ``self._kS`` (layout ``S_*``); ``_kdirty`` says that Python changed them since
    (``_kpush`` copies them in), ``_kpull`` takes back what the kernel's careful path changed.
    """

    def _init_kernel(self, use_kernel, n_outputs, omega_limit, theta_limit):
        """Set up the kernel's buffers (``self._kz`` None: the Python path); layout: class docstring."""
        self._kz = None
        self._kdirty = True
        self._exc_k = False         # the excitation polynomials are the kernel's (S), not _exc_v
        lib = LIB
        if use_kernel is False or self.track_energy or lib is None:
            if use_kernel and lib is None:
                raise RuntimeError(f"use_kernel=True but the step kernel is unavailable: {STATUS}")
            if use_kernel and self.track_energy:
                raise ValueError("use_kernel=True needs track_energy=False (energy tracking runs in Python)")
            return
        mm = self.model
        with BUILD_LOCK:           # one ModelKernel per model, whichever thread comes first
            mk = mm.__dict__.get("kernel")
            if mk is None:
                mk = mm.kernel = ModelKernel(mm, omega_limit, theta_limit)
        self._kmodel = mk           # keeps the arrays behind the address alive
        self._kmp = mk.ptr
        self._kz = np.zeros(mm.n)
        self._kzp = self._kz.ctypes.data
        self._kS = (ctypes.c_double * S_SIZE)()
        self._kSp = ctypes.addressof(self._kS)
        self._kout = np.zeros(n_outputs)
        self._ksim = Sim(self._kmp, 0, self._kzp, self._kSp, self._kout.ctypes.data)
        self._ksimp = ctypes.addressof(self._ksim)
        self._kstep = lib.gk_step
        self._koutputs = lib.gk_outputs
        self._kcareful = careful_enabled()
        # (h, direction) -> (per-configuration table descriptors, the Tables), least recently entered
        # first: the registries of the last KERNEL_REGISTRIES (h, direction) only, whose Tables are in
        # use; the Tables of older ones are the table cache's to keep or let go (its byte bound)
        self._kregs = OrderedDict()
        self._kreg_for = None       # the Tables the registry in _ksim was taken for

    def _kregister(self, tab):
        """Enter Tables ``tab`` in the kernel's registry of its (h, direction); its address. A new
        registry drops the least recently entered one beyond :data:`KERNEL_REGISTRIES` (never the one
        the kernel holds: its Tables stay alive until it is replaced)."""
        key = (tab.h, tab.direction)
        r = self._kregs.get(key)
        if r is None:
            r = self._kregs[key] = ((ctypes.c_void_p * 17)(), [None] * 17)
            if len(self._kregs) > KERNEL_REGISTRIES:
                held = self._ksim.reg
                for k, (a, _t) in self._kregs.items():
                    if k != key and ctypes.addressof(a) != held:
                        del self._kregs[k]
                        break
        else:
            self._kregs.move_to_end(key)
        arr, tabs = r
        ci = 16 if tab.config == BACK else tab.config
        if tabs[ci] is not tab:
            tabs[ci] = tab
            arr[ci] = bind_tables(tab)
        return ctypes.addressof(arr)

    def _kpull(self):
        """After the kernel ran the careful path: segment, configuration, tables back to Python."""
        S = self._kS
        self._g = int(S[S_G])
        self._base = S[S_BASE]
        cfg = self._config = int(S[S_CONFIG])
        self._fast_contact = bool(S[S_FAST_CONTACT])
        self._tab = self._kregs[(self._tab.h, self._tab.direction)][1][16 if cfg == BACK else cfg]

    @property
    def kernel_in_use(self) -> bool:
        """True if :meth:`step` and :meth:`output_values` run the compiled kernel's fast path."""
        return self._kz is not None

    @property
    def _exc(self):
        """Per-pair excitation polynomials ``(slot0, ..., slot3, back)`` of the contact functions
        (each ``(e, e', e'')`` or None; None without excitation sources), read from the kernel's
        scalars after a kernel step."""
        if self._exc_k:
            self._exc_k = False
            S = self._kS
            if not S[S_EXC_ON]:
                self._exc_v = None
            else:
                v = S[S_EXC:S_EXC_PRES + 4]
                self._exc_v = tuple(tuple(v[3 * j:3 * j + 3]) if v[15 + j] else None
                                    for j in range(4)) + (tuple(v[12:15]),)
        return self._exc_v

    @_exc.setter
    def _exc(self, value):
        self._exc_v = value
        self._exc_k = False
        self._kdirty = True

    def _kpush(self):
        """Hand the Python-side state to the kernel: z into its buffer, the scalars into S."""
        kz = self._kz
        z = self._z
        if z is not kz:
            kz[:] = z
            self._z = kz
        S = self._kS
        S[S_G] = self._g
        S[S_BASE] = self._base
        S[S_CONFIG] = self._config
        S[S_CLOCK] = self._clock
        S[S_LAG_TAU] = self._lag_tau
        S[S_RING] = self._ring
        S[S_FAST_CONTACT] = 1.0 if self._fast_contact else 0.0
        S[S_MAX_ANGLE] = self.max_substep_angle
        S[S_USE_CAREFUL] = 1.0 if self._kcareful else 0.0
        if not self._exc_k:
            exc = self._exc_v
            if exc is None:
                S[S_EXC_ON] = 0.0
            else:
                S[S_EXC_ON] = 1.0
                for j in range(4):
                    ex = exc[j]
                    o = S_EXC + 3 * j
                    S[S_EXC_PRES + j] = 0.0 if ex is None else 1.0
                    S[o:o + 3] = (0.0, 0.0, 0.0) if ex is None else ex
                S[S_EXC + 12:S_EXC + 15] = exc[4]
        self._kdirty = False

    def _kernel_step(self, tau_in_Nm, tau_load_Nm, h_s, tab):
        """:meth:`step` through the kernel: its fast path, and Python's careful path for each substep
        the kernel hands back (then the kernel again for the rest of the step)."""
        if self._kdirty:
            self._kpush()
        if tab is not self._kreg_for:
            self._ksim.reg = self._kregister(tab)
            self._kreg_for = tab
        S = self._kS
        S[34] = tau_in_Nm        # kernel.S_TAU_IN, S_TAU_LOAD, S_H, S_MODE
        S[35] = tau_load_Nm
        S[36] = h_s
        S[39] = 0.0
        self._kernel_after(self._kstep(self._ksimp), tau_in_Nm, tau_load_Nm, h_s, tab)

    def _kbad_state(self, where):
        """The kernel refused the state (BADSTATE): a StateError naming why."""
        why = BAD_STATE_REASONS.get(int(self._kS[S_K]), "unknown reason")
        self._kdirty = True
        raise StateError(f"the step kernel refused the simulator state at {where}: {why}")

    def _kernel_after(self, rc, tau_in_Nm, tau_load_Nm, h_s, tab):
        """The rest of a kernel step after its first call returned rc."""
        S = self._kS
        if rc == BADSTATE:
            self._kbad_state(f"t = {self._time:.6g} s")
        self._clock = S[3]
        self._lag_tau = S[4]
        self._ring = int(S[5])
        self._exc_k = True
        if S[30]:                # kernel.S_CHANGED: the kernel crossed a segment or changed contact
            self._kpull()
        if rc == 0:              # kernel.DONE
            self._time += h_s
            return
        if rc == PYTHON or rc == SWITCH:   # (no tables registered, a state over NMAX): the step in Python
            self._kdirty = True
            self._step_python(self._z, tau_in_Nm, tau_load_Nm, h_s, tab)
            return
        while rc == CAREFUL or rc == RETRY or rc == PYREST or rc == TABLES:
            k = int(S[S_K])
            lv = int(S[S_LV])
            mode = 1
            if rc == TABLES:
                # the kernel's careful path needs tables not built yet: build them, retry the substep
                # (so that the path a substep takes never depends on what was built before)
                tab = self._get_tables(self._tab.h, int(S[S_NEED_CFG]), self._tab.direction)
                tab.ensure(int(S[S_NEED_G]))
                mode = 2
            else:
                self._kdirty = True
            if mode == 1:
                tau = h_s / (1 << lv)
                z = self._z
                if rc == PYREST:   # (gk_step no longer returns it)
                    for k in range(k, 1 << lv):
                        z = self._substep(z, k, tau, lv)
                    self._finish_step(z, h_s)
                    return
                if rc == CAREFUL:
                    z = self._substep_events(z, tau, lv, self._tab)
                else:
                    z = self._substep(z, k, tau, lv, refresh=False)
                k += 1
                if k == 1 << lv:
                    self._finish_step(z, h_s)
                    return
                self._z = z
                self._kpush()
            tab = self._tab
            if tab is not self._kreg_for:
                self._ksim.reg = self._kregister(tab)
                self._kreg_for = tab
            S[S_K0] = k
            S[S_LV_IN] = lv
            S[S_MODE] = mode
            rc = self._kstep(self._ksimp)
            self._clock = S[3]
            self._lag_tau = S[4]
            self._ring = int(S[5])
            self._exc_k = True
            if S[30]:
                self._kpull()
        if rc == BADSTATE:
            self._kbad_state(f"t = {self._time:.6g} s (resumed step)")
        self._time += h_s
        if rc == NONFINITE or rc == OMEGA:
            self._check_finite(self._z)

