"""Faults: the grammar, the JSON schema, and what each fault does to the mesh stiffness."""

import json
import math

import numpy as np
import pytest

from gearte_physics.faults import (BrokenTooth, CircularPit, FaultSet, Pitting, RectangularPit,
                                   RootCrack, crack_max_c1_m, parse_fault)
from gearte_physics.presets import get_preset
from gearte_physics.stiffness import COMPONENTS, mesh_stiffness, pair_compliances

T2 = get_preset("table2").pair
RIG = get_preset("rig").pair
PPM = 100


def ms(spec, preset="table2", ppm=PPM):
    pair = get_preset(preset).pair
    return mesh_stiffness(pair, parse_fault(spec, preset), points_per_mesh=ppm)


@pytest.fixture(scope="module")
def healthy():
    return ms("healthy")


def window(m, tooth):
    """Samples where pinion tooth `tooth` is in contact (either slot)."""
    return (m.pinion_tooth == tooth).any(axis=1)


def single_window(m, tooth):
    """Samples where only pinion tooth `tooth` carries load."""
    return (m.pinion_tooth[:, 0] == tooth) & ~m.in_contact[:, 1]


# ---- grammar -------------------------------------------------------------------------------------
def test_parse_words():
    assert parse_fault("healthy", "table2").is_healthy
    f = parse_fault("crack:50@3", "table2").faults[0]
    assert isinstance(f, RootCrack) and f.tooth == 3
    assert f.c1_m == pytest.approx(crack_max_c1_m(T2.pinion)) and f.c2_m == 0
    assert isinstance(parse_fault("broken@4", "table2").faults[0], BrokenTooth)
    assert isinstance(parse_fault("crack:100", "table2").faults[0], BrokenTooth)
    d = parse_fault("double-crack:30@17", "table2")
    assert sorted(x.tooth for x in d.faults) == [0, 17]  # 17 and 19 mod 19, one healthy tooth between
    assert isinstance(parse_fault("pitting:80", "table2").faults[0], Pitting)


def test_table3_levels():
    # geometry gives c1max = h_root / sin 45 = 3.905 mm (the paper's Table 3 prints 3.911 mm)
    c1max = crack_max_c1_m(T2.pinion)
    assert c1max == pytest.approx(3.911e-3, rel=3e-3)
    for pct, c1, c2 in ((10, 0.2, 0), (30, 0.6, 0), (50, 1.0, 0), (70, 1.0, 0.4)):
        f = parse_fault(f"crack:{pct}", "table2").faults[0]
        assert f.c1_m == pytest.approx(c1 * c1max) and f.c2_m == pytest.approx(c2 * c1max, abs=1e-12)
        assert f.inclination_rad == pytest.approx(math.radians(45))


def test_rig_words():
    c = parse_fault("crack", "rig").faults[0]
    assert c.c1_m == pytest.approx(0.2e-3) and c.inclination_rad == pytest.approx(math.pi / 2)
    d = parse_fault("double-crack@49", "rig")
    assert sorted(x.tooth for x in d.faults) == [1, 49]
    p = parse_fault("pitting", "rig").faults[0]
    assert [q.face_length_m for q in p.pits] == pytest.approx([4e-3, 2e-3, 4e-3])
    assert all(isinstance(q, RectangularPit) and q.depth_m == pytest.approx(1e-3) for q in p.pits)
    assert isinstance(parse_fault("broken", "rig").faults[0], BrokenTooth)


def test_json_roundtrip(tmp_path):
    fs = FaultSet((RootCrack(2, 1.5e-3, 0.0, math.radians(30)), BrokenTooth(5),
                   Pitting(9, (CircularPit(T2.pinion.pitch_radius_m * 0.998, 0.8e-3, 0.4e-3, 3),))))
    text = json.dumps(fs.to_dict())
    back = parse_fault(text, "table2")
    assert [type(f) for f in back.faults] == [RootCrack, BrokenTooth, Pitting]
    assert back.faults[0].c1_m == pytest.approx(1.5e-3)
    assert back.faults[2].pits[0].count == 3
    obj = {"faults": [{"type": "crack", "tooth": 1, "level_pct": 30},
                      {"type": "pitting", "tooth": 6, "pits": [
                          {"shape": "rectangular", "face_length_mm": 5, "radial_extent_mm": 1.5,
                           "depth_mm": 0.5}]}]}
    fs2 = parse_fault(obj, "table2")
    assert fs2.faults[0].c1_m == pytest.approx(0.6 * crack_max_c1_m(T2.pinion))


