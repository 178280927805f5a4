"""GearPair's faulted mesh stiffness in C (gearte_native/GearPair: faults.c, roots.c, stiffness.c)
against gearte_physics.faults / stiffness / roots.

``binaries/linux64/libgearte_stiffness.so`` is called with ctypes. The C code does the Python's
operations in the same order: the same Gauss-Legendre rule on the same cells, numpy's pairwise sum
where numpy sums a whole array, ``x ** 3`` as ``pow``, Brent's method step for step
(``roots.brentq``). What may differ is libm's sin/cos/sqrt/pow against numpy's (a relative 1e-16 per
call). A root found by Brent moves by at most its tolerance (1e-15 + 1e-14 |x|, i.e. ~1e-14
relative) if a 1-ulp difference changes a step: that moves a cell boundary of the quadrature, which
changes an integral by the boundary shift times the jump of the integrand's derivatives there, a
relative 1e-14 at most. Summed over at most a few hundred cells of 6 nodes, every compliance and
stiffness must agree to 1e-12 relative (observed: ~1e-15). The fault objects the C grammar builds
agree to the same 1e-12 (they come from the geometry and a root find), and its refusals are the
Python parser's messages, character for character.
"""

import ctypes
import math
import platform

import numpy as np
import pytest

import gearte_native
from gearte_native import codegen
from gearte_physics import faults as F
from gearte_physics import roots, stiffness
from gearte_physics.presets import PRESET_NAMES, get_preset

from test_native_stiffness import LIB_PATH, REL, Pair, _close, _gear, _pair, f64p

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                                reason="the committed test library is a linux x86_64 build")
MAX_PITS, MAX_FAULTS = 16, 16
GF_CRACK, GF_BROKEN, GF_PITTING = 1, 2, 3


class Pit(ctypes.Structure):
    _fields_ = [("circular", ctypes.c_int), ("y_m", ctypes.c_double), ("radius_m", ctypes.c_double),
                ("count", ctypes.c_int), ("y_min_m", ctypes.c_double), ("y_max_m", ctypes.c_double),
                ("face_length_m", ctypes.c_double), ("depth_m", ctypes.c_double)]


class Fault(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("tooth", ctypes.c_int), ("c1_m", ctypes.c_double),
                ("c2_m", ctypes.c_double), ("inclination_rad", ctypes.c_double), ("has_start_y", ctypes.c_int),
                ("start_y_m", ctypes.c_double), ("n_pits", ctypes.c_int), ("pits", Pit * MAX_PITS)]


class FaultSet(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("faults", Fault * MAX_FAULTS)]


BRENT = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double, ctypes.c_void_p)


@pytest.fixture(scope="module")
def lib():
    lib = ctypes.CDLL(str(LIB_PATH))
    lib.gf_parse_fault.argtypes = [ctypes.c_char_p, ctypes.POINTER(Pair), ctypes.c_char_p,
                                   ctypes.POINTER(FaultSet), ctypes.c_char_p, ctypes.c_size_t]
    lib.gf_validate.argtypes = [ctypes.POINTER(FaultSet), ctypes.POINTER(Pair), ctypes.c_char_p, ctypes.c_size_t]
    lib.ms_mesh_stiffness.argtypes = [ctypes.POINTER(Pair), ctypes.POINTER(FaultSet), ctypes.c_int, f64p, f64p,
                                      f64p, ctypes.c_char_p, ctypes.c_size_t]
    lib.ms_pair_compliances_faulted.argtypes = [ctypes.POINTER(Pair), f64p, ctypes.c_size_t, ctypes.POINTER(Fault),
                                                f64p, ctypes.c_char_p, ctypes.c_size_t]
    lib.ms_revolution_samples.restype = ctypes.c_size_t
    lib.ms_revolution_samples.argtypes = [ctypes.POINTER(Pair), ctypes.c_int]
    lib.gr_brentq.argtypes = [BRENT, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                              ctypes.c_double, ctypes.c_int, ctypes.POINTER(ctypes.c_double), ctypes.c_char_p,
                              ctypes.c_size_t]
    lib.gf_float_repr.argtypes = [ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t]
    return lib


