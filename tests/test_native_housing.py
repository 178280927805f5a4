"""The housing accelerometer chain in C (gearte_native/GearPair/housing.c, pytext.c) against
gearte_physics.housing: the text form of the modes (parse_modes, echo_text), the seat stiffness bound,
HousingChain's checks, its matrices as MeshModel takes them (the observer tuple), and the whole chain
through gm_build.

Tolerances from the numerics. The parsed numbers are Python's float() of an ASCII decimal text, i.e. the
correctly rounded double, and so is strtod's: equal bit for bit. The messages are texts built from the
same pieces (Python's repr of str and float, format 'g', the generated grammar texts): equal character
for character. The matrices are the Python's operations in the same order on the same doubles
(``-ffp-contract=off``; +, -, *, / and sqrt correctly rounded; hypot and pow the same libm's that numpy
and CPython call; numpy's complex products and Smith's quotient written out; LAPACK's solve of a 2 x 2
section block [[0, -w], [w, 2 zeta w]] against [0, w] is [w / w, 0] = [1, 0] exactly, whatever the
pivoting order, because the only non-zero right-hand side meets a pivot equal to itself): so every entry
is bit-identical, no bound is needed, and the test asserts equality. Through gm_build the chain gives the
same A0 as the Python's matrices do in the C (bit for bit, the inputs being identical) and the Python
MeshModel's A0 within test_native_mesh_model's bound for numpy's BLAS sums in the seat columns.
"""

import ctypes
import importlib.util
import math
import platform
import random
import types
from pathlib import Path

import numpy as np
import pytest

import gearte_build
import gearte_native
from gearte_native import codegen
from gearte_physics import housing as H
from gearte_physics.mesh_params import GearPairParameters
from gearte_physics.presets import get_preset

from test_native_mesh_model import EPS, GmLayout, GmMatrices, GmParams, c_build, c_params
from test_native_stiffness import LIB_PATH

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                                reason="the committed test library is a linux x86_64 build")
f64p = ctypes.POINTER(ctypes.c_double)
MAX_MODES = 8                       # housing.h HC_MAX_MODES (an #error in housing.c keeps it = MAX_MODES)
MAX_STATES = 2 * MAX_MODES + 2 + 8
MSG = 4096                          # HC_MSG_SIZE
TWO_WAY, ONE_WAY = 1, 2
KINDS = {"elliptic": 0, "butterworth": 1}


class HcMode(ctypes.Structure):
    _fields_ = [("frequency_Hz", ctypes.c_double), ("damping_ratio", ctypes.c_double),
                ("modal_mass_kg", ctypes.c_double), ("participation", ctypes.c_double * 4),
                ("sensor_participation", ctypes.c_double)]


class HcChain(ctypes.Structure):
    _fields_ = [("n_modes", ctypes.c_int), ("modes", HcMode * MAX_MODES), ("sensor_resonance_Hz", ctypes.c_double),
                ("sensor_damping_ratio", ctypes.c_double), ("sensitivity_V_per_m_s2", ctypes.c_double),
                ("aa_kind", ctypes.c_int), ("aa_order", ctypes.c_int), ("aa_passband_Hz", ctypes.c_double),
                ("aa_ripple_dB", ctypes.c_double), ("aa_stopband_dB", ctypes.c_double),
                ("sample_rate_Hz", ctypes.c_double), ("coupling", ctypes.c_int)]


class HcMatrices(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("n_out", ctypes.c_int), ("two_way", ctypes.c_int),
                ("A", ctypes.c_double * (MAX_STATES * MAX_STATES)), ("B", ctypes.c_double * (MAX_STATES * 4)),
                ("C", ctypes.c_double * MAX_STATES), ("S", ctypes.c_double * (8 * MAX_STATES)),
                ("M_h", ctypes.c_double * (MAX_STATES * MAX_STATES)),
                ("D_h", ctypes.c_double * (MAX_STATES * MAX_STATES))]