# ---- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize("spec, preset, pattern", [
    ("crack:120", "table2", r"crack level must be in \(0, 100\] %, got 120"),
    ("crack:-5", "table2", r"crack level must be in \(0, 100\] %"),
    ("double-crack:101", "table2", r"double-crack level must be in \(0, 100\] %"),
    ("pitting:40", "table2", r"pitting level must be one of 30, 50, 80 %"),
    ("wear", "table2", r"fault must be one of healthy, crack, pitting, broken, double-crack"),
    ("crack:50@19", "table2", r"tooth must be in \[0, 18\]"),
    ("broken@-1", "table2", r"tooth must be in \[0, 18\]"),
    ("broken@150", "rig", r"tooth must be in \[0, 49\]"),
    ("crack", "table2", r"crack level must be given as crack:<percent>"),
    ("{not json", "table2", r"fault JSON must be valid JSON"),
])
def test_bad_specs(spec, preset, pattern):
    with pytest.raises(ValueError, match=pattern):
        parse_fault(spec, preset)


def test_bad_physical_faults():
    g = T2.pinion
    with pytest.raises(ValueError, match=r"depth_m must be in \(0, .*\) m \(less than the tooth thickness"):
        parse_fault(FaultSet((Pitting(0, (CircularPit(g.pitch_radius_m, 1e-3, 6e-3, 2),)),)), "table2")
    with pytest.raises(ValueError, match=r"c1_m must be in \(0, "):
        parse_fault(FaultSet((RootCrack(0, 5e-3),)), "table2")
    with pytest.raises(ValueError, match=r"pit face coverage must be < face width"):
        parse_fault(FaultSet((Pitting(0, (CircularPit(g.pitch_radius_m, 1e-3, 0.5e-3, 9),)),)), "table2")
    with pytest.raises(ValueError, match=r"tooth must be different for each fault"):
        FaultSet((BrokenTooth(1), RootCrack(1, 1e-3)))
    with pytest.raises(ValueError, match=r"faults\[0\].type must be one of crack, pitting, broken"):
        parse_fault('{"faults": [{"type": "wear", "tooth": 0}]}', "table2")


# ---- effect on stiffness -------------------------------------------------------------------------
def test_crack_monotonic_and_local(healthy):
    t = 3
    w = window(healthy, t)
    prev = healthy.k_total_N_per_m[w]
    for spec in ("crack:10@3", "crack:30@3", "crack:50@3", "crack:70@3"):
        m = ms(spec)
        k = m.k_total_N_per_m
        assert np.all(k[w] < prev), spec  # strictly lower than the previous level over the window
        np.testing.assert_array_equal(k[~w], healthy.k_total_N_per_m[~w])  # healthy teeth untouched
        prev = k[w]


def test_crack_50_single_contact_drop(healthy):
    m = ms("crack:50@3")
    s = single_window(m, 3)
    drop = 1 - m.k_total_N_per_m[s].min() / healthy.k_total_N_per_m[s].min()
    assert 0.15 <= drop <= 0.45


def test_crack_changes_only_bending_shear_axial():
    f = parse_fault("crack:30", "table2").faults[0]
    phi = np.linspace(0, T2.contact_duration_rad, 5)
    h, c = pair_compliances(T2, phi), pair_compliances(T2, phi, f)
    for k in ("hertz", "fillet_pinion", "bending_gear", "shear_gear", "axial_gear", "fillet_gear"):
        np.testing.assert_array_equal(h[k], c[k])
    assert np.all(c["bending_pinion"] > h["bending_pinion"])


