"""Faults: the grammar, the JSON schema, and what each fault does to the mesh stiffness."""

import json
import math

import numpy as np
import pytest

from gearte_physics.faults import (FAULT_CLASS_FORMS, FAULT_WORDS, BrokenTooth, CircularPit, FaultSet,
                                   Pitting, RectangularPit, RootCrack, crack_max_c1_m, fault_class_form,
                                   fault_from_class, has_physical_fault, parse_fault)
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
    ("crack:50@19", "table2", r"with the tooth an integer in \[0, 18\] \(pinion teeth\), got 'crack:50@19'"),
    ("broken@-1", "table2", r"with the tooth an integer in \[0, 18\]"),
    ("broken@150", "rig", r"with the tooth an integer in \[0, 49\]"),
    ('{"faults": [{"type": "broken", "tooth": 19}]}', "table2",
     r"faults\[0\].tooth must be an integer in \[0, 18\] \(pinion teeth\), got 19"),
    ('{"faults": [{"type": "broken", "tooth": true}]}', "table2", r"faults\[0\].tooth must be an integer"),
    ("crack", "table2", r"crack level must be given as crack:<percent>"),
    ("{not json", "table2", r"fault JSON must be valid JSON"),
])
def test_bad_specs(spec, preset, pattern):
    with pytest.raises(ValueError, match=pattern):
        parse_fault(spec, preset)


@pytest.mark.parametrize("spec", ["crack:50@", "crack:50@ ", "crack:50@x", "crack:50@-1", "crack:50@-0",
                                  "crack:50@+3", "crack:50@1.5", "crack:50@1_0", "crack:50@3 4", "crack:50@\u0663",
                                  "crack:50@19", "crack:50@99999999999999999999", "crack:50@@3", "broken@",
                                  "healthy@", "crack@"])
def test_a_tooth_that_is_no_index_is_refused_naming_the_text(spec):
    """After '@' only a tooth index is read (ASCII digits, blanks around them), never a default: an
    empty, signed, decimal, non-ASCII or too large tooth is refused with the fault text and the range
    (the tooth is read before the word: healthy@ too)."""
    with pytest.raises(ValueError) as exc:
        parse_fault(spec, "table2")
    assert str(exc.value) == ("fault must be <fault>@<tooth> with the tooth an integer in [0, 18] "
                              f"(pinion teeth), got {spec!r}")
    if "19" not in spec and "999" not in spec:
        with pytest.raises(ValueError, match="with the tooth a non-negative integer"):
            fault_class_form(spec)


@pytest.mark.parametrize("spec, preset, message", [
    ("crack:@2", "rig", "crack level must be a number (percent), got ''"),
    ("crack:", "rig", "crack level must be a number (percent), got ''"),
    ("crack::50", "table2", "crack level must be a number (percent), got ':50'"),
    ("healthy:", "table2", "fault must be plain 'healthy' (no level or tooth), got 'healthy:'"),
    ("broken:", "table2", "fault must be plain 'broken' (no level; a 100 % crack is 'crack:100'), got 'broken:'"),
])
def test_an_empty_level_is_refused(spec, preset, message):
    """A ':' with no level after it is refused, not read as the bare word (which is the rig's physical
    fault)."""
    with pytest.raises(ValueError) as exc:
        parse_fault(spec, preset)
    assert str(exc.value) == message


def test_blanks_around_the_tooth_and_leading_zeros_are_read():
    for spec in ("crack:50@ 3", "crack:50@3\t", " crack:50 @ 03 ", "crack:50@0003"):
        assert parse_fault(spec, "table2").faults[0].tooth == 3, spec
    assert parse_fault("crack:50@18", "table2").faults[0].tooth == 18
    assert fault_class_form(" crack:50 @ 03 ") == ("crack", 50.0, 3)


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


