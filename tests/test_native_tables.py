"""The exact step's tables in C (gearte_physics/_kernel/exact_step.c: ge_tables_init, ge_tables_block;
eigen.c) against the numpy definition of gearte_physics.exact_step.Tables (use_c=False): the node
matrices, the sample's spectral radius, the state scaling, the Taylor decisions, the boundary remainders R_start / R_end, the per-node Taylor
stacks and the transition levels, on the rig (21 states), the rig's grade 7 two-way housing (37),
table2 with a crack, reverse rotation and free flight. The C is given the Python's system matrices
(their own equality is tests/test_native_mesh_model.py's).

Tolerances from the numerics:
- the node matrices and the state scaling are sums and products in numpy's order, and powers of two
  from them: bit-identical;
- the spectral radius: both eigen-solvers are backward stable on the balanced matrix B (backward error
  below ``c n eps |B|_F``, c = 10 here for either), so the largest eigenvalue's two values differ by at
  most ``2 kappa c n eps |B|_F``, kappa its condition number ``1 / |y^H x|`` (unit left and right
  eigenvectors of B);
- the Taylor terms ``M_k = (q A) M_{k-1} / k``: each build's product lies within ``n eps |qA| |M_{k-1}|``
  of the exact one and the division adds one rounding, so the builds differ by
  ``D_k <= (|qA| D_{k-1} + 2 n eps |qA| |M_{k-1}|) / k + 2 eps |M_k|`` (entrywise);
- the levels: the rounding bound of scaling and squaring of tests/test_native_exact_step.py.
"""

import ctypes
import platform

import numpy as np
import pytest

from gearte_physics.exact_step import N_LEVELS, Tables, balance_pow2
from gearte_physics.mesh_model import BACK, FREE, FULL
from gearte_physics.mesh_params import GearPairParameters

from test_native_exact_step import _bound_before_squaring, _squared
from test_native_mesh_model import GmMatrices, MATRICES
from test_native_stiffness import LIB_PATH

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                                reason="the committed test library is a linux x86_64 build")
f64p = ctypes.POINTER(ctypes.c_double)
EPS = np.finfo(float).eps
H = 1e-4
NB = 8                    # exact_step._BOUNDARY_ORDER + 1


class GeTablesInfo(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("N", ctypes.c_size_t), ("h", ctypes.c_double), ("tq", ctypes.c_double),
                ("omega_max", ctypes.c_double), ("taylor_ok", ctypes.c_int), ("nt", ctypes.c_int),
                ("same", ctypes.c_int), ("stiff", ctypes.c_int), ("state_scale", f64p)]


@pytest.fixture(scope="module")
def lib():
    lib = ctypes.CDLL(str(LIB_PATH))
    lib.ge_tables_init.argtypes = [ctypes.POINTER(GmMatrices), ctypes.c_int] + [f64p] * 4 + [
        ctypes.c_size_t, ctypes.c_int, ctypes.c_double, ctypes.c_int, ctypes.POINTER(GeTablesInfo), f64p,
        ctypes.c_char_p, ctypes.c_size_t]
    lib.ge_tables_block.argtypes = [ctypes.POINTER(GmMatrices), ctypes.POINTER(GeTablesInfo)] + [f64p] * 4 + [
        ctypes.c_int, ctypes.c_size_t, ctypes.c_size_t, f64p, f64p, f64p, f64p, ctypes.POINTER(f64p), f64p]
    lib.ge_eigvals.argtypes = [f64p, ctypes.c_int, f64p, f64p, f64p]
    return lib


def _p(a):
    return a.ctypes.data_as(f64p)