def test_broken(healthy):
    m = ms("broken@5")
    w = window(m, 5)
    slot = m.pinion_tooth == 5
    double = slot.any(axis=1) & m.in_contact.all(axis=1)     # the broken tooth's double-contact rows
    single = slot[:, 0] & ~m.in_contact[:, 1]                # its single-contact stretch
    assert m.in_contact[slot].all() and double.any() and single.any()
    assert (m.k_pair_N_per_m[slot & double[:, None]] == 0).all()
    other = np.where(slot[:, 0], m.k_pair_N_per_m[:, 1], m.k_pair_N_per_m[:, 0])
    np.testing.assert_allclose(m.k_total_N_per_m[double], other[double])  # only the other pair carries
    # single-contact stretch: the neighbours' extended contact, from the leaving pair's exit value to
    # the entering pair's entry value, finite, and more compliant than the healthy tooth there
    k_single = m.k_total_N_per_m[single]
    ends = sorted((m.k_total_N_per_m[np.flatnonzero(single)[0] - 1],
                   m.k_total_N_per_m[np.flatnonzero(single)[-1] + 1]))
    assert np.all(k_single > 0) and np.all(k_single >= 0.98 * ends[0]) and np.all(k_single <= 1.02 * ends[1])
    assert np.all(k_single < healthy.k_total_N_per_m[single])
    np.testing.assert_array_equal(m.k_total_N_per_m[~w], healthy.k_total_N_per_m[~w])


def test_pitting_lowers_less_than_crack(healthy):
    w = window(healthy, 2)
    base = healthy.k_total_N_per_m[w].mean()
    for lvl in (30, 50):
        kp = ms(f"pitting:{lvl}@2").k_total_N_per_m
        kc = ms(f"crack:{lvl}@2").k_total_N_per_m
        assert kp[w].mean() < base  # pitting lowers the stiffness
        assert np.all(kp[w] <= healthy.k_total_N_per_m[w])
        assert base - kp[w].mean() < base - kc[w].mean()  # but less than a crack of the same level
        np.testing.assert_array_equal(kp[~w], healthy.k_total_N_per_m[~w])
    k80, k50 = ms("pitting:80@2").k_total_N_per_m, ms("pitting:50@2").k_total_N_per_m
    assert k80[w].mean() < k50[w].mean()


def test_double_crack_two_windows(healthy):
    m = ms("double-crack:50@4")
    diff = ~np.isclose(m.k_total_N_per_m, healthy.k_total_N_per_m, rtol=1e-12, atol=0)
    affected = set(np.unique(m.pinion_tooth[diff][m.pinion_tooth[diff] >= 0]))
    w4, w6, w5 = window(m, 4), window(m, 6), window(m, 5)
    assert diff[w4].any() and diff[w6].any()
    only5 = w5 & ~w4 & ~w6  # tooth 5's own single-contact stretch: healthy
    assert only5.any() and not diff[only5].any()
    assert not diff[~(w4 | w6)].any()
    assert {4, 6} <= affected


def test_rig_faults():
    h = ms("healthy", "rig", 40)
    for word in ("crack", "pitting", "double-crack", "broken"):
        m = ms(word, "rig", 40)
        assert m.k_total_N_per_m.mean() < h.k_total_N_per_m.mean(), word
        assert np.all(m.k_total_N_per_m <= h.k_total_N_per_m * (1 + 1e-12))


@pytest.mark.parametrize("spec, preset", [("crack:30", "table2"), ("crack:70", "table2"),
                                          ("pitting:80", "table2"), ("crack", "rig"),
                                          ("pitting", "rig")])
def test_exact_vs_fast_faulty(spec, preset):
    pair = get_preset(preset).pair
    f = parse_fault(spec, preset).faults[0]
    phi = np.linspace(0, pair.contact_duration_rad, 7)
    fast, exact = pair_compliances(pair, phi, f), pair_compliances(pair, phi, f, method="exact")
    for c in COMPONENTS:
        np.testing.assert_allclose(fast[c], exact[c], rtol=1e-3, err_msg=c)