def _c_fault(f) -> Fault:
    """A gearte_physics fault object as the C struct."""
    c = Fault()
    c.tooth = f.tooth
    if isinstance(f, F.BrokenTooth):
        c.kind = GF_BROKEN
    elif isinstance(f, F.RootCrack):
        c.kind, c.c1_m, c.c2_m, c.inclination_rad = GF_CRACK, f.c1_m, f.c2_m, f.inclination_rad
        c.has_start_y = f.start_y_m is not None
        c.start_y_m = f.start_y_m if f.start_y_m is not None else 0.0
    else:
        c.kind, c.n_pits = GF_PITTING, len(f.pits)
        for i, p in enumerate(f.pits):
            if isinstance(p, F.CircularPit):
                c.pits[i] = Pit(1, p.y_m, p.radius_m, p.count, 0.0, 0.0, 0.0, p.depth_m)
            else:
                c.pits[i] = Pit(0, 0.0, 0.0, 0, p.y_min_m, p.y_max_m, p.face_length_m, p.depth_m)
    return c


def _c_set(fs) -> FaultSet:
    s = FaultSet()
    s.n = len(fs.faults)
    for i, f in enumerate(fs.faults):
        s.faults[i] = _c_fault(f)
    return s


def _parse_c(lib, spec: str, preset: str):
    p = get_preset(preset).pair
    out, why = FaultSet(), ctypes.create_string_buffer(600)
    rc = lib.gf_parse_fault(spec.encode(), ctypes.byref(_pair(p)), preset.encode(), ctypes.byref(out), why, 600)
    return rc, out, why.value.decode()


def _same_fault(c: Fault, f, what: str):
    """Field by field, to REL (the levels' lengths come from the geometry, the pits' heights from a root find)."""
    assert c.tooth == f.tooth, what
    if isinstance(f, F.BrokenTooth):
        assert c.kind == GF_BROKEN, what
        return
    if isinstance(f, F.RootCrack):
        assert c.kind == GF_CRACK and bool(c.has_start_y) == (f.start_y_m is not None), what
        _close([c.c1_m, c.c2_m, c.inclination_rad], [f.c1_m, f.c2_m, f.inclination_rad], what)
        return
    assert c.kind == GF_PITTING and c.n_pits == len(f.pits), what
    for cp, p in zip(c.pits, f.pits):
        if isinstance(p, F.CircularPit):
            assert cp.circular == 1 and cp.count == p.count, what
            _close([cp.y_m, cp.radius_m, cp.depth_m], [p.y_m, p.radius_m, p.depth_m], what)
        else:
            assert cp.circular == 0, what
            _close([cp.y_min_m, cp.y_max_m, cp.face_length_m, cp.depth_m],
                   [p.y_min_m, p.y_max_m, p.face_length_m, p.depth_m], what)


GOOD_SPECS = ["healthy", " Healthy ", "crack:10", "crack:30@3", "crack:50@18", "crack:70@5",
              "crack:99.5", "crack:100@2", "CRACK: 5e1 @ 4", "crack:1_0", "crack:.5", "double-crack:30@17",
              "double-crack:70", "double-crack:100@1", "pitting:30", "pitting:50@7", "pitting:80.0@2", "broken",
              "broken@11", "crack:50@ 3", "crack:50@03\t", " crack:50@0 ", "crack:50@" + "0" * 500 + "3",
              "crack:" + "0" * 500 + "50", "crack:0_0_5_0.5", "crack:-0_1"]
RIG_WORDS = ["crack", "crack@3", "pitting", "pitting@5", "double-crack@17", "broken@2"]
BAD_SPECS = ["", "cracked", "crack:", "crack", "crack:abc", "crack:inf", "crack:nan", "crack:-5", "crack:0",
             "crack:150", "crack:1e400", "crack:0x10", "crack:1__0", "crack:_1", "crack:50@19", "crack:50@-1",
             "crack:50@x", "crack:50@ 2 3", "crack:50@1.0", "xyz@99", "healthy:5", "healthy@3", "broken:50",
             "pitting:40", "pitting:30.5", "pitting", "double-crack", "double-crack:0", "double-crack:101",
             "crack:50@3@4", "crack:5:0", "it's", "tab\there", "{\"faults\": []}", "crack:50@99999999999999999999",
             "x" * 5000, "crack:" + "9" * 5000, "cr\u00e4ck:50", "healthy@", "crack:50@+3", "crack:50@0_3",
             "crack:50@ ", " crack:50@-0 "]
