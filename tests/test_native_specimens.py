"""Specimens, mountings and the pair-error table in C (gearte_native/GearPair: manufacturing.c,
pair_errors.c, with src/rng.c) against gearte_physics.manufacturing / pair_errors.

What is bit-identical and what is equal to rounding, and why:

- every draw is numpy's, bit for bit (SeedSequence([tag, number]) -> PCG64 -> standard_normal,
  uniform, normal in the Python's order: tests/test_native_rng.py pins the generators); what the
  draw model computes from the draws with + - * / and max only is then bit-identical too: the profile
  slopes, the form amplitudes, the eccentricity phase, and the whole mounting (fit and seat
  eccentricities and phases);
- the eccentric part of the pitch is ``sin(2 pi k / Z + phi)`` and the form shapes take ``cos`` and
  ``sin`` of their phases: libm against numpy's sin/cos (1 ulp). The form coefficients then agree to
  a relative 1e-14 of each tooth's largest. The pitch passes on through the pitch fit: alternating
  Brent root finds (rtol 1e-14) stopped when two successive iterates agree to 1e-12 relative, so each
  build's sigma and e lie within ~1e-12 relative of the same fixed point: the pitch tables agree to
  1e-11 of their largest magnitude (observed on this machine: bit-identical in 160 draws, as were
  the form coefficients: glibc's sin/cos gave numpy's bits here);
- the pair-error table interpolates e_j at four Chebyshev nodes per cycle through the inverse of the
  4 x 4 Vandermonde matrix V of the nodes u (rad; the same Gauss-Jordan elimination in both builds,
  pair_errors._vandermonde_inverse, so observed bit-identical; the bound below allows any backward-stable
  inverse: each is off the exact one by up to cond(V) eps relative); in the normalised angle u / P a
  coefficient ``coef_i P^i`` is a combination of the four node values with weights whose sum is at
  most 63 (the inverse on the nodes in [0, 1]): the builds agree within 2 cond(V) eps 63 of the
  table's largest |e| (cond(V) = 1.4e3 for table2, 2.3e4 for the rig; observed 2.4e-13).
"""

import ctypes
import math
import platform

import numpy as np
import pytest

from gearte_physics import manufacturing as M
from gearte_physics import pair_errors as PE
from gearte_physics.geometry import GearGeometry, GearPair
from gearte_physics.presets import PRESET_NAMES, get_preset

from test_native_stiffness import LIB_PATH, Gear, Pair, _gear, _pair

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                                reason="the committed test library is a linux x86_64 build")
MAX_TEETH = 1000
PITCH_REL, FORM_REL = 1e-11, 1e-14
ROLES = {"pinion": 0, "gear": 1}
Arr = ctypes.c_double * MAX_TEETH


class GearErrors(ctypes.Structure):
    _fields_ = [("role", ctypes.c_int), ("specimen", ctypes.c_int), ("grade", ctypes.c_int), ("teeth", ctypes.c_int),
                ("single_pitch_m", Arr), ("cumulative_pitch_m", Arr), ("pitch_residual_m", Arr),
                ("profile_slope_m", Arr), ("profile_form_m", Arr),
                ("profile_form_coef_m", (ctypes.c_double * 4) * MAX_TEETH),
                ("eccentricity_m", ctypes.c_double), ("eccentricity_phase_rad", ctypes.c_double)]


class Mounting(ctypes.Structure):
    _fields_ = [("mounting", ctypes.c_int), ("fit_eccentricity_m", ctypes.c_double * 2),
                ("fit_phase_rad", ctypes.c_double * 2), ("seat_eccentricity_m", ctypes.c_double * 2),
                ("seat_phase_rad", ctypes.c_double * 2)]