@pytest.fixture(scope="module")
def lib():
    lib = ctypes.CDLL(str(LIB_PATH))
    sz = ctypes.c_size_t
    lib.hc_parse_modes.argtypes = [ctypes.c_char_p, ctypes.POINTER(HcMode), ctypes.POINTER(ctypes.c_int),
                                   ctypes.c_char_p, sz]
    lib.hc_echo_text.argtypes = [ctypes.c_char_p, ctypes.c_char_p, sz]
    lib.hc_seat_stiffness_problem.argtypes = [ctypes.POINTER(HcMode), ctypes.c_int, ctypes.c_double,
                                              ctypes.c_double, ctypes.c_char_p, ctypes.c_char_p, sz]
    lib.hc_chain_init.argtypes = [ctypes.POINTER(HcChain), ctypes.POINTER(HcMode), ctypes.c_int, ctypes.c_int]
    lib.hc_chain_check.argtypes = [ctypes.POINTER(HcChain), ctypes.c_char_p, sz]
    lib.hc_build.argtypes = [ctypes.POINTER(HcChain), ctypes.POINTER(HcMatrices), ctypes.c_char_p, sz]
    lib.hc_gm_observer.argtypes = [ctypes.POINTER(HcMatrices), ctypes.POINTER(GmParams)]
    lib.hc_from_fmu_parameters.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_double, ctypes.POINTER(HcChain),
                                           ctypes.c_char_p, sz]
    lib.pt_format_g.argtypes = [ctypes.c_double, ctypes.c_int, ctypes.c_char_p, sz]
    lib.pt_str_repr.argtypes = [ctypes.c_char_p, sz, ctypes.c_char_p, sz]
    return lib


def _enc(text):
    return None if text is None else text.encode("utf-8", "surrogateescape")


def _dec(raw: bytes) -> str:
    return raw.decode("utf-8")


def parse_c(lib, text):
    modes = (HcMode * MAX_MODES)()
    n = ctypes.c_int(-1)
    why = ctypes.create_string_buffer(MSG)
    rc = lib.hc_parse_modes(_enc(text), modes, ctypes.byref(n), why, MSG)
    return rc, list(modes[:n.value]), _dec(why.value)


def _bits(values):
    return np.asarray(values, dtype=float).tobytes()


def same_mode(c: HcMode, m: H.HousingMode) -> bool:
    """Every field equal to the last bit (the sign of a zero too)."""
    return (_bits([c.frequency_Hz, c.damping_ratio, c.modal_mass_kg, *c.participation, c.sensor_participation])
            == _bits([m.frequency_Hz, m.damping_ratio, m.modal_mass_kg, *m.participation, m.sensor_participation]))


def c_modes(modes):
    arr = (HcMode * MAX_MODES)()
    for c, m in zip(arr, modes):
        c.frequency_Hz, c.damping_ratio, c.modal_mass_kg = m.frequency_Hz, m.damping_ratio, m.modal_mass_kg
        c.participation[:] = list(m.participation)
        c.sensor_participation = m.sensor_participation
    return arr