CASES = {
    "rig": (lambda: GearPairParameters.from_preset("rig", "healthy", mu=0.05), FULL, 1),
    "rig reverse": (lambda: GearPairParameters.from_preset("rig", "crack:50", mu=0.05), FULL, -1),
    "rig free flight": (lambda: GearPairParameters.from_preset("rig", "healthy", mu=0.05), FREE, 1),
    "rig grade 7 two-way housing": (lambda: GearPairParameters.from_preset(
        "rig", "healthy", mu=0.05, accuracy_grade=7, pinion_specimen=3, observer="housing"), FULL, 1),
    "table2 crack back flank": (lambda: GearPairParameters.from_preset("table2", "crack:50", mu=0.1), BACK, 1),
}


def _py_matrices(mm):
    """GmMatrices pointing at the Python model's own arrays (kept alive by the returned list)."""
    arrs = {k: np.ascontiguousarray(getattr(mm, k, None) if k != "C_obs" else getattr(mm, "C_obs", np.zeros((1, mm.n))),
                                    dtype=float) for k in MATRICES}
    return GmMatrices(**{k: _p(v) for k, v in arrs.items()}, beta_s=mm.beta), list(arrs.values())


def _c_tables(lib, mm, t, direction, config):
    """(info, message, rc, the forward coefficients, matrices' keep-alive)."""
    sg = -1.0 if direction < 0 else 1.0
    coef = [np.ascontiguousarray(np.asarray(c, dtype=float) * s) for c, s in
            ((t.K, 1.0), (t.Kf, sg), (t.Kfp, sg), (t.Kfg, sg))]
    mats, keep = _py_matrices(mm)
    n, N = mm.n, len(t.K)
    scale = np.zeros(n)
    info = GeTablesInfo(state_scale=_p(scale))
    msg = ctypes.create_string_buffer(300)
    rc = lib.ge_tables_init(ctypes.byref(mats), n, *(_p(c) for c in coef), N, direction, H, int(config == FREE),
                            ctypes.byref(info), _p(np.zeros(4 * n * n + 3 * n)), msg, 300)
    return info, scale, msg.value.decode(), rc, coef, mats, keep


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, lib):
    make, config, direction = CASES[request.param]
    mm = make().model
    t = Tables(mm, H, direction=direction, config=config, use_c=False)
    info, scale, msg, rc, coef, mats, keep = _c_tables(lib, mm, t, direction, config)
    return request.param, mm, t, info, scale, msg, rc, coef, mats, keep, direction