# ---- the String-free form (fault_class / fault_severity / fault_tooth) ---------------------------
@pytest.mark.parametrize("spec, preset", [
    ("healthy", "rig"), ("crack", "rig"), ("pitting", "rig"), ("broken", "rig"), ("double-crack", "rig"),
    ("crack@7", "rig"), ("double-crack@49", "rig"), ("pitting@3", "rig"), ("broken@12", "table2"),
    ("crack:50@3", "table2"), ("crack:100", "table2"), ("double-crack:12.3456789@2", "table2"),
    ("pitting:80@18", "table2"), ("crack:30", "rig"),
])
def test_string_free_form_gives_the_same_faults(spec, preset):
    """Every text of the grammar has a (class, severity, tooth) form with the same faults; the rig's
    bare words are severity 0."""
    form = fault_class_form(spec)
    assert form[0] == spec.partition(":")[0].partition("@")[0]
    assert (form[1] == 0) == (":" not in spec)
    text = fault_from_class(*form)
    assert parse_fault(text, preset).faults == parse_fault(spec, preset).faults
    assert fault_class_form(text) == form                     # and back
    assert text == spec.replace("@0", "")                     # the canonical text (tooth 0 unwritten)


def test_string_free_form_refusals_name_the_parameter():
    assert fault_class_form('{"faults": []}') is None          # JSON: no String-free form
    with pytest.raises(ValueError, match=r"fault_severity must be 0 for fault_class healthy, got 5"):
        fault_from_class("healthy", 5.0)
    with pytest.raises(ValueError, match=r"fault_severity must be 0 for fault_class broken, got 10"):
        fault_from_class("broken", 10.0, 2)
    with pytest.raises(ValueError, match=r"fault_severity must be a finite percentage >= 0"):
        fault_from_class("crack", -1.0)
    with pytest.raises(ValueError, match=r"fault_class must be one of healthy, crack"):
        fault_from_class("wear")
    # severity 0 is the preset's physical fault: the rig has all four, table2 only "broken"
    assert [w for w in FAULT_WORDS if has_physical_fault(w, "rig")] == ["crack", "pitting", "broken", "double-crack"]
    assert [w for w in FAULT_WORDS if has_physical_fault(w, "table2")] == ["broken"]
    with pytest.raises(ValueError, match=r"crack level must be given as crack:<percent> for preset table2"):
        parse_fault(fault_from_class("crack", 0.0, 3), "table2")


def test_string_free_table_is_the_one_in_docs():
    """docs/faults.md's table is FAULT_CLASS_FORMS row by row (fault_class = row + 1)."""
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "faults.md").read_text()

    def cell(text):
        return text.replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;")

    assert [f.word for f in FAULT_CLASS_FORMS] == list(FAULT_WORDS)
    for i, f in enumerate(FAULT_CLASS_FORMS):
        severity = "refused (must be 0)" if f.levels == "0" else f"{f.levels}: {f.severity}"
        row = f"| {i + 1} | `{f.word}` | {cell(severity)} | {cell(f.zero)} |"
        assert row in page, row


# ---- effect on stiffness -------------------------------------------------------------------------
def test_crack_monotonic_and_local(healthy):
    t = 3
    w = window(healthy, t)
    prev = healthy.k_total_N_per_m[w]
    for spec in ("crack:10@3", "crack:30@3", "crack:50@3", "crack:70@3"):
        m = ms(spec)
        k = m.k_total_N_per_m
        assert np.all(k[w] < prev), spec  # strictly lower than the previous level over the window
        # bit-equal: a healthy tooth's compliances are the same operations on the same inputs in both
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
    # bit-equal: a crack never enters these terms: the same operations on the same inputs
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


# ---- the rig's pits by hand ------------------------------------------------------------------------
# The rig's pitting (paper §5): three pits 4, 2, 4 mm along the 16 mm face, over the top 2 mm of the
# tooth (r 24.0-26.0 mm: the whole active flank, which starts at r = 24.19 mm), 1 mm deep. Contact is
# left on 16 - 10 = 6 mm of face at every contact position of the pitted tooth.
def _rig_pits():
    return parse_fault("pitting", "rig").faults[0]