D = H.format_modes(H.DEFAULT_MODES)
GOOD_TEXTS = [
    "", "   ", "\t\n", "\u3000\u00a0 ", D, D + ";", D + " ; ", " " + D.upper() + " ",
    "f=1600 zeta=0.02 m=2 seats=0.3,1,0.2,0.8 sensor=1",
    "sensor=1 seats=0,0,0,1e-300 m=1e4 zeta=.5 f=100000.",              # any order, the bounds
    "F=10 ZETA=0.001 M=0.001 SEATS=-100,100,+0,-0 SENSOR=-100",          # upper case names, signed zeros
    "f=1.0e+3 zeta=5E-2 m=0001.5 seats=1,2,3,4 sensor=-0.5",
    "f=1500\tzeta=0.02\u2003m=1\u00a0seats=0,0.5,0,0.2\u3000sensor=1",   # Python's spaces between fields
    "; ".join(["f=1000 zeta=0.01 m=1 seats=1,0,0,0 sensor=1"] * 8),
    "f=99999.99999999999 zeta=0.49999999999999994 m=9999.999999999998 seats=99.99999999999999,0,0,0 sensor=1",
    "f=12.5 zeta=0.1 m=1 seats=1,0,0,0 sensor=1",
    "f=" + "1" + "0" * 4 + "." + "0" * 5000 + " zeta=0.1 m=1 seats=1,0,0,0 sensor=1",   # a long plain number
    "f=2e1 zeta=1e-3 m=1e-3 seats=1e-323,0,0,0 sensor=1e-320",          # subnormals
]
BAD_TEXTS = [
    None, ";", ";;", " ; ; ", D + ";;", ";" + D, "; ".join([D] * 3), "; ".join(["f=1000 zeta=0.01 m=1 seats=1,0,0,0 sensor=1"] * 9),
    "f=1600", "f=1600 zeta=0.02", "zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=1,0,0,0",
    "f=", "f= zeta=0.1 m=1 seats=1,0,0,0 sensor=1", "=5", "f", "f==1600", "f:1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "frequency=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=1600 f=1700 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=1600 zeta=0.02 m=1 seats=1,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=1,0,0,0,0 sensor=1",
    "f=1600 zeta=0.02 m=1 seats=1;0,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=1 0 0 0 sensor=1",
    "f=1600 zeta=0.02 m=1 seats=1,,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1,2",
    "f=1600,0 zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=(1,0,0,0) sensor=1",
    "f=nan zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=NaN zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=inf zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=-inf zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=infinity zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=1e400 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=1600 zeta=0.02 m=1 seats=1e400,0,0,0 sensor=1", "f=1600 zeta=0.02 m=1e-400 seats=1,0,0,0 sensor=1",
    "f=-1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=9.999999999999998 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=100000.00000000001 zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=1600 zeta=0.9 m=1 seats=1,0,0,0 sensor=1",
    "f=1600 zeta=0 m=1 seats=1,0,0,0 sensor=1", "f=1600 zeta=-0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=1600 zeta=0.02 m=0 seats=1,0,0,0 sensor=1", "f=1600 zeta=0.02 m=10001 seats=1,0,0,0 sensor=1",
    "f=1600 zeta=0.02 m=1 seats=100.1,0,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=-101",
    "f=1600 zeta=0.02 m=1 seats=0,0,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=0,-0,0.0,0e5 sensor=1",
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=0", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=-0.0",
    "f=1_600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=0x640 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=1600. zeta=.02 m=1. seats=1,0,0,0 sensor=.", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1e",
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=+-1", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1e+",
    "f=1,600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1", "f=1600Hz zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "f=\uff11\uff16\uff10\uff10 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",                 # fullwidth digits
    "f=\u0661\u0666\u0660\u0660 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",                 # Arabic-Indic digits
    "f=1600 zeta=0.02 m=1 seats=\u0661,0,0,0 sensor=1", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=\u00b9",
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1\u200b",                                # zero-width space (not a space)
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1\ufeff", "\ufefff=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "\u212a=1 f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",                             # Kelvin sign
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1 \U0001f600", "f=1600 zeta=0.02 m=1 s\u00e9ats=1,0,0,0 sensor=1",
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1 x='\"'", "f=1600 it's", 'f="1600"', "f=1600 \\ zeta",
    "f=1600 \x7f\x85\x9f zeta", "f=1600 \x1b[31m zeta", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1\r\nx",
    "f=1600, zeta=0.02, m=1, seats=1,0,0,0, sensor=1", "f=1600 | zeta=0.02 | m=1 | seats=1,0,0,0 | sensor=1",
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1\nf=2900 zeta=0.03 m=3 seats=0.8,0.2,0.6,-0.2 sensor=0.5",
    "x" * 5000, "f=" + "9" * 5000 + " zeta=0.1", "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1 " + "junk" * 3000,
    "f=1600 " + "\u00e9" * 100, "f=1600 " + "\U0001f600" * 79, "f=1600 " + "\x01" * 30, "f=1600 " + "\u0378" * 30,
    "f=1600 zeta=0.02 m=1 seats=1,0,0,0 sensor=1; f=1 zeta=0.02 m=1 seats=1,0,0,0 sensor=1",
    "\udcff\udcfe",                                        # not UTF-8 (bytes 0xff 0xfe): the C's own message
]


def test_parse_gives_the_python_modes_or_refusals(lib):
    """Each text gives parse_modes' modes, every field to the last bit, or its ValueError text
    character for character (Python's spaces, repr and the echo cut included)."""
    accepted = refused = 0
    for text in GOOD_TEXTS + BAD_TEXTS:
        rc, modes, why = parse_c(lib, text)
        if text is not None and "\udcff" in text:          # Python never gets such a text: the C says why
            assert rc == 1 and why.startswith("housing_modes must be UTF-8 text (modes separated by"), why
            assert why.endswith("got '\\udcff\\udcfe'"), why
            continue
        try:
            ref = H.parse_modes(text)
        except ValueError as exc:
            assert rc == 1 and why == str(exc), f"{str(text)[:80]!r}:\n C {why[:400]!r}\n Py {str(exc)[:400]!r}"
            refused += 1
            continue
        assert rc == 0, f"{text[:80]!r}: {why}"
        assert len(modes) == len(ref) and all(same_mode(c, m) for c, m in zip(modes, ref)), text[:80]
        accepted += 1
    assert accepted == len(GOOD_TEXTS) and refused == len(BAD_TEXTS) - 1


