"""The numerical core of the exact stepper's tables in C (gearte_physics/_kernel/exact_step.c) against
gearte_physics.exact_step: expm_batch, balance_pow2 and Tables._levels on the system matrices of real
models (the rig with and without the two-way housing chain, table2 with a crack).

Tolerances from the numerics. balance_pow2 takes powers of two of sums done as numpy does them
(pairwise): its scalings are equal, bit for bit. The exponentials do the same operations in the same
order, but the matrix products sum in another order (numpy's BLAS, with fused multiply-adds, against
this library's loops): a computed product of n x n matrices is off the exact one by at most
``n eps |A| |B|`` in either build. In the Horner phase ``E <- I + Y E / k`` with ``|Y| <= 1/4`` an error
is not amplified (``|Y| / k < 1``): each build's E is off the exact series by less than
``(14 + n) eps |E|`` (14 roundings of E, the products' errors summed with weights 1/(4k)), so the two
builds differ by ``D_0 <= 2 (14 + n) eps |E|``; a squaring gives
``|E^2 - E'^2| <= 2 |E| D_k + 2 n eps |E|^2``. The bound is run along the actual 1-norms of each
level (entrywise differences are below the 1-norm of the difference).
"""

import ctypes
import math
import platform

import numpy as np
import pytest

from gearte_physics.dynamics import GearPairParameters
from gearte_physics.exact_step import N_LEVELS, Tables, balance_pow2, expm_batch
from gearte_physics.mesh_model import FULL

from test_native_stiffness import LIB_PATH

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                                reason="the committed test library is a linux x86_64 build")
f64p = ctypes.POINTER(ctypes.c_double)
EPS = np.finfo(float).eps
H = 1e-4


@pytest.fixture(scope="module")
def lib():
    lib = ctypes.CDLL(str(LIB_PATH))
    lib.ge_expm_batch.argtypes = [f64p, ctypes.c_size_t, ctypes.c_int, f64p, f64p]
    lib.ge_balance_pow2.argtypes = [f64p, ctypes.c_int, ctypes.c_int, f64p, f64p]
    lib.ge_levels.argtypes = [f64p, ctypes.c_size_t, ctypes.c_int, ctypes.c_double, f64p,
                              ctypes.POINTER(f64p), f64p]
    lib.ge_matmul.argtypes = [f64p, f64p, f64p, ctypes.c_size_t, ctypes.c_int]
    return lib


def _p(a):
    return a.ctypes.data_as(f64p)


MODELS = {
    "rig": lambda: GearPairParameters.from_preset("rig", "healthy", mu=0.05),
    "rig grade 7 housing": lambda: GearPairParameters.from_preset("rig", "healthy", mu=0.05, accuracy_grade=7,
                                                                 observer="housing"),
    "table2 crack": lambda: GearPairParameters.from_preset("table2", "crack:50"),
}


@pytest.fixture(scope="module", params=sorted(MODELS))
def block(request):
    """One block of nodes of a real model's tables: (name, Tables, balanced matrices, the Python's levels)."""
    t = Tables(MODELS[request.param]().model, H, config=FULL, use_c=False)
    g = t.blocks[0]
    t.ensure(g)
    a, b = t.off[g], t.off[g] + t.m[g] + 1
    abal = np.ascontiguousarray(t.A[a:b] * t._srow * t._scol)
    return request.param, t, abal, [None] + [np.array(t.Phi[lv][a:b]) for lv in range(1, N_LEVELS)]


def _norm1(m):
    return float(np.max(np.sum(np.abs(m), axis=-2)))


def _bound_before_squaring(X, n):
    """(D_0, the scaled exponential, the number of squarings) of expm_batch(X) (module docstring)."""
    nrm = _norm1(X)
    sq = max(0, int(math.ceil(math.log2(nrm / 0.25)))) if nrm > 0.25 else 0
    E = expm_batch(X / 2.0 ** sq)
    return 2 * (14 + n) * EPS * _norm1(E), E, sq


def _squared(bound, E, n):
    return 2 * _norm1(E) * bound + 2 * n * EPS * _norm1(E) ** 2, E @ E


def test_balancing_is_bit_identical(lib, block):
    name, t, abal, _ = block
    mm = t._mm
    n = mm.n
    sample = np.arange(0, t.A.shape[0], max(1, t.A.shape[0] // 16))
    for M in (np.max(np.abs(t.A[sample[:1]]), axis=0), np.abs(abal[0]) + 1e-3, np.ascontiguousarray(t.A[0])):
        M = np.ascontiguousarray(M)
        d = np.zeros(n)
        lib.ge_balance_pow2(_p(M), n, 32, _p(d), _p(np.zeros(n * n)))
        assert np.array_equal(d, balance_pow2(M)), name
        assert np.all(np.log2(d) == np.round(np.log2(d)))


def test_expm_batch_equals_the_python_within_the_rounding_bound(lib, block):
    name, t, abal, _ = block
    X = np.ascontiguousarray(abal * t._tq * 8.0)       # a few squarings
    batch, n = X.shape[0], X.shape[1]
    out = np.zeros_like(X)
    lib.ge_expm_batch(_p(X), batch, n, _p(out), _p(np.zeros(2 * X.size + n * n)))
    py = expm_batch(X)
    bound, E, sq = _bound_before_squaring(X, n)
    for _ in range(sq):
        bound, E = _squared(bound, E, n)
    assert sq >= 2, name
    assert np.max(np.abs(out - py)) <= bound, f"{name}: {np.max(np.abs(out - py)):.3g} > {bound:.3g}"
    assert np.max(np.abs(out - py)) <= 1e-12 * np.max(np.abs(py))      # (and small in itself)


def test_levels_equal_the_python_within_the_rounding_bound(lib, block):
    name, t, abal, py_levels = block
    batch, n = abal.shape[0], abal.shape[1]
    levels = [np.zeros_like(abal) for _ in range(N_LEVELS)]
    ptrs = (f64p * N_LEVELS)(*[_p(lv) for lv in levels])
    unscale = np.ascontiguousarray(t._unscale)
    lib.ge_levels(_p(abal), batch, n, t._tq, _p(unscale), ptrs, _p(np.zeros(4 * abal.size + n * n)))
    bound, E, sq = _bound_before_squaring(abal * t._tq, n)
    for _ in range(sq):
        bound, E = _squared(bound, E, n)
    for lv in range(N_LEVELS - 1, 0, -1):
        if lv < N_LEVELS - 1:
            bound, E = _squared(bound, E, n)
        diff = np.max(np.abs(levels[lv] - py_levels[lv]) / np.abs(unscale))   # in the balanced scaling
        assert diff <= bound, f"{name} level {lv}: {diff:.3g} > {bound:.3g}"
    assert np.all(np.isfinite(levels[1])) and np.max(np.abs(levels[1])) > 0


def test_matmul_is_a_product(lib):
    rng = np.random.default_rng(5)
    for n in (1, 3, 4, 7, 37):
        a, b = rng.standard_normal((3, n, n)), rng.standard_normal((3, n, n))
        c = np.zeros((3, n, n))
        lib.ge_matmul(_p(a), _p(b), _p(c), 3, n)
        assert np.max(np.abs(c - a @ b)) <= n * EPS * np.max(np.abs(a)) * np.max(np.abs(b)) * n