def _composite_section_mm(t_mm, intact_mm=6.0, pitted_mm=10.0, depth_mm=1.0):
    """(A mm^2, I mm^4) of a section of full thickness t: intact strips plus the wall left behind the
    pits (thickness t - depth, none where the pit goes through), about its own centroid."""
    parts = [(intact_mm, t_mm, t_mm / 2.0)]                      # (width, thickness, centre from back face)
    if t_mm > depth_mm:
        parts.append((pitted_mm, t_mm - depth_mm, (t_mm - depth_mm) / 2.0))
    area = sum(b * d for b, d, _ in parts)
    zbar = sum(b * d * c for b, d, c in parts) / area
    return area, sum(b * d ** 3 / 12.0 + b * d * (c - zbar) ** 2 for b, d, c in parts)


def test_rig_pit_section_is_the_composite_section():
    """The pitted section = 6 mm of full tooth + 10 mm of the wall behind the pits, about ITS centroid.
    (Before: each pit shifted the centroid alone, the three pits together removed ~2 % less inertia.)"""
    from gearte_physics.faults import tooth_section, y_at_radius_m

    g = RIG.pinion
    sec = tooth_section(g, _rig_pits())
    for r_mm in (24.1, 24.5, 25.0, 25.5, 25.9):
        y = y_at_radius_m(g, r_mm * 1e-3)
        h = g.half_thickness_at_y_m(y)
        area, inertia = sec.area_inertia(np.array([y]), np.array([h]))
        a_mm, i_mm = _composite_section_mm(2.0 * h * 1e3)
        assert area[0] * 1e6 == pytest.approx(a_mm, rel=1e-12), r_mm
        assert inertia[0] * 1e12 == pytest.approx(i_mm, rel=1e-12), r_mm
    # r = 24.5 mm: t = 1.8665 mm -> A = 6 x 1.8665 + 10 x 0.8665 = 19.86 mm^2 (healthy 16 t = 29.86),
    # I = 5.015 mm^4 (healthy 16 t^3/12 = 8.670); above r ~ 25.75 mm (t < 1 mm) the pits go through
    # the tooth: A = 6 t, I = 6 t^3/12 (r = 26.0: t = 0.775 mm, A = 4.65 mm^2, I = 0.233 mm^4).
    for r_mm, t_mm, a_mm, i_mm in ((24.5, 1.8665, 19.86, 5.015), (26.0, 0.7754, 4.652, 0.2331)):
        y = y_at_radius_m(g, r_mm * 1e-3)
        t = 2 * g.half_thickness_at_y_m(y) * 1e3
        assert t == pytest.approx(t_mm, abs=1e-4)
        assert _composite_section_mm(t) == pytest.approx((a_mm, i_mm), rel=1e-3)


