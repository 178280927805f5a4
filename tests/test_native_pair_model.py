"""GearPair's model from the FMU's parameter values in C (gearte_native/GearPair/pair_model.c, presets.c)
against the pythonfmu slave's setup: the effective preset, the fault, the tip relief, from_preset's
parameters, and everything MeshModel holds (segments, slots, corner and relief flags, node grid, slot
terms, node coefficients of every contact configuration 0..15 and the back flank, k_mean, beta, the
system matrices) and every array of the kernel's struct (kernel.ModelKernel).

The Python side is the slave itself (``gearte_build/slaves/GearPair.py``, instantiated in-process), its
``setup`` run with the simulator replaced by a stub that keeps the GearPairParameters (the model is
``params.model``; no transition tables are built).

Tolerances from the numerics. The C does the Python's operations in the same order (``-ffp-contract=off``)
on its own geometry and mesh stiffness, which equal the Python's to 1e-12 relative (their tests;
observed 7e-16), and on its own libm calls (tan, the stiffness's trigonometry). So:

- flags, counts, indices (segments' slots, corner, gap branch, nominal, has_k, node offsets, relief
  flags) are equal;
- angles (segment bounds, node grid, P, D, the pitch crossing, relief ages) agree to
  ``DELTA_GEO |x|``-relative rounding of the geometry's 1e-12 bound: ``|d| <= DELTA_GEO * 2 pi``;
- stiffness values (slot terms, node coefficients: sums of at most four pair stiffnesses interpolated
  between two samples each, with weights in [0, 1] of the node's place) agree to ``4 DELTA_K max|k|`` of
  the stiffness's 1e-12 relative bound (a linear interpolant's value moves by at most the largest change
  of its two ends, three terms of the sum at a node, with the slope through the node grid's angle error),
  times the friction arms (``loa_length``) for the moments;
- k_mean, beta and the matrices built from them (``AK .. Afg`` carry ``beta`` in ``w``) agree to
  ``DELTA_K`` relative (a mean of values each within it), beta to half of it (a square root);
- the error table's cubics within the bound of tests/test_native_specimens.py (2 cond(V) eps 63 of the
  largest error), the corner tables within tests/test_native_gaps.py's (1e-15 m, Markov's inequality for
  the derivatives).

Observed: the node grid, a broken tooth's kink phi_x, the slot stiffnesses, the matrices, the error table
and the corner and gap tables bit-identical (the corner gap's interpolant is one C code,
_kernel/corner_gap.c; the error table's inverse the same elimination in both).

Refusals: the C's message equals the Python setup's text for a hostile
list of values (out of range, NaN, combinations the geometry, the fault grammar, the tip relief or the
parameter set refuse); the FMI layer's own range check (check_parameters, fmu.c) precedes both and is
not this module's.
"""

import ctypes
import importlib.util
import math
import platform

import numpy as np
import pytest

import gearte_native
from gearte_build.build import SLAVE_SRC, package_dir
from gearte_physics import kernel as K
from gearte_physics.contact import BACK

from test_native_stiffness import LIB_PATH

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                                reason="the committed test library is a linux x86_64 build")
f64p = ctypes.POINTER(ctypes.c_double)
i64p = ctypes.POINTER(ctypes.c_int64)
EPS = np.finfo(float).eps
DELTA_GEO = 1e-12          # the C geometry's documented bound (tests/test_native_stiffness.py)
DELTA_K = 1e-12            # the C mesh stiffness's documented bound (tests/test_native_stiffness.py)
OMEGA_LIMIT, THETA_LIMIT = 1e4, 1e9

_D, _I, _S = ctypes.c_double, ctypes.c_int, ctypes.c_char_p
#: GpSettings (pair_model.h), field by field
SETTINGS = ([("preset", _S), ("preset_id", _I), ("fault", _S), ("fault_class", _I), ("fault_severity", _D),
             ("fault_tooth", _I), ("omega_in_start", _D), ("mu", _D), ("zeta_mesh", _D), ("points_per_mesh", _I)]
            + [(n, _D) for n in ("runout_p", "runout_phase_p", "runout_g", "runout_phase_g", "module")]
            + [("z_p", _I), ("z_g", _I)]
            + [(n, _D) for n in ("pressure_angle", "addendum_coef", "clearance_coef", "width_p", "width_g",
                                 "bore_radius_p", "bore_radius_g", "E", "nu", "density", "I_p", "I_g", "m_p", "m_g",
                                 "k_bearing", "c_bearing", "J_shaft_in", "J_shaft_out", "backlash", "k_shaft_in",
                                 "k_shaft_out", "tip_relief_p", "tip_relief_length_p", "tip_relief_g",
                                 "tip_relief_length_g")]
            + [(n, _I) for n in ("tip_relief_shape", "accuracy_grade", "pinion_specimen", "gear_specimen",
                                 "housing")]
            + [("housing_modes", _S), ("mounting", _I)])


class GpSettings(ctypes.Structure):
    _fields_ = SETTINGS


class GpInfo(ctypes.Structure):
    _fields_ = ([("preset_name", _S), ("z1", _I), ("z2", _I), ("points_per_mesh", _I)]
                + [(n, _D) for n in ("Rb1", "Rb2", "loa_length", "P", "D", "dphi", "s_A", "s_pitch", "phi_pitch",
                                     "mp", "mg", "Ip", "Ig", "kp", "kg", "cp", "cg", "mu", "me", "k_mean", "beta",
                                     "backlash", "zeta_mesh", "runout_p", "runout_g", "runout_ph_p", "runout_ph_g")]
                + [(n, _I) for n in ("has_runout", "has_sources", "extended", "flex_in", "flex_out")]
                + [(n, _D) for n in ("k_shaft_in", "c_shaft_in", "J_shaft_in", "k_shaft_out", "c_shaft_out",
                                     "J_shaft_out")]
                + [("n_seg", _I), ("seg_per_period", _I), ("n_nodes", ctypes.c_size_t), ("n_relief", _I),
                   ("relief", _D * 8), ("n_broken", _I), ("broken", _I * 16), ("housing", _I)])


class GmLayout(ctypes.Structure):
    _fields_ = [(s, _I) for s in ("n", "a_in", "va_in", "a_out", "va_out", "w0", "n_obs", "n_obs_out", "two_way")]