def test_init_decides_as_the_python(lib, case):
    name, mm, t, info, scale, msg, rc, *_ = case
    assert rc == 0, (name, msg)
    assert np.array_equal(scale, t.state_scale), name
    assert info.tq == t._tq and info.N == len(t.K)
    assert bool(info.taylor_ok) == bool(t.taylor_ok), name
    assert info.nt == t._nt, name
    assert bool(info.same) == t.single_exponential == (t._same is not None), name
    # the spectral radius within the eigenvalue's conditioning (module docstring)
    K = np.array(t.K)
    sample = np.arange(0, K.size, max(1, K.size // 16))
    A = mm.matrices(K[sample], np.array(t.Kf)[sample], np.array(t.Kfp)[sample], np.array(t.Kfg)[sample])
    lam = np.linalg.eigvals(A)
    i_node = int(np.argmax(np.max(np.abs(lam), axis=1)))
    Ai = A[i_node]
    d = balance_pow2(Ai)
    B = Ai / d[:, None] * d[None, :]
    w, V = np.linalg.eig(B)
    wl, U = np.linalg.eig(B.T)
    j = int(np.argmax(np.abs(w)))
    jl = int(np.argmin(np.abs(wl - w[j])))
    x, y = V[:, j] / np.linalg.norm(V[:, j]), U[:, jl] / np.linalg.norm(U[:, jl])
    kappa = 1.0 / abs(np.dot(y, x))            # y: B^T y = lambda y, so y^T is the left eigenvector
    bound = 2 * kappa * 10 * mm.n * EPS * np.linalg.norm(B)
    assert abs(info.omega_max - t.omega_max) <= bound, f"{name}: {abs(info.omega_max - t.omega_max):.3g} > {bound:.3g}"
    assert abs(info.tq * t.omega_max - 0.5) > info.tq * bound      # (the Taylor decision is not a near tie)


def _taylor_bound(qA, M, n):
    D = np.zeros_like(M[0])
    out = [D]
    for k in range(1, M.shape[0]):
        D = (np.abs(qA) @ D + 2 * n * EPS * np.abs(qA) @ np.abs(M[k - 1])) / k + 2 * EPS * np.abs(M[k])
        out.append(D)
    return np.array(out)


def _C_blocks(lib, case, t):
    """A function of a block g of Tables ``t``: the Python's tables of g built (``t.ensure``), and the
    C's (``ge_tables_block`` on the case's matrices and coefficients) as ``(a, b, A, R_start, R_end,
    T_stack, Phi)``: the block's node range and the C's arrays, indexed like the Python's."""
    _name, mm, _t, info, _scale, _msg, _rc, coef, mats, _keep, direction = case
    n, N, nn = mm.n, len(t.K), mm.n * mm.n
    A = np.zeros((N, n, n))
    Phi = [np.zeros((N, n, n)) for _ in range(N_LEVELS)]
    ptrs = (f64p * N_LEVELS)(*[_p(P) for P in Phi])
    T_stack = np.zeros((N, max(info.nt, 1), n, n))

    def block(g):
        t.ensure(g)
        a, b = t.off[g], t.off[g] + t.m[g] + 1
        Rs, Re = np.zeros((NB, n, n)), np.zeros((NB, n, n))
        lib.ge_tables_block(ctypes.byref(mats), ctypes.byref(info), *(_p(c) for c in coef), direction, a, b,
                            _p(A), _p(Rs), _p(Re), _p(T_stack) if info.nt else None, ptrs,
                            _p(np.zeros(6 * (b - a) * nn + 3 * nn)))
        return a, b, A, Rs, Re, T_stack, Phi

    return block


def test_blocks_equal_the_python_within_their_rounding(lib, case):
    name, mm, t, info, scale, msg, rc, coef, mats, keep, direction = case
    n = mm.n
    blocks = _C_blocks(lib, case, t)
    for g in t.blocks[:3]:
        a, b, A, Rs, Re, T_stack, Phi = blocks(g)
        assert np.array_equal(A[a:b], t.A[a:b]), (name, g)
        for got, node, ref in ((Rs, a, t.R_start[g]), (Re, b - 1, t.R_end[g])):
            ref = ref.reshape(NB, n, n)
            bound = _taylor_bound(t.A[node] * t._tq, ref, n)
            assert np.all(np.abs(got - ref) <= bound), f"{name} block {g}: R {np.max(np.abs(got - ref) - bound):.3g}"
        if info.nt:
            ref = t.T_stack[a:b].reshape(b - a, info.nt, n, n)
            for i in range(b - a):
                bound = _taylor_bound(t.A[a + i] * t._tq, ref[i], n)
                assert np.all(np.abs(T_stack[a + i] - ref[i]) <= bound), (name, g, i)
        else:
            assert t.T_stack is None
        abal = t.A[a:b] * t._srow * t._scol
        if t._same is not None:
            abal = abal[:1]
        bound, E, sq = _bound_before_squaring(abal * t._tq, n)
        for _ in range(sq):
            bound, E = _squared(bound, E, n)
        for lv in range(N_LEVELS - 1, 0, -1):
            if lv < N_LEVELS - 1:
                bound, E = _squared(bound, E, n)
            diff = np.max(np.abs(Phi[lv][a:b] - t.Phi[lv][a:b]) / np.abs(t._unscale))
            assert diff <= bound, f"{name} block {g} level {lv}: {diff:.3g} > {bound:.3g}"


def test_stiff_modes_refused_with_a_message(lib):
    """Overdamped bearings (table2's original 1.8e5 N s/m): the Python builds the slow-manifold
    projection; the C says it has none."""
    mm = GearPairParameters.from_preset("table2", "crack:50", bearing_damping_Ns_per_m=1.8e5).model
    t = Tables(mm, H, use_c=False)
    assert t.n_stiff > 0
    info, scale, msg, rc, *_ = _c_tables(lib, mm, t, 1, FULL)
    assert rc == 1 and info.stiff == 1
    assert "real modes faster than 5/h = 50000 1/s" in msg and "not native" in msg, msg


def test_eigenvalues_of_random_matrices(lib):
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 6, 21, 37):
        a = rng.standard_normal((n, n))
        wr, wi = np.zeros(n), np.zeros(n)
        assert lib.ge_eigvals(_p(a), n, _p(wr), _p(wi), _p(np.zeros(n * n + n))) == 0
        got, ref = np.sort_complex(wr + 1j * wi), np.sort_complex(np.linalg.eigvals(a))
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.linalg.norm(a) * n, n


@pytest.mark.parametrize("what, text", [("nan", "the coefficients (K, Kf, Kfp, Kfg) of node 3 must be finite"),
                                        ("h", "h must be a finite number > 0 s, got -0.0001")])
def test_bad_input_refused(lib, what, text):
    mm = GearPairParameters.from_preset("rig", "healthy", mu=0.05).model
    t = Tables(mm, H)
    coef = [np.ascontiguousarray(np.asarray(c, dtype=float)) for c in (t.K, t.Kf, t.Kfp, t.Kfg)]
    h = H
    if what == "nan":
        coef[1][3] = np.nan
    else:
        h = -H
    mats, _keep = _py_matrices(mm)
    info = GeTablesInfo(state_scale=_p(np.zeros(mm.n)))
    msg = ctypes.create_string_buffer(300)
    rc = lib.ge_tables_init(ctypes.byref(mats), mm.n, *(_p(c) for c in coef), len(t.K), 1, h, 0, ctypes.byref(info),
                            _p(np.zeros(4 * mm.n ** 2 + 3 * mm.n)), msg, 300)
    assert rc == -1 and msg.value.decode().startswith(text), msg.value


def test_tables_take_the_c_core_where_the_kernel_is_loaded(lib, case):
    """With the kernel's library loaded, Tables' decisions and block arrays are the C table core's
    (kernel.TableCore): equal to this library's ge_tables_init / ge_tables_block bit for bit (the same
    source, _kernel/exact_step.c, built with the same arithmetic flags: -ffp-contract=off, no fast-math,
    so the same IEEE operations in the same order), and within the rounding bounds above of the numpy
    definition (test_blocks_equal_the_python_within_their_rounding)."""
    from gearte_physics import kernel

    if kernel.LIB is None:
        pytest.skip(f"the kernel's library is not loaded ({kernel.STATUS})")
    name, mm, _t, info, scale, msg, rc, coef, mats, keep, direction = case
    config = CASES[name][1]
    t = Tables(mm, H, direction=direction, config=config)
    assert t._core is not None, name
    assert np.array_equal(t.state_scale, scale) and t.omega_max == info.omega_max, name
    assert t.taylor_ok == bool(info.taylor_ok) and t._nt == info.nt and t.single_exponential == bool(info.same)
    n = mm.n
    blocks = _C_blocks(lib, case, t)
    for g in t.blocks[:2]:
        a, b, A, Rs, Re, T_stack, Phi = blocks(g)
        assert np.array_equal(A[a:b], t.A[a:b]), (name, g)
        assert np.array_equal(Rs.reshape(NB * n, n), t.R_start[g]) and np.array_equal(Re.reshape(NB * n, n), t.R_end[g])
        if info.nt:
            assert np.array_equal(T_stack[a:b].reshape(b - a, info.nt * n, n), t.T_stack[a:b]), (name, g)
        for lv in range(1, N_LEVELS):
            assert np.array_equal(Phi[lv][a:b], t.Phi[lv][a:b]), (name, g, lv)