#: what a hostile user types after ':' and '@' (the brackets: teeth and levels at and past their ends)
MALFORMED_TOOTH = ["crack:50@", "crack:50@ ", "crack:50@\t", "crack:50@x", "crack:50@-1", "crack:50@-0",
                   "crack:50@+3", "crack:50@1.5", "crack:50@1e1", "crack:50@0x3", "crack:50@1_0", "crack:50@3 4",
                   "crack:50@\u0663", "crack:50@\u00a03", "crack:50@@3", "crack:50@3@",
                   "broken@", "healthy@", "crack@", "pitting:30@", "double-crack:50@", "@3", "@",
                   "crack:50@99999999999999999999", "crack:50@" + "9" * 5000, "crack:50@{z}", "broken@{z}",
                   "crack:50@{z_plus}"]
MALFORMED_LEVEL = ["crack:@2", "crack:", "crack: ", "crack::50", "crack:50:@2", "pitting:@3", "double-crack:",
                   "healthy:", "healthy:@", "broken:", "broken:@2", ":50", ":", "crack:50 x@2"]
WELL_FORMED = {"crack:50@ 3": 3, "crack:50@3 ": 3, "crack:50@\t3\n": 3, " crack:50 @ 03 ": 3, "crack:50@0": 0,
               "crack:50@{z_minus}": "{z_minus}", "broken@ 7": 7, "pitting:30@0007": 7, "double-crack:50@{z_minus}":
               "{z_minus}", "crack@3": 3, "broken@0": 0}


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_the_grammar_gives_the_python_faults_or_refusals(lib, preset):
    """Each text gives the Python parser's faults, or its refusal message character for character
    (field, allowed range, the value as Python prints it). JSON object texts are refused natively with
    a message saying so."""
    accepted = 0
    for spec in GOOD_SPECS + RIG_WORDS + BAD_SPECS:
        rc, out, why = _parse_c(lib, spec, preset)
        try:
            fs = F.parse_fault(spec, preset)
        except ValueError as exc:
            fs, py = None, str(exc)
        if spec.startswith("{"):
            assert rc == 1 and "JSON objects are not parsed natively" in why, why
            continue
        if fs is None:   # (a text too long for the C message buffer is cut there, marked "...")
            same = why == py or (why.endswith("...") and len(spec) > 200 and py.startswith(why[:-3]))
            assert rc == 1 and same, f"{spec[:80]!r}: C {why[:300]!r} != Python {py[:300]!r}"
            continue
        assert rc == 0, f"{spec!r}: {why}"
        assert out.n == len(fs.faults), spec
        for c, f in zip(out.faults, fs.faults):
            _same_fault(c, f, f"{preset} {spec!r}")
        accepted += 1
    assert accepted >= len(GOOD_SPECS) - 1     # the lists hold both outcomes (the rig words: rig only)


def _z_text(spec, z: int) -> str:
    return spec.replace("{z_minus}", str(z - 1)).replace("{z_plus}", str(z + 1)).replace("{z}", str(z))


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_both_parsers_refuse_a_malformed_tooth_or_level_alike(lib, preset):
    """The same hostile texts to both parsers: every one refused by both with the same message; a tooth
    that is no index (empty, signed, decimal, hex, underscores, non-ASCII digits or blanks, past the
    last tooth) with the one message naming the text and the preset's tooth range, never read as tooth
    0; an empty level never read as the bare word (the rig's physical fault)."""
    z = get_preset(preset).pair.pinion.teeth
    for spec in MALFORMED_TOOTH + MALFORMED_LEVEL:
        spec = _z_text(spec, z)
        rc, _, why = _parse_c(lib, spec, preset)
        with pytest.raises(ValueError) as exc:
            F.parse_fault(spec, preset)
        py = str(exc.value)
        same = why == py or (why.endswith("...") and len(spec) > 200 and py.startswith(why[:-3]))
        assert rc == 1 and same, f"{preset} {spec[:80]!r}: C {why[:300]!r} != Python {py[:300]!r}"
        if spec in [_z_text(t, z) for t in MALFORMED_TOOTH] and not spec.startswith((":", "@")):
            assert py == (f"fault must be <fault>@<tooth> with the tooth an integer in [0, {z - 1}] "
                          f"(pinion teeth), got {spec!r}"), py


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_both_parsers_read_a_well_formed_tooth_alike(lib, preset):
    """Blanks around the digits and leading zeros are read, by both, as the tooth they name."""
    z = get_preset(preset).pair.pinion.teeth
    for spec, tooth in WELL_FORMED.items():
        spec, tooth = _z_text(spec, z), int(_z_text(str(tooth), z))
        if spec.startswith("crack@") and preset != "rig":
            continue                       # (a bare word: the rig's physical crack only)
        fs = F.parse_fault(spec, preset)
        rc, out, why = _parse_c(lib, spec, preset)
        assert rc == 0, f"{spec!r}: {why}"
        assert fs.faults[0].tooth == tooth and out.n == len(fs.faults), spec
        for c, f in zip(out.faults, fs.faults):
            _same_fault(c, f, f"{preset} {spec!r}")