MATRICES = ("A0", "AK", "Af", "Afp", "Afg", "C_bearing", "C_obs", "seat_rows", "m_row", "md_row", "w_row", "scale")


class GmMatrices(ctypes.Structure):
    _fields_ = [(s, f64p) for s in MATRICES] + [("beta_s", _D)]


@pytest.fixture(scope="module")
def lib():
    lib = ctypes.CDLL(str(LIB_PATH))
    lib.gp_model_new.restype = ctypes.c_void_p
    lib.gp_model_new.argtypes = [ctypes.POINTER(GpSettings), _D, _D, ctypes.c_char_p, ctypes.c_size_t]
    lib.gp_model_free.argtypes = [ctypes.c_void_p]
    for name, t in (("gp_info", GpInfo), ("gp_kernel_model", K._Model), ("gp_layout", GmLayout),
                    ("gp_matrices", GmMatrices)):
        getattr(lib, name).restype = ctypes.POINTER(t)
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    lib.gp_node_coefficients.argtypes = [ctypes.c_void_p, _I] + [ctypes.POINTER(f64p)] * 4
    lib.gp_slot_terms.argtypes = [ctypes.c_void_p, _I] + [ctypes.POINTER(f64p)] * 4
    lib.gp_slot_terms.restype = None
    lib.gp_seg_b.restype = f64p
    lib.gp_seg_b.argtypes = [ctypes.c_void_p]
    lib.gp_seg_relief.restype = i64p
    lib.gp_seg_relief.argtypes = [ctypes.c_void_p]
    lib.gp_coefficients.argtypes = [ctypes.c_void_p, _I, _D, _I, f64p]
    lib.gp_pair_stiffness_slope.argtypes = [ctypes.c_void_p, _I, _D, f64p, f64p]
    lib.gp_check_stiff.argtypes = [ctypes.c_void_p, _D, ctypes.c_char_p, ctypes.c_size_t]
    lib.gp_stiff_problem.argtypes = [ctypes.c_void_p, _D, _I, _I, ctypes.c_char_p, ctypes.c_size_t]
    lib.gp_segment_of.restype = _I
    lib.gp_segment_of.argtypes = [ctypes.c_void_p, _D]
    return lib


