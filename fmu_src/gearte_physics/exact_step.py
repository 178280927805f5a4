"""The exact stepper's tables: matrix exponentials of the angle-scheduled system, per contact
configuration and rotation direction, and the slow-manifold data of stiff modes.

This module owns :func:`expm_batch` and :class:`Tables`: for one base substep h, transition matrices
``expm(A tau)`` for ``tau = h/2, ..., h/64`` at every node of every segment (one batched exponential
at ``h/64``, then squaring), interpolated linearly in angle by the stepper
(:mod:`gearte_physics.stepping`); Taylor tables of each segment's boundary matrices for the
sub-quantum remainders next to a jump (only where ``quantum * |lambda|max`` keeps them accurate; else
the stepper takes exact exponentials); and, where the system has real modes far faster than the step
(overdamped bearings, e.g. Table 2's original 1.8e5 N s/m), the data that moves them to the slow
manifold for the acceleration outputs. A configuration's tables are built on first use (free flight
is one exponential: its matrix does not depend on the angle). Segments with identical node grids and
coefficients share one block of nodes (``Tables.canon``): the tables depend on the configuration and
the angle node, not on the tooth pair (errors enter as excitation states), so a healthy pair stores
one mesh period, not Z1.
"""

from __future__ import annotations

import gc
import hashlib
import math
import mmap
import os
import re
import sys
import threading
import weakref
from collections import OrderedDict

import numpy as np

from .errors import EnvironmentSettingError, StiffModesError
from .mesh_model import BACK, FREE, FULL, OM, VXG, VXP, VYG, VYP

#: held while anything shared between simulators is built or changed lazily (a model's tables cache,
#: a segment's transition tables, the kernel's descriptors): hosts step FMU instances in parallel
#: threads, and the kernel call releases the GIL. Reentrant (ensure calls itself for aliased blocks).
BUILD_LOCK = threading.RLock()

__all__ = ["expm_batch", "balance_pow2", "Tables", "N_LEVELS", "tables_key", "TableCache", "TABLE_CACHE", "set_table_cache_mb",
           "TABLE_CACHE_ENV", "TABLE_CACHE_DEFAULT_MB", "table_cache_bound_from_env", "configurations",
           "check_stiff_modes", "stiff_modes_error", "bearing_rates_per_s"]

N_LEVELS = 7                 # table durations h/2, ..., h/2**(N_LEVELS-1) (h/64)
_BOUNDARY_ORDER = 7          # Taylor order of the precomputed boundary remainders
T_STACK_MAX_BYTES = 8e6      # largest per-node Taylor stack kept per configuration (else on the fly)


def expm_batch(X: np.ndarray) -> np.ndarray:
    """Matrix exponential of a stack of small matrices (..., n, n) by scaling and squaring.

    Taylor series of order 14 after scaling the largest 1-norm below 0.25 (truncation < 1e-21),
    using only ``np.matmul``: unlike ``scipy.linalg.expm`` on a batch it never enters multithreaded
    BLAS, which on a loaded machine made table building ~80x slower.
    """
    X = np.asarray(X, dtype=float)
    nrm = float(np.max(np.sum(np.abs(X), axis=-2))) if X.size else 0.0
    sq = max(0, int(math.ceil(math.log2(nrm / 0.25)))) if nrm > 0.25 else 0
    Y = X / float(2 ** sq)
    eye = np.eye(X.shape[-1])
    E = eye + Y / 14.0
    T = np.empty_like(E)        # Horner and squaring in two buffers (the same operations in place)
    for k in range(13, 0, -1):
        np.matmul(Y, E, out=T)
        T /= float(k)
        T += eye
        E, T = T, E
    for _ in range(sq):
        np.matmul(E, E, out=T)
        E, T = T, E
    return E