class ErrorTable(ctypes.Structure):
    _fields_ = [("mesh_period_rad", ctypes.c_double), ("double_contact_rad", ctypes.c_double),
                ("n_cycles", ctypes.c_long), ("coef", ctypes.POINTER(ctypes.c_double)),
                ("eccentricity_pinion", ctypes.c_double * 2), ("eccentricity_gear", ctypes.c_double * 2),
                ("gear_eccentricity_in_table", ctypes.c_int)]


@pytest.fixture(scope="module")
def lib():
    lib = ctypes.CDLL(str(LIB_PATH))
    lib.gm_draw_gear_errors.argtypes = [ctypes.POINTER(Gear), ctypes.c_int, ctypes.c_longlong, ctypes.c_int,
                                        ctypes.POINTER(GearErrors), ctypes.c_char_p, ctypes.c_size_t]
    lib.gm_draw_mounting.argtypes = [ctypes.c_longlong, ctypes.POINTER(Pair), ctypes.POINTER(Mounting),
                                     ctypes.c_char_p, ctypes.c_size_t]
    lib.gm_total_eccentricity.argtypes = [ctypes.POINTER(GearErrors), ctypes.POINTER(Mounting), ctypes.c_int,
                                          ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    lib.gp_excitation_table.argtypes = [ctypes.POINTER(Pair), ctypes.c_int, ctypes.c_longlong, ctypes.c_longlong,
                                        ctypes.c_longlong, ctypes.c_int, ctypes.POINTER(ErrorTable), ctypes.c_char_p,
                                        ctypes.c_size_t]
    lib.gp_error_table_build.argtypes = [ctypes.POINTER(Pair), ctypes.POINTER(GearErrors), ctypes.POINTER(GearErrors),
                                         ctypes.POINTER(Mounting), ctypes.c_int, ctypes.POINTER(ErrorTable),
                                         ctypes.c_char_p, ctypes.c_size_t]
    lib.gp_error_table_free.argtypes = [ctypes.POINTER(ErrorTable)]
    return lib


def _draw_c(lib, gear, grade, specimen, role):
    out, why = GearErrors(), ctypes.create_string_buffer(400)
    rc = lib.gm_draw_gear_errors(ctypes.byref(_gear(gear)), grade, specimen, ROLES[role], ctypes.byref(out), why, 400)
    return rc, out, why.value.decode()


def _rel(c, py):
    c, py = np.asarray(c, float), np.asarray(py, float)
    scale = np.max(np.abs(py))
    return np.max(np.abs(c - py)) / scale if scale > 0 else np.max(np.abs(c))


SPECIMENS = (0, 1, 3, 77, 12345, 2 ** 31 - 1)


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_specimens_equal_the_python(lib, preset):
    pair = get_preset(preset).pair
    for role, gear in (("pinion", pair.pinion), ("gear", pair.gear)):
        for specimen in SPECIMENS:
            for grade in ((1, 6, 12) if specimen == 3 else (7,)):
                rc, c, why = _draw_c(lib, gear, grade, specimen, role)
                assert rc == 0, why
                py = M.draw_gear_errors(gear, grade, specimen, role)
                z, what = gear.teeth, f"{preset} {role} {specimen} grade {grade}"
                assert (c.teeth, c.grade, c.specimen) == (z, grade, specimen)
                # the draws and what follows from them without libm: bit for bit
                assert np.array_equal(np.array(c.profile_slope_m[:z]), py.profile_slope_m), what
                assert np.array_equal(np.array(c.profile_form_m[:z]), py.profile_form_m), what
                assert c.eccentricity_phase_rad == py.eccentricity_phase_rad, what
                # through sin (the eccentric pitch, the pitch fit) and sin/cos (the form shapes): to rounding
                for name in ("single_pitch_m", "cumulative_pitch_m", "pitch_residual_m"):
                    assert _rel(getattr(c, name)[:z], getattr(py, name)) <= PITCH_REL, f"{what} {name}"
                assert abs(c.eccentricity_m - py.eccentricity_m) <= PITCH_REL * np.max(np.abs(py.cumulative_pitch_m))
                coef = np.array([list(row) for row in c.profile_form_coef_m[:z]])
                scale = np.max(np.abs(py.profile_form_coef_m), axis=1, keepdims=True)
                assert np.max(np.abs(coef - py.profile_form_coef_m) / scale) <= FORM_REL, what
                assert abs(sum(c.single_pitch_m[:z])) < 1e-18      # a physical invariant: pitches close the circle


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_mountings_are_bit_identical_and_eccentricities_equal_to_rounding(lib, preset):
    pair = get_preset(preset).pair
    why = ctypes.create_string_buffer(400)
    rc, ep, _ = _draw_c(lib, pair.pinion, 6, 5, "pinion")
    ep_py = M.draw_gear_errors(pair.pinion, 6, 5, "pinion")
    for number in (0, 1, 2, 99, 2 ** 31 - 1):
        m = Mounting()
        assert lib.gm_draw_mounting(number, ctypes.byref(_pair(pair)), ctypes.byref(m), why, 400) == 0, why.value
        py = M.draw_mounting(number, pair)
        for name in ("fit_eccentricity_m", "fit_phase_rad", "seat_eccentricity_m", "seat_phase_rad"):
            assert np.array_equal(np.array(getattr(m, name)), getattr(py, name)), f"{number} {name}"
        for index in (0, 1):
            a, ph = ctypes.c_double(), ctypes.c_double()
            lib.gm_total_eccentricity(ctypes.byref(ep) if index == 0 else None, ctypes.byref(m), index,
                                      ctypes.byref(a), ctypes.byref(ph))
            a_py, ph_py = M.total_eccentricity(ep_py if index == 0 else None, py, index)
            assert abs(a.value - a_py) <= 1e-15 * a_py and abs(ph.value - ph_py) <= 1e-14, (number, index)


@pytest.mark.parametrize("preset", PRESET_NAMES)
@pytest.mark.parametrize("include_gear_eccentricity", [True, False])
def test_the_pair_error_table_equals_the_python(lib, preset, include_gear_eccentricity):
    pair = get_preset(preset).pair
    why = ctypes.create_string_buffer(400)
    for grade, ps, gs, mnt in ((6, 1, 1, 0), (9, 3, 8, 2)):
        t = ErrorTable()
        assert lib.gp_excitation_table(ctypes.byref(_pair(pair)), grade, ps, gs, mnt, include_gear_eccentricity,
                                       ctypes.byref(t), why, 400) == 0, why.value
        try:
            py = PE.excitation_table(pair, grade, ps, gs, mnt, include_gear_eccentricity=include_gear_eccentricity)
            assert t.n_cycles == py.n_cycles == math.lcm(pair.pinion.teeth, pair.gear.teeth)
            coef = np.ctypeslib.as_array(t.coef, shape=(t.n_cycles * 8,)).reshape(-1, 2, 4).copy()
            scaled = lambda c: c * py.mesh_period_rad ** np.arange(4)     # noqa: E731  (coefficients in u / P)
            emax = np.max(np.abs(py.evaluate(np.linspace(0.0, py.n_cycles * py.mesh_period_rad, 20001))[0]))
            nodes = PE._CHEB_NODES
            vander = (nodes * py.mesh_period_rad)[:, None] ** np.arange(4)[None, :]
            weights = np.abs(np.linalg.inv(nodes[:, None] ** np.arange(4)[None, :])).sum(axis=1).max()
            tol = 2.0 * np.linalg.cond(vander) * np.finfo(float).eps * weights * emax
            assert np.max(np.abs(scaled(coef) - scaled(py.coef))) <= tol
            assert (t.mesh_period_rad, t.double_contact_rad) == (py.mesh_period_rad, py.double_contact_rad)
            assert bool(t.gear_eccentricity_in_table) == py.gear_eccentricity_in_table
            for c_e, p_e in ((t.eccentricity_pinion, py.eccentricity_pinion), (t.eccentricity_gear, py.eccentricity_gear)):
                assert abs(c_e[0] - p_e[0]) <= 1e-15 * p_e[0] and abs(c_e[1] - p_e[1]) <= 1e-14
            assert emax > 1e-6      # grade 6-9 errors are microns: the comparison is not of zeros
        finally:
            lib.gp_error_table_free(ctypes.byref(t))
    t = ErrorTable()
    assert lib.gp_excitation_table(ctypes.byref(_pair(pair)), 0, 1, 1, 0, 1, ctypes.byref(t), why, 400) == 2
    assert not t.coef and PE.excitation_table(pair, 0, 1, 1, 0) is None


def _py_error(fn, *args):
    try:
        fn(*args)
    except ValueError as exc:
        return str(exc)
    return None


def test_bad_numbers_and_scopes_are_refused_as_the_python(lib):
    pair = get_preset("rig").pair
    why = ctypes.create_string_buffer(400)
    narrow = GearGeometry(module_m=1e-3, teeth=50, pressure_angle_rad=math.radians(20), width_m=3e-3,
                          bore_radius_m=7.5e-3)
    tiny_module = GearGeometry(module_m=0.3e-3, teeth=50, pressure_angle_rad=math.radians(20), width_m=10e-3,
                               bore_radius_m=5e-3)
    cases = [(pair.pinion, 6, -1, "pinion"), (pair.pinion, 13, 1, "pinion"), (pair.pinion, -2, 1, "gear"),
             (narrow, 6, 1, "pinion"), (tiny_module, 6, 1, "gear")]
    for gear, grade, specimen, role in cases:
        rc, _, msg = _draw_c(lib, gear, grade, specimen, role)
        py = _py_error(M.draw_gear_errors, gear, grade, specimen, role)
        assert py is not None and rc == 1 and msg == py, (msg, py)
    for number, p in ((-3, pair), (0, _bore_pair(pair, 300, 0.13)), (0, _bore_pair(pair, 150, 1e-3))):
        m = Mounting()      # a negative number; a bore beyond ISO 492's table (260 mm), below ISO 286's (2 mm)
        rc = lib.gm_draw_mounting(number, ctypes.byref(_pair(p)), ctypes.byref(m), why, 400)
        py = _py_error(M.draw_mounting, number, p)
        assert py is not None and rc == 1 and why.value.decode() == py, (why.value, py)
    t = ErrorTable()
    assert lib.gp_excitation_table(ctypes.byref(_pair(pair)), 13, 1, 1, 0, 1, ctypes.byref(t), why, 400) == 1
    assert why.value.decode() == _py_error(PE.excitation_table, pair, 13, 1, 1, 0)
    assert lib.gp_excitation_table(ctypes.byref(_pair(pair)), 6, 1, -1, 0, 1, ctypes.byref(t), why, 400) == 1
    assert why.value.decode() == _py_error(PE.excitation_table, pair, 6, 1, -1, 0)
    rc, ep, _ = _draw_c(lib, pair.pinion, 6, 1, "pinion")
    assert lib.gp_error_table_build(ctypes.byref(_pair(pair)), ctypes.byref(ep), ctypes.byref(ep), None, 1,
                                    ctypes.byref(t), why, 400) == 1
    assert why.value.decode() == "errors_g.teeth must equal the pair's (150), got 50"


def _bore_pair(pair, gear_teeth, gear_bore_radius_m):
    """The pair with another gear (teeth, bore radius m), to put its bore outside the fit/runout tables."""
    g = pair.gear
    return GearPair(pair.pinion, GearGeometry(module_m=g.module_m, teeth=gear_teeth, pressure_angle_rad=g.pressure_angle_rad,
                                              width_m=g.width_m, bore_radius_m=gear_bore_radius_m),
                    pair.youngs_modulus_Pa, pair.poisson_ratio)