@pytest.fixture(scope="module")
def slave_module():
    spec = importlib.util.spec_from_file_location("GearPair_for_native_test", SLAVE_SRC / "GearPair.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _StubSimulator:
    """What setup needs of GearPairSimulator (the tables are not this module's)."""

    def __init__(self, params):
        self.params = params

    def initialise(self, *args):
        pass

    def output_values(self):
        return [0.0] * 27


@pytest.fixture(scope="module")
def slave(slave_module):
    s = slave_module.GearPair(instance_name="native-pair-model", resources=str(package_dir("gearte_physics").parent),
                              visible=False, fmi2_status_protocol=1)
    return s


@pytest.fixture(scope="module")
def starts(slave):
    return {n: slave.__dict__[n] for n in slave._params}


def python_model(slave_module, slave, starts, values, monkeypatch):
    """(params, None) from the slave's setup with ``values`` over the starts, or (None, message)."""
    made = {}

    def shared(dyn, key, make_params):
        made["params"] = make_params()
        return _StubSimulator(made["params"])

    monkeypatch.setattr(slave_module, "_shared_model", shared)
    slave.__dict__.update(starts)
    slave.__dict__.update(values)
    try:
        slave.setup()
    except ValueError as e:
        return None, str(e)
    return made["params"], None


def c_settings(starts, values):
    v = dict(starts, **values)
    keep = []
    kw = {}
    for name, t in SETTINGS:
        x = v[name]
        if t is _S:
            b = x.encode() if isinstance(x, str) else x
            keep.append(b)
            kw[name] = b
        else:
            kw[name] = x
    return GpSettings(**kw), keep


def c_model(lib, starts, values):
    s, keep = c_settings(starts, values)
    msg = ctypes.create_string_buffer(4096)
    m = lib.gp_model_new(ctypes.byref(s), OMEGA_LIMIT, THETA_LIMIT, msg, 4096)
    return m, msg.value.decode()


def _a(ptr, n, dtype=float):
    return np.ctypeslib.as_array(ptr, shape=(n,)).astype(dtype) if n else np.zeros(0, dtype)


def _bits(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} {b.shape}"
    bad = ~((a == b) | (np.isnan(a) & np.isnan(b)))
    assert not bad.any(), f"{what}: {int(bad.sum())} differ, first at {np.argwhere(bad)[0]}: {a[bad][0]!r} vs {b[bad][0]!r}"


def _close(a, b, tol, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} {b.shape}"
    d = float(np.max(np.abs(a - b))) if a.size else 0.0
    assert d <= tol, f"{what}: largest difference {d:.3g} > {tol:.3g}"
    return d


def compare(lib, m, params):
    """Every value of the C model against the Python's (the bounds of the module docstring)."""
    mm = params.model
    mk = K.ModelKernel(mm, OMEGA_LIMIT, THETA_LIMIT)
    pk, ck = mk.struct, lib.gp_kernel_model(m).contents
    info = lib.gp_info(m).contents
    n, n_seg = mm.n, mm.n_seg
    two_pi = 2.0 * math.pi
    ang = DELTA_GEO * two_pi
    kmax = max(float(np.max(np.abs(np.asarray(params.stiffness.k_pair_N_per_m)))), 1.0)
    ktol = 4.0 * DELTA_K * kmax
    # ---- integers and flags: equal ----
    for f in ("n", "n_seg", "z1", "n_err", "has_sources", "extended", "has_runout", "has_gap", "flex_in", "flex_out",
              "a_in", "va_in", "a_out", "va_out", "has_obs", "corner_n", "n_relief"):
        assert getattr(ck, f) == getattr(pk, f), f
    for f, cnt in (("seg_n", n_seg), ("seg_slots", 4 * n_seg), ("seg_has_k", 4 * n_seg), ("seg_corner", n_seg),
                   ("seg_gap", n_seg), ("nominal", n_seg), ("node_off", n_seg + 1)):
        _bits(_a(ctypes.cast(getattr(ck, f), i64p), cnt, np.int64),
              _a(ctypes.cast(getattr(pk, f), i64p), cnt, np.int64), f)
    _bits(_a(lib.gp_seg_relief(m), n_seg, np.int64), np.array(mm.seg_relief, dtype=np.int64), "seg_relief")
    assert info.seg_per_period == mm.seg_per_period and info.n_nodes == sum(len(x) for x in mm.node_phi)
    assert info.extended == int(mm.extended) and info.flex_in == int(mm.flex_in)
    # ---- scalars ----
    for f, tol in (("Rb1", DELTA_GEO), ("Rb2", DELTA_GEO), ("P", DELTA_GEO), ("D", DELTA_GEO), ("mp", DELTA_GEO),
                   ("mg", DELTA_GEO), ("kp", 0), ("cp", 0), ("kg", 0), ("cg", 0), ("mu", 0), ("backlash", DELTA_GEO),
                   ("beta", DELTA_K), ("runout_p", 0), ("runout_g", 0), ("runout_ph_p", 0), ("runout_ph_g", 0),
                   ("two_pi", 0), ("omega_limit", 0), ("theta_limit", 0), ("corner_span", DELTA_GEO),
                   ("corner_dx", DELTA_GEO), ("corner_inv_dx", DELTA_GEO)):
        a, b = getattr(ck, f), getattr(pk, f)
        assert abs(a - b) <= tol * abs(b), (f, a, b)
    for f, py, tol in (("s_A", mm.s_A, DELTA_GEO), ("s_pitch", mm.s_pitch, DELTA_GEO),
                       ("phi_pitch", mm.phi_pitch, 1e3 * DELTA_GEO), ("k_mean", mm.k_mean, DELTA_K),
                       ("me", mm.me, DELTA_GEO), ("Ip", mm.Ip, DELTA_GEO), ("Ig", mm.Ig, DELTA_GEO),
                       ("loa_length", mm.loa_length, DELTA_GEO), ("dphi", mm.dphi, DELTA_GEO)):
        assert abs(getattr(info, f) - py) <= tol * abs(py), (f, getattr(info, f), py)
    # ---- angles ----
    for f, cnt in (("seg_a", n_seg), ("seg_start", n_seg), ("seg_end", n_seg)):
        _close(_a(ctypes.cast(getattr(ck, f), f64p), cnt), _a(ctypes.cast(getattr(pk, f), f64p), cnt), ang, f)
    _close(_a(lib.gp_seg_b(m), n_seg), [sg[2] for sg in mm.segments], ang, "seg_b")
    tot = int(info.n_nodes)
    _close(_a(ctypes.cast(ck.node_phi, f64p), tot), np.concatenate(mm.node_phi), ang, "node_phi")
    rel = np.asarray(mm._relief or np.zeros((0, 4)), dtype=float).reshape(-1)
    crel = _a(ctypes.cast(ck.relief, f64p), rel.size)
    if rel.size:      # (a0 rad, q 1/rad, C m, parabolic): a0 from P, D and the length, q = Rb1 / L
        _close(crel, rel, 1e3 * DELTA_GEO * np.max(np.abs(rel[1::4])), "relief")
        _bits(crel[2::4], rel[2::4], "relief amounts")
        _bits(crel[3::4], rel[3::4], "relief shapes")
    # ---- stiffness ----
    _close(_a(ctypes.cast(ck.slot_k, f64p), 4 * tot), _a(ctypes.cast(pk.slot_k, f64p), 4 * tot), ktol, "slot_k")
    arms = max(mm.loa_length, 1.0)
    for slot in range(4):
        ptrs = [f64p() for _ in range(4)]
        lib.gp_slot_terms(m, slot, *[ctypes.byref(p) for p in ptrs])
        c_terms = [_a(p, tot) for p in ptrs]
        for t in range(4):
            py = np.concatenate([sl[slot][t] if sl[slot] is not None else np.zeros(len(x))
                                 for sl, x in zip(mm.node_slot, mm.node_phi)])
            _close(c_terms[t], py, ktol * (arms if t >= 2 else 1.0), f"slot {slot} term {t}")
    for config in list(range(16)) + [BACK]:
        ptrs = [f64p() for _ in range(4)]
        assert lib.gp_node_coefficients(m, 16 if config == BACK else config, *[ctypes.byref(p) for p in ptrs]) == 0
        py = mm.node_coefficients(config)
        for t in range(4):
            _close(_a(ptrs[t], tot), np.concatenate([c[t] for c in py]), ktol * (arms if t >= 2 else 1.0),
                   f"node coefficients config {config} term {t}")
    assert lib.gp_node_coefficients(m, 17, *[ctypes.byref(f64p()) for _ in range(4)]) == -1
    # ---- error table, corner and gap tables ----
    # a gap is a difference of flank values of order Rb, ~10 ulp(Rb) each (tests/test_native_gaps.py:
    # 1e-15 m for its gears; the FMU's out-of-range geometries of the random sets scale it)
    gap_abs = max(1e-15, 20.0 * EPS * max(mm.Rb1, mm.Rb2))
    if mm._err_coef is not None:
        py = np.asarray(mm._err_coef, dtype=float)
        c = _a(ctypes.cast(ck.err_coef, f64p), py.size).reshape(py.shape)
        P = mm.P
        scaled = lambda x: x * P ** np.arange(4)    # noqa: E731  (coefficients in u / P)
        er = mm.errors
        emax = np.max(np.abs(er.evaluate(np.linspace(0.0, er.n_cycles * P, 20001))[0]))
        from gearte_physics import pair_errors as PE
        nodes = PE._CHEB_NODES
        vander = (nodes * P)[:, None] ** np.arange(4)[None, :]
        weights = np.abs(np.linalg.inv(nodes[:, None] ** np.arange(4)[None, :])).sum(axis=1).max()
        tol = 2.0 * np.linalg.cond(vander) * EPS * weights * emax
        _close(scaled(c), scaled(py), tol, "err_coef")
    if mm.corner is not None:
        cn = int(pk.corner_n) + 1
        rows = [mm.corner.tab["leave"][i] for i in range(3)] + [mm.corner.tab["enter"][i] for i in range(3)]
        c = _a(ctypes.cast(ck.corner, f64p), 6 * cn).reshape(6, cn)
        for r in range(6):
            k = r % 3
            tol = gap_abs * (2.0 * 48 ** 2 / mm.corner.span) ** k    # tests/test_native_gaps.py's bound
            _close(c[r], rows[r], tol, f"corner row {r}")
    assert ck.gap_n == pk.gap_n
    if mm.gap is not None:
        gp = mm.gap
        for f in ("gap_P", "gap_D", "gap_W", "gap_dx", "gap_inv_dx"):
            assert abs(getattr(ck, f) - getattr(pk, f)) <= DELTA_GEO * abs(getattr(pk, f)), f
        ng = int(pk.gap_n) + 1
        rows = [gp.tab[1][i] for i in range(3)] + [gp.tab[2][i] for i in range(3)]
        c = _a(ctypes.cast(ck.gap, f64p), 6 * ng).reshape(6, ng)
        for r in range(6):
            tol = gap_abs * (2.0 * 32 ** 2 / gp.W) ** (r % 3)    # tests/test_native_gaps.py's bound
            _close(c[r], rows[r], tol, f"gap row {r}")
    # ---- system matrices ----
    lay = lib.gp_layout(m).contents
    mats = lib.gp_matrices(m).contents
    assert lay.n == n and lay.w0 == mm.W0 and lay.n_obs == mm.n_obs
    blas = np.zeros((n, n))     # numpy's BLAS sums B_h C_b in the two-way seat columns (module docstring)
    if mm.n_obs:
        Bh = np.asarray(params.observer[1], dtype=float)
        blas[mm.W0:mm.W0 + mm.n_obs] = 9.0 * EPS * (np.abs(Bh) @ np.abs(mm.C_bearing)) + 2.0 * EPS * np.abs(
            mm.A0[mm.W0:mm.W0 + mm.n_obs])
    rel = 4.0 * (DELTA_GEO + DELTA_K)     # the geometry's and stiffness's bounds through a product (beta in w)
    for name, py in (("A0", mm.A0), ("AK", mm.AK), ("Af", mm.Af), ("Afp", mm.Afp), ("Afg", mm.Afg),
                     ("C_bearing", mm.C_bearing), ("m_row", mm.m_row), ("md_row", mm.md_row), ("w_row", mm.w_row),
                     ("seat_rows", mm.seat_rows)) + ((("C_obs", mm.C_obs),) if mm.n_obs else ()):
        py = np.asarray(py, dtype=float)
        c = _a(getattr(mats, name), py.size).reshape(py.shape)
        tol = rel * np.abs(py) + (blas if name == "A0" else 0.0)
        worst = np.max(np.abs(c - py) - tol)
        assert worst <= 0.0, f"{name}: beyond the bound by {worst:.3g} (largest difference {np.max(np.abs(c - py)):.3g})"
    _close(_a(ctypes.cast(ck.c_obs, f64p), n), mm.C_obs[0] if mm.n_obs else np.zeros(n), 0.0, "c_obs")
    sc = _a(mats.scale, n)
    assert np.all(np.abs(sc - mm.scale) <= 4.0 * (DELTA_GEO + DELTA_K) * np.abs(mm.scale)), "scale"
    _close(_a(ctypes.cast(ck.c_bear, f64p), 4 * n), np.asarray(mm.C_bearing).reshape(-1), 0.0, "c_bear")
    # the state scaling (MeshModel.scale: x0, Rb1, k_mean and sqrt(k_mean / me) multiplied, the chain's
    # powers of two): each entry within its factors' bounds, a few roundings apart (it changes the kernel's
    # exact exponentials by rounding only: a similarity transform)
    cs, ps = _a(ctypes.cast(ck.scale, f64p), n), _a(ctypes.cast(pk.scale, f64p), n)
    assert np.all(np.abs(cs - ps) <= 4.0 * (DELTA_K + DELTA_GEO) * np.abs(ps)), ("scale", cs, ps)
    # ---- segment_of ----
    for th in np.linspace(-7.0, 13.0, 97):
        assert lib.gp_segment_of(m, th) == mm.segment_of(th), th
    return mm


PRESETS = ("rig", "table2")
FAULTS = {   # (String fault) or (fault_class, severity, tooth): both forms, every kind
    "healthy": dict(fault="healthy"),
    "crack": dict(fault="crack:50@3"),
    "pitting": dict(fault="pitting:50@7"),
    "broken": dict(fault="broken@2"),
    "double-crack": dict(fault_class=5, fault_severity=30.0, fault_tooth=1),
}
EXTRAS = {
    "plain": dict(),
    "relief": dict(tip_relief_p=10e-6, tip_relief_g=5e-6),
    "friction": dict(mu=0.08),
    "shafts": "flexible",
    "relief, friction, shafts": "all",
}


def _extras(preset, key):
    v = EXTRAS[key]
    shafts = dict(k_shaft_in=2e4, J_shaft_in=2e-3, k_shaft_out=3e4, J_shaft_out=5e-3)
    if preset == "rig":
        shafts_off = dict(k_shaft_in=0.0, k_shaft_out=0.0)
    if v == "flexible":
        return shafts if preset == "table2" else {}
    if v == "all":
        return dict(EXTRAS["relief"], **EXTRAS["friction"], **(shafts if preset == "table2" else {}),
                    tip_relief_length_p=1.5e-3, tip_relief_shape=1)
    return dict(v, **(shafts_off if preset == "rig" else {}))


@pytest.mark.parametrize("extra", list(EXTRAS))
@pytest.mark.parametrize("grade", [0, 3, 7])
@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("preset", PRESETS)
def test_the_model_equals_the_pythons(lib, slave_module, slave, starts, monkeypatch, preset, fault, grade, extra):
    values = dict(preset=preset, accuracy_grade=grade, pinion_specimen=3, gear_specimen=5, mounting=2,
                  points_per_mesh=40, **FAULTS[fault], **_extras(preset, extra))
    params, why = python_model(slave_module, slave, starts, values, monkeypatch)
    assert why is None, why
    m, msg = c_model(lib, starts, values)
    assert m, msg
    try:
        mm = compare(lib, m, params)
        assert mm.n_seg == mm.z1 * mm.seg_per_period
    finally:
        lib.gp_model_free(m)


NAN = float("nan")
#: hostile values over the starts (preset table2 unless given): (label, values)
HOSTILE = [
    ("unknown preset", dict(preset="xyz")),
    ("empty preset", dict(preset="")),
    ("preset with a quote", dict(preset="ri'g")),
    ("preset with a space", dict(preset="rig ")),
    ("preset_id 2 = rig", dict(preset="xyz", preset_id=2)),
    ("module NaN", dict(module=NAN)),
    ("module large for the bores", dict(module=0.05, preset="rig")),
    ("undercut", dict(z_p=18, addendum_coef=1.1, pressure_angle=0.34)),
    ("bore above the root", dict(bore_radius_p=0.4)),
    ("gear bore above the root", dict(preset="rig", bore_radius_g=0.4)),
    ("contact ratio", dict(z_p=200, z_g=1000, addendum_coef=1.1, pressure_angle=0.34)),
    ("width NaN", dict(width_g=NAN)),
    ("E NaN", dict(E=NAN)),
    ("nu out", dict(nu=0.5)),
    ("density NaN", dict(density=NAN, preset="rig")),
    ("negative inertia", dict(I_p=-1.0)),
    ("infinite mass", dict(m_p=float("inf"))),
    ("points_per_mesh low", dict(points_per_mesh=5)),
    ("points_per_mesh high", dict(points_per_mesh=3000)),
    ("mu 1", dict(mu=1.0)),
    ("mu NaN", dict(mu=NAN)),
    ("mu 0.995 (the physics accepts)", dict(mu=0.995, points_per_mesh=20)),
    ("zeta 3", dict(zeta_mesh=3.0)),
    ("runout 2 mm", dict(runout_p=2e-3)),
    ("runout phase NaN", dict(runout_phase_g=NAN)),
    ("backlash 0.5 m", dict(backlash=0.5)),
    ("flexible shaft without its inertia", dict(k_shaft_in=1e3)),
    ("pinion bore beyond its root circle", dict(bore_radius_p=0.4)),
    ("gear bore beyond its root circle", dict(bore_radius_g=0.39)),
    ("pinion teeth undercut", dict(pressure_angle=0.34, addendum_coef=1.1)),
    ("module too small for the gear's bore", dict(module=1.5e-3, bore_radius_g=0.1)),
    ("flexible output shaft without its inertia", dict(k_shaft_out=1e3)),
    ("shaft stiffness NaN", dict(k_shaft_in=NAN)),
    ("crack 150 %", dict(fault="crack:150")),
    ("crack text", dict(fault="crack:abc")),
    ("pitting 40", dict(fault="pitting:40")),
    ("tooth 99", dict(fault="broken@99")),
    ("tooth -1", dict(fault="crack:10@-1")),
    ("bare crack on table2", dict(fault="crack")),
    ("JSON fault (not native)", dict(fault='{"faults": [{"kind": "broken", "tooth": 1}]}')),
    ("control characters", dict(fault="crack:\t5\n")),
    ("unknown word", dict(fault="wear:10")),
    ("class crack severity 0 on table2", dict(fault_class=2)),
    ("class crack severity 0 on rig (physical)", dict(fault_class=2, preset="rig", points_per_mesh=20)),
    ("class broken severity 5", dict(fault_class=4, fault_severity=5.0)),
    ("class crack tooth 60", dict(fault_class=2, fault_severity=10.0, fault_tooth=60)),
    ("class crack tooth -1", dict(fault_class=2, fault_severity=10.0, fault_tooth=-1)),
    ("class with a String fault", dict(fault_class=2, fault_severity=10.0, fault="crack")),
    ("class pitting 40", dict(fault_class=3, fault_severity=40.0)),
    ("class crack 12.345678901", dict(fault_class=2, fault_severity=12.345678901, points_per_mesh=20)),
    ("class crack severity NaN", dict(fault_class=2, fault_severity=NAN)),
    ("class healthy, tooth ignored", dict(fault_class=1, fault_tooth=999, points_per_mesh=20)),
    ("class healthy, fault ' HEALTHY '", dict(fault_class=1, fault=" HEALTHY ", points_per_mesh=20)),
    ("relief below its minimum", dict(tip_relief_p=5e-13)),
    ("relief above its maximum", dict(tip_relief_g=2e-4)),
    ("relief NaN", dict(tip_relief_p=NAN)),
    ("relief length beyond the path", dict(tip_relief_p=10e-6, tip_relief_length_p=0.4)),
    ("relief too steep", dict(tip_relief_p=10e-6, tip_relief_length_p=1e-5)),
    ("long parabolic relief too steep", dict(preset="rig", tip_relief_g=1e-4, tip_relief_shape=1)),
    ("long relief too steep", dict(preset="rig", tip_relief_p=1e-4, tip_relief_length_p=0.0, tip_relief_g=0.0)),
    ("a length without relief", dict(tip_relief_length_g=0.4, points_per_mesh=20)),
    ("grade 13", dict(accuracy_grade=13)),
    ("grade -1", dict(accuracy_grade=-1)),
    ("specimen -1", dict(accuracy_grade=5, pinion_specimen=-1)),
    ("mounting -1", dict(accuracy_grade=5, mounting=-1)),
    ("ISO scope: a 50 m gear", dict(module=0.05, z_g=1000, bore_radius_g=0.3, bore_radius_p=0.3, accuracy_grade=5)),
    ("shape 2", dict(tip_relief_shape=2)),
    ("negative relief length", dict(tip_relief_p=10e-6, tip_relief_length_p=-1.0)),
    ("negative length without relief", dict(tip_relief_length_g=-1e-3)),
    ("relief length NaN", dict(tip_relief_g=5e-6, tip_relief_length_g=NAN)),
    ("points_per_mesh 8", dict(points_per_mesh=8, fault="broken@4", accuracy_grade=4)),
    ("points_per_mesh 2000", dict(points_per_mesh=2000, preset="rig", fault="pitting@2", mu=0.3)),
    ("the declared ends of the geometry", dict(module=1.5e-3, z_p=200, z_g=1000, pressure_angle=0.4363,
                                               addendum_coef=0.8, clearance_coef=0.5, width_p=1.0, width_g=1e-4,
                                               bore_radius_p=3e-3, bore_radius_g=0.4, points_per_mesh=8)),
    ("another geometry and material", dict(preset="rig", module=2e-3, z_p=23, z_g=61, E=1e9, nu=0.49, density=500.0,
                                           points_per_mesh=16, fault="crack:40@22", accuracy_grade=12)),
    ("the inertial ends", dict(I_p=1e-7, I_g=100.0, m_p=1e-3, m_g=1e4, k_bearing=1e5, c_bearing=1e7, points_per_mesh=8)),
    ("housing modes text", dict(housing_modes="f=1200")),
    ("housing modes text, housing off", dict(housing=0, housing_modes="f=abc")),
    ("housing modes with a soft seat", dict(housing=1, k_bearing=1e11)),
    ("housing modes with a soft seat, housing off", dict(k_bearing=1e11)),
    ("class healthy, fault with Unicode spaces", dict(fault_class=1, fault="\u00a0healthy\u2003", points_per_mesh=20)),
    ("class healthy, fault with a zero-width space", dict(fault_class=1, fault="healthy\u200b")),
    ("long fault text", dict(fault="x" * 3000)),
    ("long fault text after a valid one", dict(fault="crack:50" + " " * 2100 + "x")),
    ("long fault text, class form", dict(fault_class=2, fault_severity=10.0, fault="crack" * 600)),
    ("long preset text", dict(preset="p" * 3000)),
]


@pytest.mark.parametrize("label", [h[0] for h in HOSTILE])
def test_refusals_equal_the_pythons(lib, slave_module, slave, starts, monkeypatch, label):
    """The C refuses what the slave's setup refuses, with its text; what it accepts, the C builds equal."""
    values = dict(HOSTILE)[label]
    try:
        params, why = python_model(slave_module, slave, starts, values, monkeypatch)
    except Exception as e:     # not a ValueError (e.g. an IndexError): the C must refuse, naming the parameter
        params, why = None, f"<{type(e).__name__}: {e}>"
    m, msg = c_model(lib, starts, values)
    try:
        if params is None:
            assert not m, f"the C accepts what the Python refuses: {why}"
            if "(not native)" in label:     # a form the C does not offer: refused, saying so
                assert "natively" in msg and msg.startswith("parameter "), msg
            elif why.startswith("<"):
                assert msg.startswith("parameter "), msg
            elif label.startswith("long ") and " text" in label:
                # a long text: both cut it, each at its own buffer (the C with "...")
                assert msg[:200] == why[:200] and "..." in msg, (msg[:300], why[:300])
            else:
                assert msg == why
        else:
            assert m, f"the C refuses what the Python accepts: {msg}"
            compare(lib, m, params)
    finally:
        if m:
            lib.gp_model_free(m)


#: refusals of a value a parameter sets, in the FMU's terms: the parameter named, not the physics' field
#: (inertia_shaft_in_kgm2, the gear geometry's bore_radius_m, teeth)
NAMED_BY_PARAMETER = {
    "flexible shaft without its inertia": "parameter J_shaft_in must be a finite number > 0",
    "flexible output shaft without its inertia": "parameter J_shaft_out must be a finite number > 0",
    "pinion bore beyond its root circle": "invalid: parameter bore_radius_p must be in (0, ",
    "gear bore beyond its root circle": "invalid: parameter bore_radius_g must be in (0, ",
    "module too small for the gear's bore": "invalid: parameter bore_radius_g must be in (0, ",
    "pinion teeth undercut": "invalid: parameter z_p must be an integer >= 20",
}


@pytest.mark.parametrize("label", sorted(NAMED_BY_PARAMETER))
def test_refusals_name_the_fmu_parameter(slave_module, slave, starts, monkeypatch, label):
    """The slave's refusal names the FMU parameter that set the refused value (the C's text equals it:
    test_refusals_equal_the_pythons)."""
    params, why = python_model(slave_module, slave, starts, dict(HOSTILE)[label], monkeypatch)
    assert params is None and NAMED_BY_PARAMETER[label] in why, why
    assert "_kgm2" not in why and "bore_radius_m" not in why and "teeth must" not in why, why


def test_settings_have_one_field_per_fmu_parameter(starts):
    """GpSettings names every parameter of the slave as the variable is named, and nothing else."""
    assert sorted(n for n, _t in SETTINGS) == sorted(starts)
    kinds = {str: _S, int: _I, float: _D}
    assert all(kinds[type(starts[n])] is t for n, t in SETTINGS), "a field's C type is not its variable's"


def test_presets_constants_are_generated_from_the_python():
    from gearte_native.codegen import presets_constants_header

    path = gearte_native.HERE / "GearPair" / "presets_constants.h"
    assert path.read_text() == presets_constants_header(), "run bash fmu_src/gearte_native/build.sh"


@pytest.mark.parametrize("preset", PRESETS)
def test_the_fmu_defaults_equal_the_pythons(lib, slave_module, slave, starts, monkeypatch, preset):
    """The starts themselves (100 points per mesh), and the preset's grade with friction and both reliefs."""
    for values in (dict(preset=preset), dict(preset=preset, accuracy_grade=6, mu=0.05, tip_relief_p=4e-6,
                                             tip_relief_g=4e-6, fault="broken@7", runout_p=2e-5, runout_g=1e-5)):
        params, why = python_model(slave_module, slave, starts, values, monkeypatch)
        assert why is None, why
        m, msg = c_model(lib, starts, values)
        assert m, msg
        try:
            compare(lib, m, params)
        finally:
            lib.gp_model_free(m)


@pytest.mark.parametrize("values", [
    dict(housing=1), dict(housing=2, preset="rig", fault="broken@3", accuracy_grade=7),
    dict(housing=1, preset="table2", fault="crack:50", mu=0.1, k_shaft_in=2e4, J_shaft_in=2e-3, tip_relief_p=8e-6),
    dict(housing=2, housing_modes="f=1500 zeta=0.03 m=4 seats=1,0.5,0.2,0.1 sensor=1; f=3100 zeta=0.02 m=2 "
                                  "seats=0.2,1,0.1,0.3 sensor=-0.5")])
def test_the_housing_chain_equals_the_pythons(lib, slave_module, slave, starts, monkeypatch, values):
    """The two-way and one-way chains (housing.c) in the model: A0's chain rows within BLAS's bound."""
    values = dict(values, points_per_mesh=30)
    params, why = python_model(slave_module, slave, starts, values, monkeypatch)
    assert why is None, why
    m, msg = c_model(lib, starts, values)
    assert m, msg
    try:
        mm = compare(lib, m, params)
        assert mm.n_obs > 0 and mm.two_way == (values["housing"] == 1)
        assert lib.gp_layout(m).contents.two_way == int(mm.two_way)
    finally:
        lib.gp_model_free(m)


def test_models_build_in_threads_alike(lib, starts):
    """No globals: models built in parallel threads (ctypes releases the GIL) equal one built alone."""
    import threading

    values = dict(preset="rig", accuracy_grade=7, fault="crack:30@4", mu=0.1, points_per_mesh=30)
    ref, msg = c_model(lib, starts, values)
    assert ref, msg
    n_ref = lib.gp_info(ref).contents.n_nodes
    ref_k = _a(ctypes.cast(lib.gp_kernel_model(ref).contents.slot_k, f64p), 4 * n_ref).copy()
    out = []

    def work():
        m, _ = c_model(lib, starts, values)
        k = _a(ctypes.cast(lib.gp_kernel_model(m).contents.slot_k, f64p), 4 * n_ref).copy()
        lib.gp_model_free(m)
        out.append(k)

    threads = [threading.Thread(target=work) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    lib.gp_model_free(ref)
    assert len(out) == 6 and all(np.array_equal(k, ref_k) for k in out)


N_RANDOM = 150


def _random_sets(n_sets, seed):
    """Parameter sets of 1-3 parameters each at hostile or ordinary values (fixed draws)."""
    rng = np.random.default_rng(seed)
    reals = [n for n, t in SETTINGS if t is _D and n != "omega_in_start"]
    ints = ["z_p", "z_g", "fault_class", "fault_tooth", "accuracy_grade", "tip_relief_shape", "points_per_mesh",
            "pinion_specimen", "mounting", "preset_id", "housing"]
    faults = ["healthy", "crack:30@2", "pitting:80", "broken@1", "double-crack:20@3", "crack", "pitting", "x",
              "crack:0", "broken:5", "crack:50@", "@3", "crack:1e-3"]
    specials = [0.0, -1.0, NAN, float("inf"), -float("inf"), 1e-300, 1e300, 0.5, 2e-3, 1e-5, 3e-3, 1e9, 0.3]
    out = []
    for _ in range(n_sets):
        v = dict(preset=str(rng.choice(["rig", "table2"])), points_per_mesh=int(rng.choice([12, 20])))
        for _k in range(int(rng.integers(1, 4))):
            kind = rng.integers(0, 4)
            if kind == 0:
                v[str(rng.choice(reals))] = float(rng.choice(specials)) * float(rng.choice([1.0, rng.uniform(0.5, 2)]))
            elif kind == 1:
                v[str(rng.choice(ints))] = int(rng.choice([-1, 0, 1, 2, 3, 5, 7, 13, 19, 60, 250, 2500]))
            elif kind == 2:
                v["fault"] = str(rng.choice(faults))
            else:
                v["fault_severity"] = float(rng.choice([0.0, 10.0, 30.0, 50.0, 100.0, 150.0, -5.0, NAN]))
        out.append(v)
    return out


@pytest.mark.filterwarnings("ignore::RuntimeWarning")     # the Python physics on overflowing values
@pytest.mark.parametrize("block", range(4))
def test_random_parameter_sets_refused_or_built_alike(lib, slave_module, slave, starts, monkeypatch, block):
    """N_RANDOM random sets per block (fixed draws): the C refuses with the slave's text what its setup refuses
    (where the Python raises another exception, e.g. OverflowError for a module of 1e300, the C refuses too),
    and builds equal models of the rest.
    A set outside the declared ranges (refused by the FMI layer before either model, check_parameters) may
    be refused by the C where Python's setup goes on (a negative Enumeration indexes Python's tuples from
    the end; a density of 1e300 overflows the effective mass, which the C's gm_layout refuses)."""
    for values in _random_sets(N_RANDOM, 1000 + block):
        fmi = slave.check_parameters(dict(starts, **values))
        try:
            params, why = python_model(slave_module, slave, starts, values, monkeypatch)
        except Exception as e:
            params, why = None, f"<{type(e).__name__}: {e}>"
        m, msg = c_model(lib, starts, values)
        try:
            if fmi and not m:
                continue            # the C's own refusal of a set the FMI layer refuses anyway
            if params is None:
                assert not m, (values, why)
                assert why.startswith("<") or msg == why, (values, msg, why)   # <...>: Python raised no ValueError
            else:
                assert m, (values, msg)
                compare(lib, m, params)
        finally:
            if m:
                lib.gp_model_free(m)


@pytest.mark.parametrize("values", [dict(preset="rig", fault="broken@3", accuracy_grade=7, mu=0.1),
                                    dict(preset="table2", fault="crack:70@1", tip_relief_p=10e-6, mu=0.2)])
def test_interpolated_coefficients_and_pair_slopes_equal_the_pythons(lib, slave_module, slave, starts, monkeypatch,
                                                                      values):
    """MeshModel.coefficients and pair_stiffness_slope (what equilibrium_state and the excitation read)
    at random angles in and just outside each segment, every configuration: within the stiffness's bound
    (a slope: the difference of two node values over the cell, plus the cell's angle error)."""
    values = dict(values, points_per_mesh=30)
    params, why = python_model(slave_module, slave, starts, values, monkeypatch)
    assert why is None, why
    m, msg = c_model(lib, starts, values)
    assert m, msg
    try:
        mm = params.model
        rng = np.random.default_rng(7)
        kmax = float(np.max(np.asarray(params.stiffness.k_pair_N_per_m)))
        ktol = 4.0 * DELTA_K * kmax
        out = (ctypes.c_double * 4)()
        k, dk = (ctypes.c_double * 4)(), (ctypes.c_double * 4)()
        for g in range(mm.n_seg):
            _n, a, b = mm.segments[g]
            x = mm.node_phi[g]
            for phi in list(rng.uniform(a - 0.05 * (b - a), b + 0.05 * (b - a), 5)) + [a, b, float(x[1])]:
                for config in (0, 1, 3, 5, 15, BACK):
                    assert lib.gp_coefficients(m, g, phi, 16 if config == BACK else config, out) == 0
                    py = mm.coefficients(g, phi, config)
                    arms = (1.0, 1.0, max(mm.loa_length, 1.0), max(mm.loa_length, 1.0))
                    for t in range(4):
                        assert abs(out[t] - float(py[t])) <= ktol * arms[t], (g, phi, config, t, out[t], py[t])
                assert lib.gp_pair_stiffness_slope(m, g, phi, k, dk) == 0
                for slot, (pk, pdk) in enumerate(mm.pair_stiffness_slope(g, phi)):
                    cell = float(np.min(np.diff(x)))
                    assert abs(k[slot] - pk) <= 2.0 * ktol, (g, phi, slot, k[slot], pk)
                    tol = 2.0 * ktol / cell + abs(pdk) * 4.0 * DELTA_GEO * 2.0 * math.pi / cell
                    assert abs(dk[slot] - pdk) <= tol, (g, phi, slot, dk[slot], pdk)
        assert lib.gp_coefficients(m, mm.n_seg, 0.0, 0, out) == -1 and lib.gp_coefficients(m, 0, 0.0, 17, out) == -1
    finally:
        lib.gp_model_free(m)


#: the kernel struct's fields compare() checks (a field the kernel adds must be filled and compared)
COMPARED = set(("n n_seg z1 n_err has_sources extended has_runout has_gap flex_in flex_out a_in va_in a_out va_out "
                "has_obs corner_n n_relief beta backlash mu Rb1 Rb2 P D two_pi runout_p runout_g runout_ph_p "
                "runout_ph_g mp mg kp cp kg cg corner_span corner_dx corner_inv_dx omega_limit theta_limit relief "
                "seg_n seg_a seg_start seg_end seg_slots seg_has_k seg_corner seg_gap nominal node_off node_phi "
                "slot_k err_coef corner c_obs c_bear gap_n gap_P gap_D gap_W gap_dx gap_inv_dx gap scale").split())


def test_every_kernel_field_is_compared():
    assert {f for f, _t in K._Model._fields_} == COMPARED


def _python_stiff_seen(mm, h, direction, config):
    """exact_step.Tables' test on its sample of nodes: real modes below -5/h (the sample and the
    criterion of Tables.__init__, on its node blocks); True also wherever Tables builds its projection."""
    from gearte_physics.exact_step import Tables

    tab = Tables(mm, h, direction, config)
    K, Kf, Kfp, Kfg = tab._coef
    sample = np.arange(0, K.size, max(1, K.size // 16))
    lam = np.linalg.eigvals(mm.matrices(K[sample], Kf[sample], Kfp[sample], Kfg[sample]))
    seen = bool(np.any((lam.real < -5.0 / h) & (np.abs(lam.imag) < 1e-6 * np.abs(lam.real) + 1e-9)))
    assert seen or tab.stiff_S is None
    return seen


@pytest.mark.parametrize("values", [dict(preset="table2"), dict(preset="rig", mu=0.1, accuracy_grade=5, housing=1),
                                    dict(preset="table2", c_bearing=1.8e5), dict(preset="table2", zeta_mesh=2.0),
                                    dict(preset="rig", c_bearing=3e4, mu=0.2)])
def test_stiff_models_are_refused_as_not_native(lib, slave_module, slave, starts, monkeypatch, values):
    """gp_stiff_problem finds the real modes faster than 5/h where the Python's Tables sample does (its
    eigenvalues within rounding of numpy's: the cases are far from -5/h); gp_check_stiff refuses such a
    model (table2's original bearing damping 1.8e5 N s/m) with a message saying it is not native and why."""
    values = dict(values, points_per_mesh=24)
    params, why = python_model(slave_module, slave, starts, values, monkeypatch)
    assert why is None, why
    m, msg = c_model(lib, starts, values)
    assert m, msg
    try:
        mm = params.model
        buf = ctypes.create_string_buffer(2000)
        any_stiff = False
        for config in (0, 1, 2, 3, 15, 16) if mm.extended else (0, 1, 2, 3, 16):
            for direction in (1, -1):
                seen = _python_stiff_seen(mm, 1e-4, direction, config)
                any_stiff |= seen
                rc = lib.gp_stiff_problem(m, 1e-4, direction, 16 if config == BACK else config, buf, 2000)
                assert rc == int(seen), (config, direction, rc, seen, buf.value)
                if rc:
                    assert "not available natively" in buf.value.decode() and "5/h" in buf.value.decode()
        rc = lib.gp_check_stiff(m, 1e-4, buf, 2000)
        assert rc == int(any_stiff), buf.value
    finally:
        lib.gp_model_free(m)


def test_null_texts_and_settings_are_refused_not_crashed(lib, starts):
    """A host may hand NULL for a String (no value): refused as the empty text or Python's None would be,
    never dereferenced; NULL settings are refused."""
    msg = ctypes.create_string_buffer(512)
    assert not lib.gp_model_new(None, OMEGA_LIMIT, THETA_LIMIT, msg, 512) and msg.value
    for name in ("preset", "housing_modes", "fault"):
        s, _keep = c_settings(starts, {})
        setattr(s, name, None)
        m = lib.gp_model_new(ctypes.byref(s), OMEGA_LIMIT, THETA_LIMIT, msg, 512)
        if m:                   # fault NULL = "" is no fault of the grammar; the others are refused too
            lib.gp_model_free(m)
        assert not m and msg.value.decode().startswith("parameter "), (name, msg.value)
    s, _keep = c_settings(starts, {})
    m = lib.gp_model_new(ctypes.byref(s), OMEGA_LIMIT, THETA_LIMIT, None, 0)      # no message buffer: built
    assert m
    lib.gp_model_free(m)
    s.preset = b"xyz"
    assert not lib.gp_model_new(ctypes.byref(s), OMEGA_LIMIT, THETA_LIMIT, None, 0)  # refused, nothing written
