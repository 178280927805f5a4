"""Healthy mesh stiffness: the reference envelope, the exact path, the architecture contract."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gearte_physics.faults import parse_fault
from gearte_physics.geometry import GearGeometry, GearPair
from gearte_physics.presets import get_preset
from gearte_physics.stiffness import (COMPONENTS, hertz_stiffness_N_per_m, mesh_stiffness,
                                      pair_compliances, tooth_compliances)

TABLE2 = get_preset("table2").pair
RIG = get_preset("rig").pair


@pytest.fixture(scope="module")
def healthy():
    return mesh_stiffness(TABLE2, parse_fault("healthy", "table2"), points_per_mesh=200)


def test_envelope(healthy):
    k = healthy.k_total_N_per_m
    assert 2.95e8 <= k.max() <= 3.35e8
    assert 1.62e8 <= k.min() <= 1.84e8
    single = ~healthy.in_contact[:, 1]
    assert k[single].max() < k[~single].min()  # single contact always softer than double


def test_hertz():
    assert hertz_stiffness_N_per_m(2.068e11, 0.3, 0.016) == pytest.approx(2.8557e9, rel=1e-4)
    c = pair_compliances(TABLE2, [0.0, 0.1, 0.3])["hertz"]
    np.testing.assert_allclose(1.0 / c, 2.8557e9, rtol=1e-4)


def test_segment_closed_forms():
    """Tian's straight segment with the 1/Rb factors: the generic integral equals the closed forms."""
    g = TABLE2.pinion
    E, nu = TABLE2.youngs_modulus_Pa, TABLE2.poisson_ratio
    a2, a3 = g.alpha2_rad, g.alpha3_rad
    rr_rb = (g.teeth - 2.5) / (g.teeth * math.cos(g.pressure_angle_rad))
    assert g.root_radius_m / g.base_radius_m == pytest.approx(rr_rb)
    for a1 in (-a2 + 1e-3, 0.0, 0.2, 0.5):
        c, s = math.cos(a1), math.sin(a1)
        kb = ((1 - rr_rb * c * math.cos(a3)) ** 3 - (1 - c * math.cos(a2)) ** 3) / (2 * E * g.width_m * c * math.sin(a2) ** 3)
        ks = 1.2 * (1 + nu) * c * c * (math.cos(a2) - rr_rb * math.cos(a3)) / (E * g.width_m * math.sin(a2))
        ka = s * s * (math.cos(a2) - rr_rb * math.cos(a3)) / (2 * E * g.width_m * math.sin(a2))
        # involute part of the physics.md integrands, by adaptive quadrature
        from scipy.integrate import quad
        fb = lambda a: 3 * (1 + c * ((a2 - a) * math.sin(a) - math.cos(a))) ** 2 * (a2 - a) * math.cos(a) / (
            2 * E * g.width_m * (math.sin(a) + (a2 - a) * math.cos(a)) ** 3)
        fs = lambda a: 1.2 * (1 + nu) * (a2 - a) * math.cos(a) * c * c / (
            E * g.width_m * (math.sin(a) + (a2 - a) * math.cos(a)))
        fa = lambda a: (a2 - a) * math.cos(a) * s * s / (2 * E * g.width_m * (math.sin(a) + (a2 - a) * math.cos(a)))
        t = tooth_compliances(g, [a1], E, nu)
        assert t["bending"][0] == pytest.approx(kb + quad(fb, -a1, a2, epsrel=1e-12)[0], rel=1e-9)
        assert t["shear"][0] == pytest.approx(ks + quad(fs, -a1, a2, epsrel=1e-12)[0], rel=1e-9)
        assert t["axial"][0] == pytest.approx(ka + quad(fa, -a1, a2, epsrel=1e-12)[0], rel=1e-9)


@pytest.mark.parametrize("pair", [TABLE2, RIG], ids=["table2", "rig"])
def test_exact_vs_fast_components(pair):
    phi = np.linspace(0.0, pair.contact_duration_rad, 9)
    fast = pair_compliances(pair, phi, method="fast")
    exact = pair_compliances(pair, phi, method="exact")
    for c in COMPONENTS:
        np.testing.assert_allclose(fast[c], exact[c], rtol=1e-3, err_msg=c)