def test_what_the_c_grammar_refuses_and_python_accepts(lib):
    """The one stated difference: Python's float() reads any Unicode decimal digits and strip() removes
    Unicode spaces, and str.lower() maps the Kelvin sign to k; the C grammar reads ASCII only, so such
    texts are refused there (with the field named) where the Python parser takes them. (The tooth is
    ASCII digits in both: test_both_parsers_refuse_a_malformed_tooth_or_level_alike.)"""
    for spec in ("crack:\u0665\u0660", "\u00a0crack:50", "crack:50@3\u00a0", "crac\u212a:50"):
        assert F.parse_fault(spec, "table2").faults
        rc, _, why = _parse_c(lib, spec, "table2")
        assert rc == 1 and " must be " in why, (spec, why)


def _fault_cases(preset):
    """Faults of every kind and shape on the pinion of ``preset``: the grammar's, and custom ones that
    exercise the rest (crack from a given start, with c2, at other inclinations; pits on Tian's straight
    segment, rectangular pits, pits deeper than the tooth near the tip)."""
    g = get_preset(preset).pair.pinion
    c1max = F.crack_max_c1_m(g)
    y_root, y_tip = g.root_section_y_m, float(g.profile_y_m(g.tip_alpha_rad))
    y_mid = 0.5 * (y_root + y_tip)
    cases = {spec: F.parse_fault(spec, preset).faults for spec in
             ("crack:10@3", "crack:30", "crack:50@1", "crack:70@4", "crack:99@2", "double-crack:50@6",
              "pitting:30@2", "pitting:50", "pitting:80@9", "broken@5")}
    cases["crack c2, 30 deg"] = (F.RootCrack(3, c1_m=F.crack_max_c1_m(g, math.radians(30)), c2_m=0.5e-3,
                                             inclination_rad=math.radians(30)),)
    cases["crack from mid tooth"] = (F.RootCrack(0, c1_m=0.6 * g.half_thickness_at_y_m(y_mid), inclination_rad=math.pi / 2,
                                                start_y_m=y_mid),)
    cases["crack + pits + broken"] = (F.RootCrack(1, c1_m=0.4 * c1max), F.BrokenTooth(7),
                                      F.Pitting(12, (F.CircularPit(y_mid, 0.8e-3, 0.3e-3, 3),
                                                     F.RectangularPit(y_tip - 2e-3, y_tip, 3e-3, 1.2e-3))))
    cases["pits near the root"] = (F.Pitting(4, (F.CircularPit(y_root + 0.6e-3, 0.5e-3, 0.4e-3, 2),
                                                 F.RectangularPit(y_root, y_root + 1e-3, 2e-3, 0.5e-3))),)
    if preset == "rig":
        for word in ("crack", "pitting", "double-crack@3", "broken@1"):
            cases[word] = F.parse_fault(word, preset).faults
    return cases


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_faulted_pair_compliances_equal_the_python(lib, preset):
    """All nine components over a whole contact, per fault (both presets: table2's pinion has Tian's
    straight segment, the rig's has none)."""
    p = get_preset(preset).pair
    phi = np.linspace(0.0, p.contact_duration_rad, 97)
    why = ctypes.create_string_buffer(400)
    for name, faults in _fault_cases(preset).items():
        for f in faults:
            out = np.zeros(9 * len(phi))
            rc = lib.ms_pair_compliances_faulted(ctypes.byref(_pair(p)), phi.ctypes.data_as(f64p), len(phi),
                                                 ctypes.byref(_c_fault(f)), out.ctypes.data_as(f64p), why, 400)
            assert rc == 0, f"{name}: {why.value}"
            py = stiffness.pair_compliances(p, phi, f)
            for i, comp in enumerate(stiffness.COMPONENTS):
                c = out[i * len(phi):(i + 1) * len(phi)]
                if isinstance(f, F.BrokenTooth) and comp.endswith("_pinion"):
                    assert np.all(np.isinf(c)) and np.all(np.isinf(py[comp])), name
                else:
                    _close(c, py[comp], f"{preset} {name} {comp}")