def test_random_texts_parse_as_the_python(lib):
    """Texts assembled at random from the grammar's pieces and hostile ones (numbers in every form,
    separators, spaces of every kind, stray characters): the same modes or the same message."""
    rng = random.Random(20)
    pieces = ["f=", "zeta=", "m=", "seats=", "sensor=", "F=", "1600", "0.02", "1", "0", "-0", ".5", "1e3", "1e-3",
              "100", "-100", "100.0000000001", "1e400", "nan", "inf", ",", ",,", ";", " ", "  ", "\t", "\u3000",
              "\u00a0", "\u2028", "=", "x", "\u0661", "'", '"', "\\", "e", "+", "-", "1,0,0,0", "0.3,1,0.2,0.8"]
    for _ in range(3000):
        text = "".join(rng.choice(pieces) for _ in range(rng.randint(0, 30)))
        if rng.random() < 0.3:
            text = H.format_modes(H.DEFAULT_MODES[:rng.randint(1, 3)]) + rng.choice(["", ";", " x", ";;", " f=1"])
        rc, modes, why = parse_c(lib, text)
        try:
            ref = H.parse_modes(text)
        except ValueError as exc:
            assert rc == 1 and why == str(exc), f"{text!r}:\n C {why!r}\n Py {str(exc)!r}"
            continue
        assert rc == 0 and len(modes) == len(ref), (text, why)
        assert all(same_mode(c, m) for c, m in zip(modes, ref)), text