def test_rig_pitted_pair_by_hand():
    """At mid single contact of the pitted tooth (the pitted pair carries the whole load), each
    compliance by hand against the model (fast path):

    - Hertz on the 6 mm left: kh = pi E L / (4 (1 - nu^2)) = pi 2.06e11 0.006 / 3.64 = 1.0668e9 N/m
      (healthy, 16 mm: 2.8447e9);
    - pinion bending, shear, axial: the potential-energy integrals from the root section to the contact
      section, ``int (Rb - cos a1 Y)^2 / (E I) dY``, ``1.2 cos^2 a1 int dY / (G A)``,
      ``sin^2 a1 int dY / (E A)``, with the composite section above (quad, here);
    - fillet foundation: unchanged (the body under the pits is whole);
    - gear: unchanged.
    """
    from scipy.integrate import quad

    from gearte_physics.faults import y_at_radius_m

    pair, g = RIG, RIG.pinion
    E, nu = pair.youngs_modulus_Pa, pair.poisson_ratio
    G = E / (2 * (1 + nu))
    P, D = pair.mesh_period_rad, pair.double_contact_rad
    phi = D + 0.5 * (P - D)
    a1 = float(pair.contact_angles_rad(phi)[0])
    rb, a2 = g.base_radius_m, g.alpha2_rad
    # involute section at Tian's variable a: centre-line coordinate Y, half thickness h, |dY/da|
    Y = lambda a: rb * (math.cos(a) - (a2 - a) * math.sin(a))          # noqa: E731
    hh = lambda a: rb * (math.sin(a) + (a2 - a) * math.cos(a))         # noqa: E731
    dY = lambda a: rb * (a2 - a) * math.cos(a)                         # noqa: E731
    y_pit = y_at_radius_m(g, 24.0e-3)                                  # bottom of the pits

    def sec(a):
        if Y(a) < y_pit:
            t = 2 * hh(a)
            return t * g.width_m, t ** 3 * g.width_m / 12
        am, im = _composite_section_mm(2 * hh(a) * 1e3)
        return am * 1e-6, im * 1e-12

    c = math.cos(a1)
    lo, hi = -a1, g.alpha_root_rad
    brk = [g.alpha_y_rad(y_pit)]
    bend = quad(lambda a: (rb - c * Y(a)) ** 2 * dY(a) / (E * sec(a)[1]), lo, hi, points=brk, epsrel=1e-10)[0]
    shear = quad(lambda a: 1.2 * c * c * dY(a) / (G * sec(a)[0]), lo, hi, points=brk, epsrel=1e-10)[0]
    axial = quad(lambda a: math.sin(a1) ** 2 * dY(a) / (E * sec(a)[0]), lo, hi, points=brk, epsrel=1e-10)[0]
    kh = math.pi * E * 0.006 / (4 * (1 - nu ** 2))
    assert kh == pytest.approx(1.0668e9, rel=1e-4)

    f = _rig_pits()
    model = pair_compliances(pair, [phi], f)
    healthy = pair_compliances(pair, [phi])
    assert 1 / model["hertz"][0] == pytest.approx(kh, rel=1e-12)
    assert 1 / healthy["hertz"][0] == pytest.approx(kh * 16 / 6, rel=1e-12)
    for name, hand in (("bending_pinion", bend), ("shear_pinion", shear), ("axial_pinion", axial)):
        assert model[name][0] == pytest.approx(hand, rel=1e-4), name
    for name in ("fillet_pinion", "bending_gear", "shear_gear", "axial_gear", "fillet_gear"):
        assert model[name][0] == healthy[name][0], name
    # the pair and the mesh (single contact: the mesh stiffness is this pair's)
    k_pair = 1 / (1 / kh + bend + shear + axial + sum(healthy[n][0] for n in
                                                        ("fillet_pinion", "bending_gear", "shear_gear",
                                                         "axial_gear", "fillet_gear")))
    ms_p = mesh_stiffness(pair, parse_fault("pitting", "rig"), points_per_mesh=200)
    i = int(round(phi / (P / 200)))                    # sample at phi (tooth 0, slot 0, single contact)
    k_model = float(1 / sum(pair_compliances(pair, [i * P / 200], f)[n][0] for n in COMPONENTS))
    assert ms_p.k_total_N_per_m[i] == pytest.approx(k_model, rel=1e-12)
    assert k_model == pytest.approx(k_pair, rel=2e-3)  # phi vs the nearest sample
    # 1.69e8 N/m against 1.98e8 healthy: -14.7 %; Hertz alone accounts for 11.6 % of the pair's compliance
    k_healthy = 1 / sum(healthy[n][0] for n in COMPONENTS)
    assert k_pair == pytest.approx(1.693e8, rel=2e-3) and k_healthy == pytest.approx(1.985e8, rel=2e-3)