def test_exact_vs_fast_revolution():
    fast = mesh_stiffness(TABLE2, None, points_per_mesh=8)
    exact = mesh_stiffness(TABLE2, None, points_per_mesh=8, method="exact")
    np.testing.assert_allclose(fast.k_total_N_per_m, exact.k_total_N_per_m, rtol=1e-3)


def test_contract_layout(healthy):
    ms = healthy
    z1, ppm = TABLE2.pinion.teeth, 200
    P, D = TABLE2.mesh_period_rad, TABLE2.double_contact_rad
    n = z1 * ppm
    assert ms.theta_rad.shape == ms.k_total_N_per_m.shape == (n,)
    for a in (ms.k_pair_N_per_m, ms.in_contact, ms.pinion_tooth, ms.loa_position_m):
        assert a.shape == (n, 2)
    np.testing.assert_allclose(ms.theta_rad, np.arange(n) * 2 * math.pi / n)
    assert ms.theta_rad[-1] < 2 * math.pi
    assert ms.mesh_period_rad == pytest.approx(P) and ms.double_contact_rad == pytest.approx(D)
    assert ms.pitch_point_loa_m == pytest.approx(TABLE2.pinion.base_radius_m * math.tan(math.radians(20)))
    local = ms.theta_rad - np.floor(ms.theta_rad / P + 1e-12) * P
    np.testing.assert_array_equal(ms.in_contact[:, 1], local < D)
    assert ms.in_contact[0, 1]  # each period starts in double contact
    assert ms.in_contact[:, 0].all()
    k = np.arange(n)
    np.testing.assert_array_equal(ms.pinion_tooth[:, 0], k // ppm)
    second = ms.in_contact[:, 1]
    np.testing.assert_array_equal(ms.pinion_tooth[second, 1], (k[second] // ppm - 1) % z1)
    assert (ms.pinion_tooth[~second, 1] == -1).all()
    assert (ms.k_pair_N_per_m[~second, 1] == 0).all()
    assert np.isnan(ms.loa_position_m[~second, 1]).all()
    np.testing.assert_allclose(ms.loa_position_m[:, 0], TABLE2.loa_start_m + TABLE2.pinion.base_radius_m * local)
    np.testing.assert_allclose(ms.k_total_N_per_m, ms.k_pair_N_per_m.sum(axis=1))
    # the leaving pair (slot 1) is the one that entered one period earlier
    np.testing.assert_allclose(ms.loa_position_m[second, 1] - ms.loa_position_m[second, 0],
                               TABLE2.pinion.base_pitch_m, rtol=1e-12)
    for c in COMPONENTS:
        assert ms.compliance_m_per_N[c].shape == (n, 2)


def test_periodic_healthy(healthy):
    k = healthy.k_total_N_per_m.reshape(TABLE2.pinion.teeth, 200)
    np.testing.assert_allclose(k, np.broadcast_to(k[0], k.shape), rtol=1e-12)


def test_points_per_mesh_checked():
    with pytest.raises(ValueError, match=r"points_per_mesh must be an integer >= 4, got 2"):
        mesh_stiffness(TABLE2, None, points_per_mesh=2)


@settings(max_examples=10, deadline=None)
@given(z1=st.integers(18, 45), dz=st.integers(0, 70), m=st.floats(1e-3, 5e-3),
       width=st.floats(5e-3, 40e-3), bore_frac=st.floats(0.25, 0.6))
def test_property_healthy(z1, dz, m, width, bore_frac):
    a0 = math.radians(20)
    mk = lambda z: GearGeometry(m, z, a0, width, bore_frac * (m * z / 2 - 1.25 * m))  # noqa: E731
    pair = GearPair(mk(z1), mk(z1 + dz), 2.068e11, 0.3)
    ms = mesh_stiffness(pair, None, points_per_mesh=16)
    k = ms.k_total_N_per_m
    assert np.all(np.isfinite(k)) and np.all(k > 0)
    assert np.all(ms.k_pair_N_per_m[ms.in_contact] > 0)
    per = k.reshape(z1, 16)
    np.testing.assert_allclose(per, np.broadcast_to(per[0], per.shape), rtol=1e-12)