def test_the_parsed_text_of_any_modes_is_read_back_exactly(lib):
    """format_modes writes repr of every value: the C reads back the very doubles (as parse_modes does)."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(1, MAX_MODES + 1))
        modes = tuple(H.HousingMode(float(10 ** rng.uniform(1, 5)), float(10 ** rng.uniform(-3, math.log10(0.5))),
                                    float(10 ** rng.uniform(-3, 4)), tuple(float(v) for v in rng.uniform(-100, 100, 4)),
                                    float(rng.uniform(-100, 100)) or 1.0) for _ in range(n))
        text = H.format_modes(modes)
        rc, got, why = parse_c(lib, text)
        assert rc == 0, why
        assert all(same_mode(c, m) for c, m in zip(got, modes)) and len(got) == n, text


@pytest.mark.parametrize("text", [
    None, "", "abc", "it's", 'say "x"', "both ' and \"", "back\\slash", "\t\n\r\x1f\x7f", "\x80\x9f\xa0\xad",
    "\u00e9\u00ff\u0100", "\u0378\u2028\u2029\u200b\ufeff\ue000", "\U0001f600\U000e0001\U0010ffff", "\u3000x",
    "x" * 80, "x" * 81, "x" * 5000, "\u00e9" * 81, "\x01" * 20, "\x01" * 21, "\x01" * 80, "'" * 79 + '"', "\\" * 40,
    "\\" * 41, "\U0001f600" * 90, "\U000e0001" * 9,
])
def test_echo_text_is_pythons(lib, text):
    out = ctypes.create_string_buffer(MSG)
    lib.hc_echo_text(_enc(text), out, MSG)
    assert _dec(out.value) == H.echo_text(text)


@pytest.mark.parametrize("text", ["abc", "it's", "\u0378\u2028\U0001f600\x85", "x" * 300, "\u00e9" * 300])
def test_the_shared_str_repr_is_pythons_or_cut_and_marked(lib, text):
    """pt_str_repr (faults.c's messages use it): Python's repr, or cut at the buffer marked '...'."""
    raw = _enc(text)
    for size in (4096, 64):
        out = ctypes.create_string_buffer(size)
        lib.pt_str_repr(raw, len(raw), out, size)
        got = _dec(out.value)
        if len(repr(text).encode()) < size:
            assert got == repr(text)
        else:
            assert got.endswith("...") and repr(text).startswith(got[:-3]) and len(out.value) < size


def test_format_g_is_pythons(lib):
    rng = np.random.default_rng(3)
    values = [0.0, -0.0, 1.0, 1e5, 1e-5, 123456.0, 1234567.0, 0.0001, 0.00001234, 9.9995, 9.9996, 99950.0, 6.56e7,
              6.5649999e7, 1e16, 1e-300, 5e-324, 1.7976931348623157e308, -2.5, 0.000395, 65600.0, float("inf"),
              -float("inf"), float("nan")]
    values += list(10 ** rng.uniform(-30, 30, 400) * rng.choice([-1, 1], 400))
    out = ctypes.create_string_buffer(80)
    for v in values:
        for p in (1, 3, 6, 17):
            lib.pt_format_g(v, p, out, 80)
            assert out.value.decode() == format(v, f".{p}g"), (v, p)


SEAT_CASES = [
    (H.DEFAULT_MODES, 6.56e7, 6.56e7), (H.DEFAULT_MODES, 1e15, 1e15), (H.DEFAULT_MODES, 6.56e7, 1e14),
    (H.DEFAULT_MODES, 1e14, 6.56e7), (H.DEFAULT_MODES, 0.0, 0.0), (H.DEFAULT_MODES, float("inf"), 1.0),
    ("f=10 zeta=0.001 m=0.001 seats=0,100,0,0 sensor=100", 6.56e7, 6.56e7),
    ("f=10 zeta=0.001 m=0.001 seats=0,0,0,100 sensor=100", 6.56e7, 6.56e7),
    ("f=100 zeta=0.01 m=0.01 seats=1,2,3,4 sensor=1; f=200 zeta=0.01 m=0.01 seats=4,3,2,1 sensor=1", 1e9, 2e9),
    ("f=100 zeta=0.01 m=1 seats=1,1,1,1 sensor=1; f=100 zeta=0.01 m=1 seats=1,1,1,1 sensor=1", 4e8, 4e8),  # a tie
    ("f=100 zeta=0.01 m=1 seats=1,0,0,0 sensor=1; f=200 zeta=0.01 m=1 seats=1,0,0,0 sensor=1; "
     "f=400 zeta=0.01 m=1 seats=2,0,0,0 sensor=1", 1e8, 1e8),              # 12.5 % ties of the .0f rounding
    ("f=10 zeta=0.001 m=0.001 seats=1e-200,0,0,0 sensor=1", 6.56e7, 6.56e7),  # parts underflow: c = 0
]


@pytest.mark.parametrize("case", range(len(SEAT_CASES)))
def test_seat_stiffness_problem_is_pythons(lib, case):
    modes, kp, kg = SEAT_CASES[case]
    modes = H.parse_modes(modes) if isinstance(modes, str) else modes
    why = ctypes.create_string_buffer(MSG)
    rc = lib.hc_seat_stiffness_problem(c_modes(modes), len(modes), kp, kg, b"observer", why, MSG)
    ref = H.seat_stiffness_problem(modes, (kp, kg), what="observer")
    assert (rc, _dec(why.value)) == (int(bool(ref)), ref)


def test_seat_stiffness_problem_of_random_modes_is_pythons(lib):
    """fsum, the first largest part and the rounding of every printed number, over random mode sets."""
    rng = np.random.default_rng(11)
    why = ctypes.create_string_buffer(MSG)
    n_refused = 0
    for _ in range(2000):
        n = int(rng.integers(1, MAX_MODES + 1))
        modes = tuple(H.HousingMode(float(10 ** rng.uniform(1, 3)), 0.02, float(10 ** rng.uniform(-3, 1)),
                                    tuple(float(v) for v in rng.choice([0.0, 1.0], 4) * rng.uniform(-100, 100, 4)),
                                    1.0) for _ in range(n))
        kp, kg = (float(10 ** rng.uniform(1, 8)) for _ in range(2))
        rc = lib.hc_seat_stiffness_problem(c_modes(modes), n, kp, kg, b"housing_modes", why, MSG)
        ref = H.seat_stiffness_problem(modes, (kp, kg))
        assert (rc, _dec(why.value)) == (int(bool(ref)), ref)
        n_refused += rc
    assert 100 < n_refused < 1900          # both outcomes exercised


def _slave_housing_chain():
    spec = importlib.util.spec_from_file_location(
        "GearPair_slave", Path(gearte_build.__file__).parent / "slaves" / "GearPair.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.GearPair.housing_chain


@pytest.mark.parametrize("text", ["", D, "f=1600 zeta=0.02 m=2 seats=0.3,1,0.2,0.8 sensor=1", "f=1", "f=1600 zeta=0.9",
                                  "f=10 zeta=0.001 m=0.001 seats=0,100,0,0 sensor=100", ";;", "x" * 300,
                                  "f=1600 zeta=0.02 m=1 seats=0,0,0,0 sensor=1 \U0001f600"])
@pytest.mark.parametrize("housing", [0, 1, 2])
@pytest.mark.parametrize("preset", ["rig", "table2"])
def test_fmu_parameters_give_the_slaves_chain_or_message(lib, text, housing, preset):
    """hc_from_fmu_parameters is the pythonfmu slave's housing_chain: the same chain (modes, coupling)
    or its message character for character."""
    p = get_preset(preset)
    fake = types.SimpleNamespace(physics=types.SimpleNamespace(housing=H), housing_modes=text, housing=housing)
    chain = HcChain()
    why = ctypes.create_string_buffer(MSG)
    rc = lib.hc_from_fmu_parameters(_enc(text), housing, p.bearing_stiffness_N_per_m, ctypes.byref(chain), why, MSG)
    try:
        ref = _slave_housing_chain()(fake, p)
    except ValueError as exc:
        assert rc == 1 and _dec(why.value) == str(exc)
        return
    assert rc == 0, why.value
    if ref is None:
        assert housing == 0
        return
    assert chain.coupling == H.COUPLINGS.index(ref.coupling) + 1
    assert chain.n_modes == len(ref.modes) and all(same_mode(c, m) for c, m in zip(chain.modes, ref.modes))


MODE_SETS = {
    "default": H.DEFAULT_MODES,
    "one mode": H.parse_modes("f=1600 zeta=0.02 m=2 seats=0.3,1,0.2,0.8 sensor=1"),
    "eight modes": H.parse_modes("; ".join(f"f={500 + 1234.5 * i} zeta={0.001 + 0.06 * i} m={0.5 + i} "
                                           f"seats={(-1) ** i * 0.3},{1 - 0.1 * i},{0.05 * i},{-0.8 + 0.2 * i} "
                                           f"sensor={0.7 - 0.1 * i}" for i in range(8))),
    "bounds": H.parse_modes("f=10 zeta=0.5 m=1e4 seats=100,-100,0,1e-3 sensor=-100; "
                            "f=1e5 zeta=0.001 m=0.001 seats=-0,0,0,1 sensor=1e-3"),
}
FILTERS = [dict(), dict(aa_kind="butterworth"), dict(aa_order=5), dict(aa_order=4, aa_passband_Hz=1234.5),
           dict(aa_kind="butterworth", aa_order=7, aa_passband_Hz=3000.0), dict(aa_order=6, aa_passband_Hz=2e3),
           dict(sensor_resonance_Hz=1e3, sensor_damping_ratio=0.7, sample_rate_Hz=5e4, aa_passband_Hz=2.4e4)]


def c_chain(lib, chain: H.HousingChain):
    c = HcChain()
    lib.hc_chain_init(ctypes.byref(c), c_modes(chain.modes), len(chain.modes),
                      H.COUPLINGS.index(chain.coupling) + 1)
    for f in ("sensor_resonance_Hz", "sensor_damping_ratio", "sensitivity_V_per_m_s2", "aa_passband_Hz",
              "aa_ripple_dB", "aa_stopband_dB", "sample_rate_Hz"):
        setattr(c, f, getattr(chain, f))
    c.aa_kind, c.aa_order = KINDS[chain.aa_kind], chain.aa_order
    return c


def c_matrices(lib, c: HcChain):
    m = HcMatrices()
    why = ctypes.create_string_buffer(MSG)
    assert lib.hc_build(ctypes.byref(c), ctypes.byref(m), why, MSG) == 0, why.value
    n = m.n

    def arr(name, rows, cols):
        return np.ctypeslib.as_array(getattr(m, name))[:rows * cols].reshape(rows, cols).copy()

    return m, dict(A=arr("A", n, n), B=arr("B", n, 4), C=arr("C", 1, n), S=arr("S", 8, n), M_h=arr("M_h", n, n),
                   D_h=arr("D_h", n, n))


def test_the_default_chain_is_housing_chain_defaults(lib):
    c = HcChain()
    lib.hc_chain_init(ctypes.byref(c), c_modes(H.DEFAULT_MODES), 3, TWO_WAY)
    ref = c_chain(lib, H.HousingChain())
    assert bytes(c) == bytes(ref)


@pytest.mark.parametrize("filt", range(len(FILTERS)))
@pytest.mark.parametrize("modes", sorted(MODE_SETS))
@pytest.mark.parametrize("coupling", H.COUPLINGS)
def test_matrices_are_the_pythons_bit_for_bit(lib, modes, coupling, filt):
    """A_h, B_h, C_h, S, M_h, D_h equal HousingChain.observer()'s to the last bit (the module
    docstring says why no bound is needed); one-way: S all zero and hc_gm_observer's obs_S NULL, as the
    observer tuple (A, B, C) has no S."""
    chain = H.HousingChain(modes=MODE_SETS[modes], coupling=coupling, **FILTERS[filt])
    m, c = c_matrices(lib, c_chain(lib, chain))
    ob = chain.observer()
    assert m.n == chain.n_states and m.n_out == 1 and m.two_way == (coupling == "two-way")
    ref = dict(zip(("A", "B", "C", "S", "M_h", "D_h"), ob))
    if coupling == "one-way":
        assert len(ob) == 3 and not c["S"].any()
        Mh, Dh = chain.energy_forms()
        ref.update(M_h=Mh, D_h=Dh)
    for key, r in ref.items():
        assert c[key].shape == r.shape and c[key].tobytes() == np.ascontiguousarray(r).tobytes(), \
            f"{modes} {coupling} {FILTERS[filt]} {key}: {np.max(np.abs(c[key] - r)):.3g}"
    p = GmParams()
    lib.hc_gm_observer(ctypes.byref(m), ctypes.byref(p))
    assert (p.n_obs, p.n_obs_out) == (chain.n_states, 1)
    assert bool(p.obs_S) == (coupling == "two-way")
    assert np.ctypeslib.as_array(p.obs_C, (chain.n_states,)).tobytes() == ob[2][0].tobytes()   # a_housing's row


@pytest.mark.parametrize("kwargs", [
    dict(sensor_resonance_Hz=999.0), dict(sensor_resonance_Hz=float("nan")), dict(sensor_damping_ratio=1.0),
    dict(sensitivity_V_per_m_s2=0.0), dict(aa_order=3), dict(aa_order=9), dict(sample_rate_Hz=float("inf")),
    dict(aa_passband_Hz=5120.0), dict(aa_passband_Hz=0.0), dict(aa_passband_Hz=100.0, sample_rate_Hz=150.0),
    dict(aa_ripple_dB=3.5), dict(aa_stopband_dB=19.0), dict(aa_stopband_dB=float("nan")),
    dict(modes=(H.HousingMode(1600.0, 0.02, 1.0, (1.0, 0, 0, 0), 1.0),), aa_ripple_dB=0.1, aa_stopband_dB=70.0),
])
def test_chain_checks_are_pythons(lib, kwargs):
    """HousingChain's refusals, with its message (a valid chain: no message)."""
    good = dict(kwargs)
    c = c_chain(lib, H.HousingChain())
    for k, v in good.items():
        if k == "modes":
            continue
        setattr(c, k, v)
    why = ctypes.create_string_buffer(MSG)
    rc = lib.hc_chain_check(ctypes.byref(c), why, MSG)
    try:
        H.HousingChain(**kwargs)
    except ValueError as exc:
        assert rc == 1 and _dec(why.value) == str(exc)
        return
    assert rc == 0, why.value