@pytest.mark.parametrize("preset", PRESET_NAMES)
@pytest.mark.parametrize("points_per_mesh", [13, 100])
def test_faulted_mesh_stiffness_equals_the_python(lib, preset, points_per_mesh):
    """k_total, k_pair (a broken tooth's bridged stretch included) and the bridge lines."""
    p = get_preset(preset).pair
    cp = _pair(p)
    n = lib.ms_revolution_samples(ctypes.byref(cp), points_per_mesh)
    why = ctypes.create_string_buffer(400)
    for name, faults in _fault_cases(preset).items():
        fs = F.FaultSet(faults)
        k_total, k_pair, bridges = np.zeros(n), np.zeros(2 * n), np.zeros(3 * p.pinion.teeth)
        rc = lib.ms_mesh_stiffness(ctypes.byref(cp), ctypes.byref(_c_set(fs)), points_per_mesh,
                                   k_total.ctypes.data_as(f64p), k_pair.ctypes.data_as(f64p),
                                   bridges.ctypes.data_as(f64p), why, 400)
        assert rc == 0, f"{name}: {why.value}"
        ms = stiffness.mesh_stiffness(p, fs, points_per_mesh=points_per_mesh)
        _close(k_total, ms.k_total_N_per_m, f"{preset} {name} k_total")
        _close(k_pair.reshape(-1, 2), ms.k_pair_N_per_m, f"{preset} {name} k_pair")
        bridges = bridges.reshape(-1, 3)
        for t in range(p.pinion.teeth):
            if t in ms.broken_bridges:
                _close(bridges[t], ms.broken_bridges[t], f"{preset} {name} bridge {t}")
            else:
                assert np.all(np.isnan(bridges[t])), name
        healthy = stiffness.mesh_stiffness(p, None, points_per_mesh=points_per_mesh).k_total_N_per_m
        if not name.startswith("broken"):   # a physical fact the comparison must not hide: faults soften
            assert np.all(ms.k_total_N_per_m <= healthy * (1 + 1e-12)), name


def _section_error(gear, fault):
    try:
        F.ToothSection(gear, fault)
    except ValueError as exc:
        return str(exc)
    return None


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_faults_that_do_not_fit_the_tooth_are_refused_as_the_python(lib, preset):
    p = get_preset(preset).pair
    g = p.pinion
    c1max = F.crack_max_c1_m(g)
    y_root, y_tip = g.root_section_y_m, float(g.profile_y_m(g.tip_alpha_rad))
    bad = [F.RootCrack(0, c1_m=1.5 * c1max), F.RootCrack(0, c1_m=-1e-4), F.RootCrack(0, c1_m=float("nan")),
           F.RootCrack(0, c1_m=0.5 * c1max, c2_m=0.1e-3), F.RootCrack(0, c1_m=c1max, c2_m=1.2 * c1max),
           F.RootCrack(0, c1_m=1e-4, inclination_rad=2.0), F.RootCrack(0, c1_m=1e-4, start_y_m=y_tip + 1e-3),
           F.Pitting(0, ()), F.Pitting(0, (F.CircularPit(y_tip, 1e-3),)),
           F.Pitting(0, (F.CircularPit(0.5 * (y_root + y_tip), -1e-3),)),
           F.Pitting(0, (F.CircularPit(0.5 * (y_root + y_tip), 1e-3, count=0),)),
           F.Pitting(0, (F.CircularPit(0.5 * (y_root + y_tip), 1e-3, depth_m=1.0),)),
           F.Pitting(0, (F.CircularPit(0.5 * (y_root + y_tip), 1e-3, count=9),)),
           F.Pitting(0, (F.RectangularPit(y_tip - 1e-3, y_tip - 2e-3, 1e-3, 1e-4),)),
           F.Pitting(0, (F.RectangularPit(y_tip - 1e-3, y_tip, g.width_m, 1e-4),))]
    why = ctypes.create_string_buffer(400)
    for f in bad:
        py = _section_error(g, f)
        assert py is not None, f
        s = FaultSet()
        s.n = 1
        s.faults[0] = _c_fault(f)
        assert lib.gf_validate(ctypes.byref(s), ctypes.byref(_pair(p)), why, 400) == 1, f
        assert why.value.decode() == py, f"{f}: C {why.value.decode()!r} != Python {py!r}"
    s = FaultSet()
    s.n = 2
    s.faults[0] = _c_fault(F.BrokenTooth(3))
    s.faults[1] = _c_fault(F.BrokenTooth(3))
    assert lib.gf_validate(ctypes.byref(s), ctypes.byref(_pair(p)), why, 400) == 1
    assert b"tooth must be different for each fault (one fault per tooth)" in why.value