def test_rig_pitting_quasi_static_te_change_at_10Nm():
    """Quasi-static TE change of the rig's pits at 10 N·m, by hand and from the static equilibrium.

    At 10 N·m on the output shaft the pinion carries T = 10 x 50/150 = 3.333 N·m, a mesh force
    F = T / Rb1 = 3.333 / 0.0234923 = 141.89 N. Quasi-statically TE = F/k + 2F/k_bearing (+ shaft twist),
    so the pits change TE by F (1/k_pitted - 1/k_healthy): at mid single contact (previous test)
    141.89 x (1/1.693e8 - 1/1.985e8) = 0.123 um; the largest change, near the pitted tooth's tip at
    the end of its single contact, 0.130 um.

    The bracket (the same potential-energy beam model, two limits of how the loaded 6 mm share the
    load with the rest of the face):
    - Hertz alone on 6 mm: F (16/6 - 1) / kh16 = 141.89 x 1.667 / 2.845e9 = 0.083 um (lower);
    - the section model (the paper's, Liang et al.'s): the face acts as one beam, plane sections across
      all 16 mm: the stiffest kinematics the tooth allows, a lower bound on the compliance: 0.123 um;
    - independent slices (no shear transfer across the face: a statically admissible stress field, an
      upper bound on the compliance): the pinion, Hertz and the gear loaded on 6 mm only,
      c = 16/6 (c_h + c_pinion) + 20/6 c_gear: 1.41 um at mid single contact, 1.42 um at most.
    The truth (a plate loaded on strips) lies between 0.12 and 1.4 um; a hand estimate with effective
    widths (0.5-1.2 um) is the slice limit.
    """
    from gearte_physics.mesh_model import U, equilibrium_state
    from gearte_physics.mesh_params import GearPairParameters

    pair = RIG
    rb1 = pair.pinion.base_radius_m
    F = 10.0 * 50 / 150 / rb1
    assert F == pytest.approx(141.89, rel=1e-4)
    P, D = pair.mesh_period_rad, pair.double_contact_rad
    phi = D + 0.5 * (P - D)
    te = {}
    for spec in ("healthy", "pitting"):
        prm = GearPairParameters.from_preset("rig", parse_fault(spec, "rig"))
        te[spec] = equilibrium_state(prm, 2 * math.pi * 10, 10.0 / 3.0, 10.0, phi)[U]
    d_te = te["pitting"] - te["healthy"]
    assert d_te == pytest.approx(F * (1 / 1.693e8 - 1 / 1.985e8), rel=0.01)
    assert d_te == pytest.approx(0.123e-6, rel=0.01)
    # the bracket at the same contact position
    h = pair_compliances(pair, [phi])
    c_h = h["hertz"][0]
    c_pin = sum(h[n][0] for n in COMPONENTS if n.endswith("_pinion"))
    c_gear = sum(h[n][0] for n in COMPONENTS if n.endswith("_gear"))
    hertz_only = F * c_h * (16 / 6 - 1)
    slices = F * ((16 / 6) * (c_h + c_pin) + (20 / 6) * c_gear - (c_h + c_pin + c_gear))
    assert hertz_only == pytest.approx(0.083e-6, rel=0.01) and slices == pytest.approx(1.41e-6, rel=0.01)
    assert hertz_only < d_te < slices
    # the largest change over the revolution: near the tip, end of the pitted tooth's single contact
    ppm = 200
    kh = mesh_stiffness(pair, parse_fault("healthy", "rig"), points_per_mesh=ppm).k_total_N_per_m
    kp = mesh_stiffness(pair, parse_fault("pitting", "rig"), points_per_mesh=ppm).k_total_N_per_m
    assert np.max(F / kp - F / kh) == pytest.approx(0.130e-6, rel=0.01)


def test_rig_pitting_word_is_its_written_out_json():
    """docs/faults.md writes the bare word `pitting` (preset rig) out as JSON: the same pits, r 24.0-26.0
    mm, covering the whole active flank (start of active profile r = 24.19 mm)."""
    from gearte_physics.faults import y_at_radius_m

    text = json.dumps({"faults": [{"type": "pitting", "tooth": 0, "pits": [
        {"shape": "rectangular", "face_length_mm": fl, "radial_extent_mm": 2.0, "depth_mm": 1.0}
        for fl in (4.0, 2.0, 4.0)]}]})
    assert parse_fault(text, "rig").faults == parse_fault("pitting", "rig").faults
    g = RIG.pinion
    sap_m = math.hypot(g.base_radius_m, RIG.loa_start_m)
    assert sap_m == pytest.approx(24.19e-3, abs=5e-6)
    pit = parse_fault("pitting", "rig").faults[0].pits[0]
    assert pit.y_min_m == pytest.approx(y_at_radius_m(g, 24.0e-3))
    assert pit.y_min_m < y_at_radius_m(g, sap_m)                   # the pits start below the active flank
    assert pit.y_max_m == pytest.approx(y_at_radius_m(g, 26.0e-3))