def test_what_the_c_chain_refuses_and_python_builds(lib):
    """An elliptic filter of another ripple or attenuation: the Python designs it with scipy.signal,
    the C refuses it, saying so. Bad modes in a chain built by hand: HousingMode's messages."""
    why = ctypes.create_string_buffer(MSG)
    c = c_chain(lib, H.HousingChain())
    c.aa_ripple_dB = 0.5
    assert lib.hc_chain_check(ctypes.byref(c), why, MSG) == 1 and b"not natively" in why.value
    for field, value, ref in (("frequency_Hz", -1.0, "frequency_Hz must be > 0 Hz, got -1.0"),
                              ("damping_ratio", 1.0, "damping_ratio must be in (0, 1), got 1.0"),
                              ("modal_mass_kg", float("inf"), "modal_mass_kg must be > 0 kg, got inf"),
                              ("sensor_participation", float("nan"), "sensor_participation must be finite, got nan")):
        c = c_chain(lib, H.HousingChain())
        setattr(c.modes[1], field, value)
        with pytest.raises(ValueError) as exc:
            H.HousingMode(**{**H.DEFAULT_MODES[1].__dict__, field: value})
        assert str(exc.value) == ref
        assert lib.hc_chain_check(ctypes.byref(c), why, MSG) == 1 and _dec(why.value) == ref
    c = c_chain(lib, H.HousingChain())
    c.modes[0].participation[2] = float("nan")
    assert lib.hc_chain_check(ctypes.byref(c), why, MSG) == 1
    assert _dec(why.value) == ("participation must be 4 finite numbers (F_bx_p, F_by_p, F_bx_g, F_by_g), "
                               "got (0.05, 0.25, nan, 0.2)")
    for n in (0, 9):
        c = c_chain(lib, H.HousingChain())
        c.n_modes = n
        assert lib.hc_chain_check(ctypes.byref(c), why, MSG) == 1 and b"modes must be" in why.value