#: environment variable: the byte bound (MB) of the process-wide table cache (:class:`TableCache`)
TABLE_CACHE_ENV = "GEARTE_TABLE_CACHE_MB"
_PLAIN_NUMBER = re.compile(r"\+?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
#: default bound (MB): with the rig's grade-7 housing model (13 MB per contact configuration, up to
#: 16 configurations met in a run) a batch worker stays near 450 MB whatever the number of specimens
TABLE_CACHE_DEFAULT_MB = 256.0
_LARGE_ARRAY_BYTES = 1 << 18     # arrays from this size get their own anonymous mapping (_table_array)


def _table_array(shape) -> np.ndarray:
    """An uninitialised float64 array; from 256 kB in an anonymous memory mapping of its own.

    Such a mapping is returned to the operating system when the array goes (``np.empty`` memory of
    that size may stay in the allocator's heap: glibc raises its mmap threshold after the first free,
    and a worker's RSS then grows with every model it has seen), and its pages are backed only once
    written (the blocks of nodes a run never meets cost nothing)."""
    n = int(np.prod(shape)) * 8
    if n < _LARGE_ARRAY_BYTES:
        return np.empty(shape)
    return np.frombuffer(mmap.mmap(-1, n), dtype=np.float64).reshape(shape)


def table_cache_bound_from_env() -> float:
    """The bound in bytes from ``$GEARTE_TABLE_CACHE_MB`` (a number >= 0, ``inf`` for none), else
    the default; a bad value is refused naming the variable."""
    raw = os.environ.get(TABLE_CACHE_ENV)
    if raw is None or raw.strip() == "":
        return TABLE_CACHE_DEFAULT_MB * 1e6
    text = raw.strip()
    # plain decimal numbers only (float() would also take "1_0", "0x..." is refused by it anyway)
    mb = float(text) if _PLAIN_NUMBER.fullmatch(text) or text.lower() in ("inf", "+inf", "infinity") \
        else math.nan
    if not mb >= 0:
        raise EnvironmentSettingError(TABLE_CACHE_ENV, f"environment variable {TABLE_CACHE_ENV} must be a "
                                      f"plain decimal number of MB >= 0 (or inf), got {raw!r}")
    return mb * 1e6


class TableCache:
    """The process's transition tables (:class:`Tables`), least recently used first, bounded in bytes.

    Keyed by ``(tables_key(model), h, configuration, direction)``: what the tables depend on, so
    models that differ only in what enters through the excitation states (specimen, mounting, grade
    > 0, backlash) share them. ``bound_bytes`` bounds the tables alive in the process (the resident
    estimate :meth:`Tables.resident_bytes`): beyond it the least recently used tables leave the cache.
    Tables a live simulator still uses (its current tables, the kernel's registry of the
    configurations it met) stay alive and are found again (a weak index) until the simulator goes;
    tables that left and are needed again are rebuilt, identically (each block's matrices are a
    function of the key alone), so a bound changes memory and time, never results. When the tables
    alive exceed the bound after the cache is emptied, one garbage collection per model frees
    simulators that only reference cycles still hold (an FMU instance and its variables).
    """

    def __init__(self, bound_bytes: float | None = None):
        self._lru: OrderedDict = OrderedDict()              # key -> Tables, most recently used last
        self._alive: weakref.WeakValueDictionary = weakref.WeakValueDictionary()   # every Tables alive
        self._bound = None if bound_bytes is None else float(bound_bytes)   # None: from the environment
        self.builds = 0            # Tables built (misses)
        self.evictions = 0         # Tables that left the cache for the bound
        self._collected_for = None  # model digest of the last garbage collection (one per model)
        self._calls = 0

    @property
    def bound_bytes(self) -> float:
        """The bound (bytes): as set, else ``$GEARTE_TABLE_CACHE_MB`` read on first use, else the
        default (a bad value raises ValueError naming the variable when tables are first needed)."""
        if self._bound is None:
            self._bound = table_cache_bound_from_env()
        return self._bound

    def set_bound_mb(self, mb: float) -> None:
        """Set the bound (MB, >= 0; ``math.inf``: unbounded) and apply it now."""
        if isinstance(mb, bool) or not isinstance(mb, (int, float)) or not mb >= 0:
            raise ValueError(f"table cache bound must be a number of MB >= 0 (or inf), got {mb!r}")
        with BUILD_LOCK:
            self._bound = float(mb) * 1e6
            self._trim()

    def get(self, mm, h: float, config: int, direction: int) -> "Tables":
        """The tables of model ``mm`` for (h, config, direction): from the cache, or built (empty
        blocks: :meth:`Tables.ensure` fills them on first use)."""
        with BUILD_LOCK:
            digest = mm.__dict__.get("_tables_digest")
            if digest is None:
                digest = mm._tables_digest = tables_key(mm)
            key = (digest, float(h), int(config), int(direction))
            t = self._lru.pop(key, None)
            if t is None:
                t = self._alive.get(key)
            fresh = t is None
            if fresh:
                t = Tables(mm, h, direction=direction, config=config)
                self._alive[key] = t
                self.builds += 1
            self._lru[key] = t
            self._calls += 1
            if fresh or (self._calls & 31) == 0:     # blocks are built lazily: check now and then
                self._trim(digest)
            return t

    def alive_bytes(self) -> int:
        """Resident estimate of every Tables alive in the process (cached or still in use)."""
        return sum(t.resident_bytes() for t in list(self._alive.values()))

    def _trim(self, digest=None) -> None:
        if self.bound_bytes == math.inf:
            return
        total = self.alive_bytes()
        while total > self.bound_bytes and len(self._lru) > 1:
            _k, t = self._lru.popitem(last=False)
            self.evictions += 1
            if sys.getrefcount(t) <= 2:          # nothing else holds it: it goes now
                total -= t.resident_bytes()
            del t
        if total > self.bound_bytes and digest is not None and digest != self._collected_for:
            self._collected_for = digest         # at most once per model met
            gc.collect()                         # cycles that still hold a finished run's simulator

    def clear(self) -> None:
        """Drop every cached Tables (those in use stay alive with their simulators)."""
        with BUILD_LOCK:
            self._lru.clear()

    def stats(self) -> dict:
        """``cached`` / ``alive`` Tables and their resident MB, the bound (MB), builds and evictions."""
        with BUILD_LOCK:
            return {"cached": len(self._lru), "alive": len(self._alive),
                    "cached_MB": sum(t.resident_bytes() for t in self._lru.values()) / 1e6,
                    "alive_MB": self.alive_bytes() / 1e6, "bound_MB": self.bound_bytes / 1e6,
                    "builds": self.builds, "evictions": self.evictions}


#: the process-wide table cache (bound: ``$GEARTE_TABLE_CACHE_MB``, else TABLE_CACHE_DEFAULT_MB)
TABLE_CACHE = TableCache()


def set_table_cache_mb(mb: float) -> None:
    """Bound the process's transition tables to ``mb`` MB (``math.inf``: unbounded); see TableCache."""
    TABLE_CACHE.set_bound_mb(mb)


def tables_key(mm) -> bytes:
    """Digest of everything the transition tables depend on: the system matrices' parts and the
    matrices :meth:`MeshModel.matrices` makes of two probe coefficient sets (so a part added to the
    assembly, e.g. the housing chain's coupling, enters the key by its content), the state scaling,
    the mesh period, the segment layout and node grid, and each slot's stiffness, friction terms and
    role on the nodes. Manufacturing errors, runout, a broken tooth's gap and the backlash enter
    through the excitation states only, so models that differ in specimen, mounting, grade (> 0)
    or backlash have the same key and share their tables; the friction coefficient (drawn per run
    with the run-to-run scatter) enters the matrices, so runs with another mu have other tables."""
    h = hashlib.blake2b(digest_size=20)
    probe = mm.matrices(np.array([1.0, 2.0e8]), np.array([0.5, -3.0e6]), np.array([0.25, 7.0e4]),
                        np.array([-0.125, 5.0e4]))
    for M in (mm.A0, mm.AK, mm.Af, mm.Afp, mm.Afg, probe, mm.scale):
        h.update(repr(np.shape(M)).encode())
        h.update(np.ascontiguousarray(M, dtype=float).tobytes())
    h.update(repr((mm.n, float(mm.P), float(mm.D), mm.mu, mm.segments, mm.seg_slots, mm.seg_corner,
                   mm.seg_has_k, mm.seg_end)).encode())
    for x, sl in zip(mm.node_phi, mm.node_slot):
        h.update(np.ascontiguousarray(x, dtype=float).tobytes())
        for t in sl:
            if t is None:
                h.update(b"-")
            else:
                for v in t:
                    h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    return h.digest()


def balance_pow2(M: np.ndarray, max_sweeps: int = 32) -> np.ndarray:
    """Diagonal ``d`` (powers of two) with ``diag(d)^-1 |M| diag(d)`` balanced: each state's
    off-diagonal row and column 1-norms within a factor of 2 of each other (Parlett and Reinsch's
    iteration, radix 2, as LAPACK's ``gebal`` scales; no permutation). A state with no coupling in or
    out keeps 1."""
    M = np.abs(np.asarray(M, dtype=float)).copy()
    np.fill_diagonal(M, 0.0)
    n = M.shape[0]
    d = np.ones(n)
    for _ in range(max_sweeps):
        done = True
        for i in range(n):
            c = float(M[:, i].sum())
            r = float(M[i, :].sum())
            if c == 0.0 or r == 0.0:
                continue
            f, total = 1.0, c + r
            while c < r / 2.0:
                f *= 2.0
                c *= 4.0
            while c >= 2.0 * r:
                f /= 2.0
                c /= 4.0
            if (c + r) / f < 0.95 * total:       # (column scaled by f, row by 1/f)
                done = False
                d[i] *= f
                M[:, i] *= f
                M[i, :] /= f
        if done:
            break
    return d


def configurations(mm):
    """The contact configurations the model can meet (each with its tables): the slot sets 0..15 whose
    slots the model has (slots 2 and 3, the corner contacts, exist with manufacturing errors only) and
    the back flank (mesh_model.BACK); the same list as the native build's gp_check_stiff."""
    return [c for c in range(16) if mm.extended or not c & 12] + [BACK]


def check_stiff_modes(mm, h: float) -> None:
    """Refuse (:class:`~gearte_physics.errors.StiffModesError`) a model whose real modes faster than
    5/h cannot be projected in some contact configuration and rotation direction it can meet (reverse
    only with friction: without it the matrices are the same), before it runs: the tables of each
    (exactly those a run meeting it would use, from and into :data:`TABLE_CACHE`) decide, as the
    native build's gp_check_stiff does at set-up. Where nothing is stiff this builds each
    configuration's lazy tables only (the sample's decision; their blocks when met)."""
    checked = mm.__dict__.setdefault("_stiff_checked", set())
    if float(h) in checked:
        return
    for config in configurations(mm):
        for direction in ((1, -1) if mm.mu > 0 else (1,)):
            TABLE_CACHE.get(mm, h, config, direction)
    checked.add(float(h))


def bearing_rates_per_s(k_N_per_m: float, c_Ns_per_m: float, m_kg: float) -> tuple:
    """The decay rates (1/s) of a bearing's real modes, m s^2 + c s + k = 0 overdamped (c^2 >= 4 k m):
    the fast one ~c/m and the slow one ~k/c; () where the bearing is underdamped (complex modes)."""
    d = c_Ns_per_m * c_Ns_per_m - 4.0 * k_N_per_m * m_kg
    if not d >= 0.0 or c_Ns_per_m <= 0.0:
        return ()
    fast = (c_Ns_per_m + math.sqrt(d)) / (2.0 * m_kg)
    return (fast, k_N_per_m / (m_kg * fast))


def stiff_modes_error(mm, h: float, config: int, direction: int, A: np.ndarray, reason: str) -> StiffModesError:
    """The refusal of a model whose real modes faster than 5/h (in configuration ``config``, rotation
    ``direction``, system matrices ``A`` per node) cannot be projected, naming what makes them stiff:
    each bearing's real rates (:func:`bearing_rates_per_s`: ~c/m and ~k/c) and the mesh's ~beta K / m_e
    (beta = 2 zeta_mesh sqrt(m_e / kbar)); every one of them below 5/h makes no stiff mode."""
    lam = np.linalg.eigvals(A[0])
    cut = -5.0 / h
    rates = sorted(float(-x.real) for x in lam if x.real < cut and abs(x.imag) < 1e-6 * abs(x.real) + 1e-9)
    values = dict(bearing_damping_pinion_Ns_per_m=float(mm.cp_), bearing_damping_gear_Ns_per_m=float(mm.cg_),
                  bearing_stiffness_pinion_N_per_m=float(mm.kp_), bearing_stiffness_gear_N_per_m=float(mm.kg_),
                  mass_pinion_kg=float(mm.mp), mass_gear_kg=float(mm.mg), zeta_mesh=float(mm.zeta_mesh))
    k_max = max(float(np.max(coef[0], initial=0.0)) for coef in mm.node_coefficients(config))
    rate_mesh = mm.beta * k_max / mm.me

    def listed(r):
        return " and ".join(f"{x:.3g}" for x in r) + " 1/s" if r else "none real"

    rot = "forward rotation" if direction > 0 else "reverse rotation"
    span = f" ({rates[0]:.3g} .. {rates[-1]:.3g} 1/s)" if rates else ""
    text = (f"stiff modes that cannot be projected: in contact configuration {config} ({rot}) the model has real "
            f"modes faster than 5/h = {5.0 / h:.3g} 1/s{span} whose slow-manifold projection, which the centre "
            f"accelerations need, cannot be built ({reason}), so the accelerations would be wrong. Their sources: "
            f"the pinion bearing (bearing_damping_pinion_Ns_per_m = {mm.cp_:.6g} N s/m, "
            f"bearing_stiffness_pinion_N_per_m = {mm.kp_:.6g} N/m, mass_pinion_kg = {mm.mp:.6g} kg: rates "
            f"{listed(bearing_rates_per_s(mm.kp_, mm.cp_, mm.mp))}), the gear bearing (bearing_damping_gear_Ns_per_m "
            f"= {mm.cg_:.6g}, bearing_stiffness_gear_N_per_m = {mm.kg_:.6g}, mass_gear_kg = {mm.mg:.6g}: "
            f"{listed(bearing_rates_per_s(mm.kg_, mm.cg_, mm.mg))}), the mesh damping (zeta_mesh = "
            f"{mm.zeta_mesh:.6g}: beta K/m_e up to {rate_mesh:.3g} 1/s), step h = {h:.6g} s; allowed: every rate "
            f"below 5/h: a bearing's fast rate ~c/m by less bearing damping or larger masses (c below "
            f"{5.0 / h * mm.mp:.3g} N s/m on the pinion, {5.0 / h * mm.mg:.3g} N s/m on the gear at these masses), "
            f"its slow rate ~k/c by less bearing stiffness or more damping, the mesh's by less zeta_mesh; or a "
            f"smaller step")
    return StiffModesError(text, config=config, direction=direction, h_s=float(h), rates_per_s=rates, values=values,
                           reason=reason)


class Tables:
    """Transition-matrix tables for one base substep h (levels h/2**l) over the revolution, for one
    contact configuration and rotation direction (friction reverses with the sliding)."""

    def __init__(self, mm, h: float, direction: int = 1, config: int = FULL, *, use_c: bool = True):
        """``use_c`` False: the numpy definition even where the kernel's library (its C table core) is loaded
        (for comparisons; the C's tables equal it to rounding, tests/test_native_tables.py)."""
        self.h = h
        self.direction = direction
        self.config = config
        # Segments whose node grid and coefficients are identical (the same local stretch of another
        # mesh period with teeth of the same stiffness: every period of a healthy pair, all but the
        # faulty tooth's periods otherwise) share one block of nodes: the tables are keyed by the
        # local stretch and the coefficients, not by the tooth pair (manufacturing errors enter as
        # the input-like excitation states, not through the matrices), so a pair of Z1 teeth needs
        # its tables once, not Z1 times.
        coef = mm.node_coefficients(config)
        starts, offs, ms_, invdx = [], [], [], []
        self.canon = canon = []                 # per segment: the segment whose block it uses
        first: dict = {}
        blocks = []
        off = 0
        for g, (n, a, b) in enumerate(mm.segments):
            m = mm.node_phi[g].size - 1
            key = (a, b, m) + tuple(np.asarray(c, dtype=float).tobytes() for c in coef[g])
            g0 = first.setdefault(key, g)
            canon.append(g0)
            if g0 == g:
                offs.append(off)
                blocks.append(g)
                off += m + 1
            else:
                offs.append(offs[g0])
            ms_.append(m)
            invdx.append(m / (b - a))
            starts.append(n * mm.P + a)
        self.off, self.m, self.invdx, self.start = offs, ms_, invdx, starts
        self.blocks = blocks                    # the segments that own a block
        N = off
        K, Kf, Kfp, Kfg = (np.concatenate([coef[g][i] for g in blocks]) for i in range(4))
        if direction < 0:       # reverse rotation: every pair's sliding, hence friction, reverses
            Kf, Kfp, Kfg = -Kf, -Kfp, -Kfg
        self.K = K.tolist(); self.Kf = Kf.tolist(); self.Kfp = Kfp.tolist(); self.Kfg = Kfg.tolist()
        self._coef = (K, Kf, Kfp, Kfg)
        self._mm = mm
        # system matrices, filled per segment on first use (ensure) like the transition matrices
        A = _table_array((N, mm.n, mm.n))
        self.A = A
        self.A_om = A[:, OM, :]                              # pinion acceleration rows (a view)
        tq = h / 2 ** (N_LEVELS - 1)
        self._tq = tq
        # the C table core (kernel.TableCore: _kernel/exact_step.c, the native build's too) decides and
        # builds where the kernel's library is loaded; else the numpy definition below (the same to rounding)
        from . import kernel
        self._core = core = None if not use_c else kernel.TableCore.make(
            mm, h, K, *((-c for c in (Kf, Kfp, Kfg)) if direction < 0 else (Kf, Kfp, Kfg)), direction, config == FREE)
        if core is not None:
            s, self.omega_max = core.state_scale, core.info.omega_max
            self.taylor_ok, nt, stiff_seen = bool(core.info.taylor_ok), core.info.nt, bool(core.info.stiff)
            self.single_exponential = bool(core.info.same)
        else:
            s, nt, stiff_seen = self._decide(mm, K, Kf, Kfp, Kfg, N, config)
            self.single_exponential = self._same_sample is not None
        self.state_scale = s
        #: the sample of nodes shows real modes faster than 5/h (overdamped bearings), whether or not
        #: their slow-manifold projection (stiff_S) could be built: no step back in time over them
        #: (stepping.Stepper._substep_events), so the compiled kernel hands their careful path back
        self.stiff_seen = stiff_seen
        self._srow, self._scol = (1.0 / s)[:, None], s[None, :]
        # the transition matrices are built per block on first use (ensure): a configuration's
        # tables cover only the blocks it is met in. _table_array leaves unbuilt blocks unbacked.
        self._unscale = s[:, None] * (1.0 / s)[None, :]
        self._same = None
        if core is None and self._same_sample is not None:      # no mesh: one exponential
            self._same = self._levels(self._same_sample * self._srow * self._scol)
        self.Phi = [None] + [_table_array((N,) + A.shape[1:]) for _ in range(1, N_LEVELS)]
        self.built = [False] * len(offs)
        self.quantum = tq
        self._dPhi = {}
        self.nodes_per_segment_end = [offs[g] + ms_[g] for g in range(len(ms_))]
        self.seginfo = [(starts[g], invdx[g], ms_[g], offs[g], mm.seg_end[g]) for g in range(len(ms_))]
        # remainders (< quantum) and Newton corrections happen next to a segment boundary: there
        # exp(r A) z = sum_k (r/q)^k M_k z with M_k = (q A_b)^k / k!, A_b the boundary node's A
        # (truncation < 1e-5 on the stiffest mode for |r| <= q).
        nb = _BOUNDARY_ORDER + 1
        ends = np.array([offs[g] + ms_[g] for g in range(len(ms_))])
        n = mm.n
        self._nb = nb
        # per node the Taylor stack [(q A)^k / k!], k = 0..nt-1, for the sub-quantum remainders
        # inside a segment (event location ends nearly every trial advance with one): one product
        # with the two neighbouring nodes' stacks instead of nt products with an interpolated A.
        # Its order bounds the truncation on the stiffest mode by 1e-13 for |r| <= q. Kept only while
        # it is small (a large state, e.g. with the housing chain, keeps the series on the fly).
        self.T_stack = None
        self._nt = nt
        if nt:
            self.T_stack = _table_array((N, nt * n, n))
            self._tpow = np.arange(nt, dtype=float)
        self.R_end = [None] * len(offs)       # per segment (nb n x n), shared like the node blocks
        self.R_start = [None] * len(offs)
        # the same as flat addresses and flags, for the compiled kernel (gearte_physics.kernel)
        self.built_flags = np.zeros(len(offs), dtype=np.int64)
        self.R_end_addr = np.zeros(len(offs), dtype=np.int64)
        self.R_start_addr = np.zeros(len(offs), dtype=np.int64)
        self._npow = np.arange(nb, dtype=float)
        self.stiff_bulk = {}
        self._H_bulk = {}
        if stiff_seen:      # (the sample of nodes shows real modes far faster than the step)
            A[:] = mm.matrices(K, Kf, Kfp, Kfg)               # the projection needs every node's
            self._A_all = True
            try:
                self._build_stiff_projection(A, ends)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError) as e:
                # without the projection the accelerations carry the stiff modes' lag times |lambda|
                # (finite but wrong: ay_p 92 m/s^2 median error for 1 g masses on 1e7 N s/m bearings,
                # against a Radau reference of 0.1 m/s^2 RMS): refused
                raise stiff_modes_error(mm, h, config, direction, A, str(e)) from None
        else:
            self._no_stiff_projection()

    _same_sample = None

    def _decide(self, mm, K, Kf, Kfp, Kfg, N, config):
        """The numpy definition of what the C table core decides (ge_tables_init): the state scaling s,
        the spectral radius (self.omega_max), taylor_ok, the per-node Taylor stack's order nt (0: none)
        and whether the sample shows stiff real modes; free flight's one matrix in self._same_sample."""
        h, tq, n = self.h, self._tq, mm.n
        # spectral radius bound of A (1/s), for the Taylor remainders' order, from a sample of nodes
        sample = np.arange(0, N, max(1, N // 16))
        A_sample = mm.matrices(K[sample], Kf[sample], Kfp[sample], Kfg[sample])
        # the exponentials are taken of the state-scaled matrices, balanced by powers of two (exact
        # scalings) over the sample's magnitudes: the housing chain's couplings otherwise make the
        # 1-norm ~2e4 times the spectral radius, i.e. ~14 squarings more per exponential
        s0 = mm.scale
        s = s0 * balance_pow2(np.max(np.abs(A_sample), axis=0) * (1.0 / s0)[:, None] * s0[None, :])
        lam_s = np.linalg.eigvals(A_sample)
        self.omega_max = float(np.abs(lam_s).max())
        # the boundary Taylor tables and short Taylor remainders are accurate only while the stiffest
        # mode moves little within one quantum; otherwise the stepper takes exact exponentials
        self.taylor_ok = tq * self.omega_max < 0.5
        nt = 0
        if self.taylor_ok:
            x = tq * self.omega_max
            k, term = 1, x
            while term * x / (k + 1) > 1e-13 and k < 24:
                k += 1
                term *= x / k
            if (k + 1) * N * n * n * 8 <= T_STACK_MAX_BYTES:
                nt = k + 1
        if config == FREE and N > 1 and np.all(A_sample == A_sample[:1]):   # no mesh: one exponential
            self._same_sample = A_sample[:1]
        stiff = bool(np.any((lam_s.real < -5.0 / h) & (np.abs(lam_s.imag) < 1e-6 * np.abs(lam_s.real) + 1e-9)))
        return s, nt, stiff

    def _no_stiff_projection(self):
        self.n_stiff = 0
        self.stiff_S = None
        self.stiff_rates = []

    def _build_stiff_projection(self, A, ends):
        """Slow-manifold data of the stiff modes (real eigenvalues below -5/h, e.g. the bearings'
        overdamped modes, ~-5e5 1/s (pinion) and ~-9e4 1/s (gear) for table2; was: the pinion
        bearings' overdamped modes, ~-5e5 1/s for table2) for the acceleration outputs.

        A frozen-coefficient step leaves these modes relaxed to the coefficients of its last piece;
        the accelerations (which multiply their error by |lambda|) are evaluated after moving their
        modal coordinates to the slow manifold of the current coefficients, c_s = -w_s'(t).z / lambda_s.
        Per node: S = [W_s; (dW_s/dtheta) / lambda_s] (2k x n) and G = A_acc V_s (4 x k).
        """
        N, n, _ = A.shape
        cut = -5.0 / self.h
        lam, V = np.linalg.eig(A)
        stiff = (lam.real < cut) & (np.abs(lam.imag) < 1e-6 * np.abs(lam.real) + 1e-9)
        k = int(stiff.sum(axis=1).min()) if N else 0
        self.n_stiff = k
        if k == 0:
            self._no_stiff_projection()
            return
        order = np.argsort(np.where(stiff, lam.real, np.inf), axis=1)[:, :k]
        lam_s = np.take_along_axis(lam.real, order, axis=1)                      # (N, k)
        Vs = np.take_along_axis(V, order[:, None, :], axis=2).real               # (N, n, k)
        # consistent scaling along the grid: unit norm, largest component positive
        Vs = Vs / np.linalg.norm(Vs, axis=1, keepdims=True)
        big = np.take_along_axis(Vs, np.argmax(np.abs(Vs), axis=1)[:, None, :], axis=1)
        Vs = Vs * np.where(big < 0, -1.0, 1.0)
        # left eigenvectors (A is defective at 0 - rigid rotation, held inputs - so no inverse of V):
        # eigenvectors of A^T for the same (distinct, well separated) stiff eigenvalues
        lamT, U = np.linalg.eig(np.swapaxes(A, 1, 2))
        stiffT = (lamT.real < cut) & (np.abs(lamT.imag) < 1e-6 * np.abs(lamT.real) + 1e-9)
        orderT = np.argsort(np.where(stiffT, lamT.real, np.inf), axis=1)[:, :k]
        Ws = np.swapaxes(np.take_along_axis(U, orderT[:, None, :], axis=2).real, 1, 2)   # (N, k, n)
        M = np.matmul(Ws, Vs)                                                    # (N, k, k)
        if not np.all(np.isfinite(M)) or np.max(np.linalg.cond(M)) > 1e12:
            raise np.linalg.LinAlgError("degenerate eigenvalues")
        Ws = np.matmul(np.linalg.inv(M), Ws)                                     # W_s V_s = I
        dW = np.zeros_like(Ws)
        for g in self.blocks:
            a, m = self.off[g], self.m[g]
            dx = 1.0 / self.invdx[g]
            d = (Ws[a + 1:a + m + 1] - Ws[a:a + m]) / dx
            dW[a:a + m] = d
            dW[a + m] = d[-1]
        self.stiff_S = True
        self.stiff_lam = lam_s.tolist()
        self.stiff_rates = [float(r) for r in np.median(-lam_s, axis=0)]   # per mode (1/s)
        # a CF4 step of tau (halves frozen tau/3 and tau/6 before their ends): lag <- B lag + C
        acc = np.array([VXP, VYP, VXG, VYG])
        G = np.matmul(A[:, acc, :], Vs)                                          # (N, 4, k)
        # per mode j: acceleration change per unit of (-omega (1 + lambda_j lag_j)):
        # H_j = G[:, j] (dW_j/dtheta / lambda_j)   (4 x n), dW taken on the node's cell
        Y2 = dW / lam_s[:, :, None]                                              # (N, k, n)
        self.stiff_H = G.transpose(0, 2, 1)[:, :, :, None] * Y2[:, :, None, :]   # (N, k, 4, n)
        self._lam_s = lam_s

    def bulk_H(self, tau):
        """sum_j (1 + lambda_j L_j) H_j per node, L_j the lag a CF4 step of tau leaves (4 x n)."""
        Hb = self._H_bulk.get(tau)
        if Hb is None:
            L = np.array([C / (1.0 - B) for B, C in self.bulk_lag(tau)])
            f = 1.0 + self._lam_s * L[None, :]                                   # (N, k)
            Hb = self._H_bulk[tau] = np.einsum("nk,nkrc->nrc", f, self.stiff_H)
        return Hb

    def bulk_lag(self, tau):
        """Per stiff mode (B, C) of the lag update lag <- B lag + C over one CF4 step of tau."""
        bc = self.stiff_bulk.get(tau)
        if bc is None:
            bc = []
            for rate in self.stiff_rates:
                e = math.exp(-rate * 0.5 * tau)
                B = e * e
                C = e * e * 0.5 * tau + e * (1 - e) * tau / 3 + e * 0.5 * tau + (1 - e) * tau / 6
                bc.append((B, C))
            self.stiff_bulk[tau] = bc
        return bc

    def _levels(self, Abal_block, out=None):
        """Transition matrices of levels 1..N_LEVELS-1 for a block of nodes (scaled matrices in,
        unscaled out), written into ``out[lv]`` (arrays of the block's shape) when given."""
        E = expm_batch(Abal_block * self._tq)
        levels = [None] * N_LEVELS
        for lv in range(N_LEVELS - 1, 0, -1):      # level 0 (h itself) is never used (CF4 halves)
            if lv < N_LEVELS - 1:
                E = np.matmul(E, E)
            levels[lv] = np.multiply(E, self._unscale, out=None if out is None else out[lv])
        return levels

    def _taylor_stack(self, A_b):
        """``[(q A_b)^k / k!]`` for k = 0..nb-1, stacked (nb n x n)."""
        n = A_b.shape[-1]
        Ab = A_b * self._tq
        M = np.empty((self._nb, n, n))
        M[0] = np.eye(n)
        for k in range(1, self._nb):
            M[k] = (Ab @ M[k - 1]) / k
        return M.reshape(self._nb * n, n)

    _A_all = False
    #: the compiled kernel's descriptor of these tables (:func:`gearte_physics.kernel.bind_tables`)
    kernel_desc = None

    def ensure(self, g: int) -> None:
        """Build segment g's system and transition matrices (all levels, and the differences in
        use) and its boundary Taylor tables."""
        if self.built[g]:
            return
        with BUILD_LOCK:            # another thread may be building the same block
            if not self.built[g]:
                self._ensure(g)

    def _ensure(self, g: int) -> None:
        g0 = self.canon[g]
        if g0 != g:                 # the block is shared: build it once, then alias its tables
            self.ensure(g0)
            self.R_start[g] = self.R_start[g0]
            self.R_end[g] = self.R_end[g0]
            self._built_for_kernel(g)
            return
        a, b = self.off[g], self.off[g] + self.m[g] + 1
        if self._core is not None:
            nb, n = self._nb, self._mm.n
            self.R_start[g], self.R_end[g] = np.empty((nb * n, n)), np.empty((nb * n, n))
            self._core.block(a, b, self.A, self.R_start[g], self.R_end[g], self.T_stack, self.Phi)
            for lv, d in self._dPhi.items():
                self._fill_dphi(lv, d, a, b)
            self._built_for_kernel(g)
            return
        if not self._A_all:
            K, Kf, Kfp, Kfg = self._coef
            self.A[a:b] = self._mm.matrices(K[a:b], Kf[a:b], Kfp[a:b], Kfg[a:b])
        self.R_start[g] = self._taylor_stack(self.A[a])
        self.R_end[g] = self._taylor_stack(self.A[b - 1])
        if self.T_stack is not None:
            Aq = self.A[a:b] * self._tq
            M = np.empty((b - a, self._nt, self._mm.n, self._mm.n))
            M[:, 0] = np.eye(self._mm.n)
            for k in range(1, self._nt):
                M[:, k] = np.matmul(Aq, M[:, k - 1]) / k
            self.T_stack[a:b] = M.reshape(b - a, self._nt * self._mm.n, self._mm.n)
        if self._same is not None:
            for lv in range(1, N_LEVELS):
                self.Phi[lv][a:b] = self._same[lv]
        else:
            self._levels(self.A[a:b] * self._srow * self._scol, out=[None] + [P[a:b] for P in self.Phi[1:]])
        for lv, d in self._dPhi.items():
            self._fill_dphi(lv, d, a, b)
        self._built_for_kernel(g)

    def _built_for_kernel(self, g):
        self.R_start_addr[g] = self.R_start[g].ctypes.data
        self.R_end_addr[g] = self.R_end[g].ctypes.data
        self.built[g] = True
        self.built_flags[g] = 1

    def resident_bytes(self) -> int:
        """Estimate of the memory the tables hold (the built segments' blocks and the eager arrays)."""
        frac = sum(self.m[g] + 1 for g in self.blocks if self.built[g]) / max(1, self.A.shape[0])
        lazy = (sum(P.nbytes for P in self.Phi if P is not None) + sum(d.nbytes for d in self._dPhi.values())
                + self.A.nbytes + (0 if self.T_stack is None else self.T_stack.nbytes))
        rb = sum(self.R_end[g].nbytes + self.R_start[g].nbytes for g in self.blocks if self.built[g])
        return int(frac * lazy) + rb

    def _fill_dphi(self, lv, d, a, b):
        P = self.Phi[lv]
        np.subtract(P[a + 1:b], P[a:b - 1], out=d[a:b - 1])
        d[b - 1] = 0.0

    def dPhi(self, lv):
        """Phi[lv][i+1] - Phi[lv][i] (zero at each segment's last node), for the built segments."""
        d = self._dPhi.get(lv)
        if d is None:
            d = _table_array(self.Phi[lv].shape)
            for g in self.blocks:
                if self.built[g]:
                    self._fill_dphi(lv, d, self.off[g], self.off[g] + self.m[g] + 1)
            self._dPhi[lv] = d
        return d