def test_brent_takes_the_python_steps(lib):
    """The same iterates as roots.brentq (recorded through the callback) on functions that exercise
    bisection, the secant and inverse quadratic steps, and the same refusals."""
    funcs = [lambda x: x ** 3 - 2.0, lambda x: math.cos(x) - x, lambda x: math.exp(x) - 1e4,
             lambda x: (x - 0.3) ** 3 + 1e-3 * (x - 0.3), lambda x: math.atan(50 * (x - 0.1)), lambda x: math.sin(x) - 0.5]
    brackets = [(0.0, 3.0), (0.0, 1.0), (0.0, 20.0), (-1.0, 1.0), (-2.0, 3.0), (0.0, 1.5)]
    why = ctypes.create_string_buffer(400)
    for f, (a, b) in zip(funcs, brackets):
        for xtol, rtol in ((2e-12, roots.RTOL_DEFAULT), (1e-15, 1e-14)):
            seen_py, seen_c = [], []
            py = roots.brentq(lambda x: (seen_py.append(x), f(x))[1], a, b, xtol=xtol, rtol=rtol)
            cb = BRENT(lambda x, _: (seen_c.append(x), f(x))[1])
            root = ctypes.c_double()
            assert lib.gr_brentq(cb, None, a, b, xtol, rtol, 100, ctypes.byref(root), why, 400) == 0
            assert seen_c == seen_py and root.value == py
    cb = BRENT(lambda x, _: x * x + 1.0)
    root = ctypes.c_double()
    assert lib.gr_brentq(cb, None, 0.0, 1.0, 1e-12, roots.RTOL_DEFAULT, 100, ctypes.byref(root), why, 400) == 1
    assert b"f must have different signs at a and b" in why.value
    cb = BRENT(lambda x, _: math.cos(x) - x)
    assert lib.gr_brentq(cb, None, 0.0, 1.0, 1e-15, roots.RTOL_DEFAULT, 3, ctypes.byref(root), why, 400) == 3
    with pytest.raises(roots.RootError, match="no convergence in 3 iterations"):
        roots.brentq(lambda x: math.cos(x) - x, 0.0, 1.0, xtol=1e-15, maxiter=3)
    assert b"no convergence in 3 iterations" in why.value


def test_float_repr_is_pythons(lib):
    buf = ctypes.create_string_buffer(64)
    for x in (40.0, 150.0, -5.0, 0.0, -0.0, 1e-5, 1e-4, 0.1, 1 / 3, 1e16, 1.5e16, 123456789012345.6, 2.5e-300,
              1e308, 5e-324, 100.0, 30.5, 0.0003905, float("inf"), float("nan")):
        lib.gf_float_repr(x, buf, 64)
        assert buf.value.decode() == repr(x)


def test_constants_header_is_generated_from_the_python():
    assert (gearte_native.HERE / "GearPair" / "faults_constants.h").read_text() == codegen.faults_constants_header()