CHAIN_MODELS = {
    "rig two-way default modes": lambda: dict(preset="rig", fault="healthy", modes="", coupling="two-way", kw=dict(mu=0.05)),
    "rig one-way custom modes": lambda: dict(preset="rig", fault="crack:50", coupling="one-way",
                                             modes="f=1500 zeta=0.02 m=1.5 seats=0,0.5,0,0.2 sensor=1", kw={}),
    "table2 two-way eight modes, input shaft flexible": lambda: dict(
        preset="table2", fault="crack:50", coupling="two-way", modes=H.format_modes(MODE_SETS["eight modes"]),
        kw=dict(mu=0.1, k_shaft_in_Nm_per_rad=2.0e4, c_shaft_in_Nms_per_rad=1.5, inertia_shaft_in_kgm2=2e-3)),
}


@pytest.mark.parametrize("name", sorted(CHAIN_MODELS))
def test_the_chain_through_gm_build_gives_the_python_meshmodel(lib, name):
    """The C chain (parsed and built in C, as the FMU does) in GmParams: gm_build's A0 and every other
    matrix equal those of the Python's observer tuple in the same C, bit for bit, and the Python
    MeshModel's within test_native_mesh_model's bound (numpy's BLAS sums in the two-way seat columns
    of B_h C_b: |d| <= 9 eps sum_k |B_ik| |C_kj| + 2 eps |A0_ij|; elsewhere bit for bit)."""
    case = CHAIN_MODELS[name]()
    chain = H.HousingChain(modes=H.parse_modes(case["modes"]), coupling=case["coupling"])
    mm = GearPairParameters.from_preset(case["preset"], case["fault"], observer=chain, **case["kw"]).model
    p_py, keep = c_params(mm)                        # the Python's observer tuple in the C struct
    lay_py, c_py, _ = c_build(lib, p_py)
    hc = HcChain()
    why = ctypes.create_string_buffer(MSG)
    assert lib.hc_from_fmu_parameters(case["modes"].encode(), H.COUPLINGS.index(case["coupling"]) + 1,
                                      get_preset(case["preset"]).bearing_stiffness_N_per_m, ctypes.byref(hc),
                                      why, MSG) == 0, why.value
    m = HcMatrices()
    assert lib.hc_build(ctypes.byref(hc), ctypes.byref(m), why, MSG) == 0, why.value
    p_c, _ = c_params(mm)
    lib.hc_gm_observer(ctypes.byref(m), ctypes.byref(p_c))
    lay_c, c_c, _ = c_build(lib, p_c)
    assert (lay_c.n, lay_c.w0, lay_c.n_obs, lay_c.two_way) == (lay_py.n, lay_py.w0, lay_py.n_obs, lay_py.two_way)
    assert (lay_c.n, lay_c.n_obs, bool(lay_c.two_way)) == (mm.n, mm.n_obs, mm.two_way)
    for key in c_py:
        assert c_c[key].tobytes() == c_py[key].tobytes(), f"{name} {key}"
    ref, got = mm.A0, c_c["A0"]
    free = np.ones(ref.shape, dtype=bool)
    wo = slice(mm.W0, mm.W0 + mm.n_obs)
    several = np.count_nonzero(mm.C_bearing, axis=0) > 1
    free[wo, several] = False
    bound = 9 * EPS * (np.abs(np.asarray(mm.params.observer[1])) @ np.abs(mm.C_bearing)) + 2 * EPS * np.abs(ref[wo])
    assert np.all(np.abs(got[wo] - ref[wo]) <= bound), name
    assert np.array_equal(got[free], ref[free]), name
    if not mm.two_way:
        assert np.array_equal(got, ref), name
    assert np.array_equal(c_c["C_obs"], mm.C_obs) and np.array_equal(c_c["scale"], mm.scale), name


def test_constants_headers_are_generated_from_the_python():
    """The committed constants headers are what the generator writes from this checkout's Python; the
    text facts (pytext_constants.h) come from the str of the Python that built the binaries, so they are
    compared only on a Python of that version and Unicode database (another Python's differ, and
    regenerating them there would change the native sources and GUIDs)."""
    import re
    import sys
    import unicodedata

    here = gearte_native.HERE / "GearPair"
    assert (here / "housing_constants.h").read_text() == codegen.housing_constants_header()
    committed = (here / "pytext_constants.h").read_text()
    made = re.search(r"from Python (\d+)\.(\d+)'s str\s*\n \* \(Unicode ([0-9.]+):", committed)
    assert made, "pytext_constants.h names the Python and the Unicode version it was generated from"
    if (int(made[1]), int(made[2]), made[3]) != (*sys.version_info[:2], unicodedata.unidata_version):
        pytest.skip(f"pytext_constants.h was generated by Python {made[1]}.{made[2]} (Unicode {made[3]}); this is "
                    f"Python {sys.version_info[0]}.{sys.version_info[1]} (Unicode {unicodedata.unidata_version})")
    assert committed == codegen.pytext_constants_header()
