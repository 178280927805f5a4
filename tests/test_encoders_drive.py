"""Facts about the rig's encoders as the paper describes them and its drive and load.

Encoders: count TE (10,000 ppr x4 = 40,000 counts/rev at 10 kHz), per-mounting disc eccentricity
and coupling misalignment, the time-interval channel, one TE sign. Drive and load: servo torque
ripple at motor orders, powder-brake ripple at brake orders, the residual drag as a parameter.
"""

import math

import numpy as np
import pytest
from scipy import signal as sig

from cosim import sensors as s

FS = 10_000.0
Z1, Z2 = 50, 150
COUNT = 2 * np.pi / s.COUNTS_PER_REV


def _line(x, t, f_hz):
    """Amplitude of the line at f_hz (exact for a whole number of periods)."""
    return 2 * abs(np.mean((x - x.mean()) * np.exp(-2j * np.pi * f_hz * t)))


def _ideal_pair(duration_s=3.0, rpm=600.0, te_rad=None):
    t = np.arange(int(round(duration_s * FS))) / FS
    theta_in = 2 * np.pi * rpm / 60.0 * t
    te = np.full(t.size, 6.8e-5) if te_rad is None else te_rad(t, theta_in)
    return t, theta_in, theta_in * Z1 / Z2 - te, te


# --------------------------------------------------------------------------- resolution and sign


def test_count_te_resolution_is_one_count_of_40000_per_rev():
    assert s.COUNTS_PER_REV == 40_000 and s.ENCODER_FS_HZ == 10_000.0
    assert COUNT == pytest.approx(2 * np.pi / 40_000)
    # the output encoder alone: count TE moves in whole counts of 2 pi / 40000 rad
    theta_out = np.linspace(0.0, 50 * COUNT, 5001)
    te = s.measured_te_rad(np.zeros(theta_out.size, np.int64), s.encoder_counts(theta_out), Z1, Z2)
    steps = np.unique(np.round(np.diff(te) / COUNT, 9))
    assert set(steps) == {-1.0, 0.0}
    # a TE ripple of 0.3 count is below the count TE's resolution, resolved by the timed channel
    t = np.arange(2000) / FS
    ripple = 0.3 * COUNT * np.sin(2 * np.pi * 500 * t)
    theta_in = 2 * np.pi * (622 / 60.0) * t
    theta_out = theta_in * Z1 / Z2 - ripple
    out = s.encoders(theta_in, theta_out, Z1, Z2)
    assert np.ptp(out["te_count_rad"]) <= (1 + Z1 / Z2) * COUNT + 1e-12
    assert _line(out["te_timed_rad"], t, 500.0) == pytest.approx(0.3 * COUNT, rel=0.05)


def test_every_te_channel_has_the_sign_of_te_angle_and_agrees_below_1khz():
    """TE_angle = theta_in z1/z2 - theta_out > 0 when the output lags: count and timed TE follow it;
    the timed channel agrees in value below 1 kHz, the count TE within one count."""
    def te_model(t, th):  # static deflection + mesh-rate ripple (500 Hz) + a 2 kHz harmonic
        return 6.8e-5 + 1e-5 * np.sin(Z1 * th) + 2e-6 * np.sin(4 * Z1 * th + 0.3)
    t, th_in, th_out, te = _ideal_pair(1.0, rpm=622.0, te_rad=te_model)   # 622 rpm: no phase lock
    out = s.encoders(th_in, th_out, Z1, Z2, offset_in_counts=0.0, offset_out_counts=0.0)
    timed, count = out["te_timed_rad"], out["te_count_rad"]
    assert te.mean() > 0 and timed.mean() > 0 and count.mean() > 0
    assert np.corrcoef(timed, te)[0, 1] > 0.99
    lp = sig.butter(6, 1000.0, fs=FS, output="sos")
    below = lambda x: sig.sosfiltfilt(lp, x)[200:-200]  # noqa: E731
    err = below(timed) - below(te)
    assert np.max(np.abs(err)) < 0.02 * 1e-5 + 1e-7         # < 2 % of the ripple (+0.1 µrad)
    assert abs(timed.mean() - te.mean()) < 1e-6
    assert np.max(np.abs(count - te)) <= (0.5 + 0.5 * Z1 / Z2) * COUNT + 1e-12   # within 2/3 count
    assert np.max(np.abs(count - timed)) <= COUNT


def test_timed_and_count_te_of_a_rig_run_match_te_angle(fmu_dir):
    from cosim.rig import simulate_rig

    # rigid drive line (k_shaft 0): the encoders at the shaft ends then see the gear bodies' TE_angle;
    # with the rig's couplings they see it plus the couplings' twist (test_batch checks that)
    out = simulate_rig(fault="healthy", load_Nm=10.0, duration_s=0.3, settle_s=0.1, fmu_dir=fmu_dir,
                       record=["theta_in", "theta_out", "TE_angle"], k_shaft_in=0.0, k_shaft_out=0.0)
    enc = s.encoders(out["theta_in"], out["theta_out"], Z1, Z2)
    te = out["TE_angle"]
    assert te.mean() > 5e-5                                   # 10 N·m: ~68 µrad static deflection
    assert enc["te_timed_rad"].mean() == pytest.approx(te.mean(), abs=1e-6)
    lp = sig.butter(6, 1000.0, fs=FS, output="sos")
    d = sig.sosfiltfilt(lp, enc["te_timed_rad"] - te)[200:-200]
    assert np.max(np.abs(d)) < 0.5e-6                         # µrad-level agreement below 1 kHz
    assert np.max(np.abs(enc["te_count_rad"] - te)) <= COUNT


# --------------------------------------------------------------------------- mounting errors


def test_encoder_mountings_are_reproducible_sized_and_on_their_own_stream():
    a_in, a_out = s.encoder_mountings(3)
    b_in, b_out = s.encoder_mountings(3)
    assert (a_in, a_out) == (b_in, b_out)
    assert s.encoder_mountings(4) != (a_in, a_out)
    rng = np.random.default_rng(np.random.SeedSequence([s.ENCODER_MOUNTING_TAG, 3]))
    assert a_in.eccentricity_m == rng.uniform(*s.ENCODER_ECCENTRICITY_RANGE_M)
    draws = [m for k in range(200) for m in s.encoder_mountings(k)]
    ecc = np.array([m.once_per_rev_rad for m in draws])
    lo, hi = (e / s.ENCODER_CODE_RADIUS_M for e in s.ENCODER_ECCENTRICITY_RANGE_M)
    assert lo <= ecc.min() and ecc.max() <= hi and ecc.min() < 1.2 * lo and ecc.max() > 0.8 * hi
    assert 1.0 < lo / COUNT < 1.5 and 4.5 < hi / COUNT < 5.5   # 1.3-5.1 counts once per revolution
    with pytest.raises(ValueError, match="mounting must be an integer >= 0"):
        s.encoder_mountings(-1)


def test_count_te_shows_the_mountings_eccentricity_orders():
    t, th_in, th_out, te = _ideal_pair(3.0)                  # 30 pinion, 10 gear revolutions
    m_in, m_out = s.encoder_mountings(7)
    out = s.encoders(th_in, th_out, Z1, Z2, mounting_in=m_in, mounting_out=m_out,
                     offset_in_counts=0.2, offset_out_counts=-0.3)
    f_in, f_out = 10.0, 10.0 / 3.0
    for ch in ("te_count_rad", "te_timed_rad"):
        x = out[ch]
        # once per input revolution: the input disc's e/r, seen through z1/z2
        assert _line(x, t, f_in) == pytest.approx(m_in.once_per_rev_rad * Z1 / Z2, rel=0.05, abs=0.05 * COUNT)
        # once per output revolution: the output disc's e/r (several counts)
        assert _line(x, t, f_out) == pytest.approx(m_out.once_per_rev_rad, rel=0.03)
        assert _line(x, t, f_out) > COUNT
    # twice per revolution (coupling misalignment) in the timed channel, where it is resolved
    assert _line(out["te_timed_rad"], t, 2 * f_out) == pytest.approx(m_out.twice_per_rev_rad, rel=0.1,
                                                                     abs=0.3e-6)
    # a perfect mounting has none of these lines
    perfect = s.encoders(th_in, th_out, Z1, Z2)
    assert _line(perfect["te_timed_rad"], t, f_out) < 1e-7


def test_cardan_error_is_the_exact_joint_to_second_order():
    beta = math.radians(1.0)
    m = s.EncoderMounting(misalignment_rad=beta)
    th = np.linspace(0.0, np.pi, 1001)
    exact = np.unwrap(np.arctan2(np.sin(th), np.cos(th) * math.cos(beta))) - th
    np.testing.assert_allclose(m.angle_error_rad(th), exact, atol=0.02 * beta**2 / 4)


# --------------------------------------------------------------------------- drive and load


def test_servo_ripple_orders_and_sizes():
    from gearte_physics.servo_motor import ServoMotor, ServoMotorParameters, cogging_order

    p = ServoMotorParameters()
    assert cogging_order(4, 12) == 24 and cogging_order(5, 12) == 60
    assert 0.01 <= p.cogging_Nm / p.rated_torque_Nm <= 0.02       # 1-2 % of rated
    m = ServoMotor(p)
    m.initialise(1.0)
    w, h = 2 * np.pi * 10.0, 1e-4                                  # 600 rpm, held
    n = 10_000                                                     # 1 s = 10 revolutions
    tau = np.array([m.step(w, w, h) for _ in range(n)])
    loop = m.tau_Nm
    t = (np.arange(n) + 1) * h
    assert loop == pytest.approx(1.0, abs=1e-9)                    # the loop sees no speed error
    assert _line(tau, t, 24 * 10.0) == pytest.approx(p.cogging_Nm + p.ripple_e6_Nm, rel=0.01)
    assert _line(tau, t, 4 * 10.0) == pytest.approx(p.ripple_e1_Nm, rel=0.01)
    assert _line(tau, t, 8 * 10.0) == pytest.approx(p.ripple_e2_Nm, rel=0.01)
    assert tau.mean() == pytest.approx(1.0, abs=1e-3)
    ideal = ServoMotor(ServoMotorParameters(cogging_Nm=0, ripple_e1_Nm=0, ripple_e2_Nm=0, ripple_e6_Nm=0))
    ideal.initialise(1.0)
    assert ideal.step(w, w, h) == 1.0
    with pytest.raises(ValueError, match="cogging_Nm must be in"):
        ServoMotorParameters(cogging_Nm=-0.1)
    with pytest.raises(ValueError, match="pole_pairs must be an integer"):
        ServoMotorParameters(pole_pairs=0)


def test_brake_ripple_at_brake_orders_and_fraction():
    from gearte_physics.powder_brake import PowderBrake, PowderBrakeParameters

    p = PowderBrakeParameters(residual_torque_Nm=0.3)
    b = PowderBrake(p)
    b.initialise(10.0)
    w, h, n = 2 * np.pi * 200 / 60, 1e-4, 30_000                  # 200 rpm, 3 s = 10 revolutions
    tau = np.array([b.step(10.0, w, h) for _ in range(n)])
    t = (np.arange(n) + 1) * h
    assert tau.mean() == pytest.approx(10.3, rel=1e-6)
    assert _line(tau, t, w / (2 * np.pi)) == pytest.approx(0.02 * 10.3, rel=0.01)
    assert _line(tau, t, 2 * w / (2 * np.pi)) == pytest.approx(0.01 * 10.3, rel=0.01)
    assert np.all(tau > 0)                                         # still opposes rotation
    with pytest.raises(ValueError, match="ripple_1x_frac must be in"):
        PowderBrakeParameters(ripple_1x_frac=0.7)


def test_residual_drag_is_a_scenario_parameter_that_sets_the_load(fmu_dir):
    from cosim.rig import rig_parameters, simulate_rig
    from cosim.ssp import RIG_RESIDUAL_DRAG_NM

    assert rig_parameters()["brake.residual_torque_Nm"] == RIG_RESIDUAL_DRAG_NM
    v = rig_parameters(load_Nm=0.0, residual_drag_Nm=0.1)
    assert v["brake.residual_torque_Nm"] == 0.1 and v["motor.tau_start_Nm"] == pytest.approx(0.1 / 3)
    with pytest.raises(ValueError, match="residual_drag_Nm must be >= 0"):
        rig_parameters(residual_drag_Nm=-1.0)
    te = {}
    for drag in (0.1, 0.6):
        # an ideal drive and load (no torque ripple): with the ripple the light-load mesh rattles
        # through its backlash and the mean TE no longer measures an elastic deflection
        out = simulate_rig(load_Nm=0.0, residual_drag_Nm=drag, duration_s=0.3, settle_s=0.1,
                           fmu_dir=fmu_dir, record=["TE", "tau_load", "contact"], drive_ripple=False)
        assert np.all(out["contact"] == 1)
        assert out["tau_load"].mean() == pytest.approx(drag, rel=0.03)
        te[drag] = out["TE"].mean()
    # elastic TE scales with the mesh load (bearing + mesh deflection, linear model)
    assert te[0.6] / te[0.1] == pytest.approx(6.0, rel=0.1)


# --------------------------------------------------------------------------- band-pass transient


def test_bandpass_settling_is_discarded_and_the_rest_matches_a_long_record():
    """A record whose out-of-band content (static TE, shaft-rate lines of hundreds of µrad) starts the
    band-pass with a transient: trimmed, the record equals the same stretch filtered inside a long one."""
    def sig_(t):
        return (6.8e-5 + 8e-4 * np.sin(2 * np.pi * 3.333 * t + 1.0) + 1e-4 * np.sin(2 * np.pi * 10 * t + 0.4)
                + 2e-6 * np.sin(2 * np.pi * 500 * t + 0.2))
    t = np.arange(20_000) / FS
    tl = np.arange(-50_000, 70_000) / FS
    ref = s.bandpass(sig_(tl), FS)[50_000:70_000]
    k = s.bandpass_settling_samples(FS)
    assert k == 3000                                           # 3 periods of 10 Hz
    raw = s.bandpass(sig_(t), FS)
    assert np.max(np.abs(raw[:1000] - ref[:1000])) > 5e-6     # the transient: >> the 2 µrad mesh line
    trimmed = s.bandpass(sig_(t), FS, trim=True)
    assert trimmed.size == t.size - 2 * k
    assert np.max(np.abs(trimmed - ref[k:-k])) < 0.02 * 2e-6  # < 2 % of the mesh line everywhere
    with pytest.raises(ValueError, match="to trim the band-pass's settling time"):
        s.bandpass(sig_(t[:5000]), FS, trim=True)


def test_servo_fmu_ripple_parameters(fmu_dir):
    """ServoMotor.fmu: the ripple is on by default at the physics module's orders, 0 turns it off."""
    from fmpy import simulate_fmu
    from gearte_physics.servo_motor import ServoMotorParameters

    p = ServoMotorParameters()
    w = 2 * np.pi * 10.0
    common = dict(stop_time=0.5, step_size=1e-4, output_interval=1e-4)
    sv = {"omega": w, "speed_rpm": 600.0, "tau_start_Nm": 1.0}
    res = simulate_fmu(str(fmu_dir / "ServoMotor.fmu"), start_values=sv, **common)
    t, tau = res["time"][1:], res["tau"][1:]
    assert _line(tau, t, 240.0) == pytest.approx(p.cogging_Nm + p.ripple_e6_Nm, rel=0.02)
    assert _line(tau, t, 40.0) == pytest.approx(p.ripple_e1_Nm, rel=0.02)
    off = simulate_fmu(str(fmu_dir / "ServoMotor.fmu"), start_values={**sv, "cogging_Nm": 0.0, "ripple_e1_Nm": 0.0,
                                                                       "ripple_e2_Nm": 0.0, "ripple_e6_Nm": 0.0},
                       **common)
    np.testing.assert_allclose(off["tau"], 1.0, atol=1e-9)


def test_drive_ripple_option_gives_an_ideal_drive(fmu_dir):
    from cosim import batch
    from cosim.rig import IDEAL_DRIVE, rig_parameters, simulate_rig

    assert all(rig_parameters(drive_ripple=False)[k] == 0.0 for k in IDEAL_DRIVE)
    assert not set(IDEAL_DRIVE) & set(rig_parameters())          # default: the physics modules' ripple
    (p,) = batch.expand_grid({"fault": "healthy", "speed_rpm": 600.0, "options": {"drive_ripple": False}})
    assert p["drive_ripple"] is False
    out = {r: simulate_rig(load_Nm=10.0, duration_s=0.3, settle_s=0.1, fmu_dir=fmu_dir, drive_ripple=r,
                           record=["tau_in", "tau_load"]) for r in (True, False)}
    t = np.arange(3000) * 1e-4
    assert _line(out[True]["tau_in"], t, 240.0) > 0.05                  # cogging + 6th harmonic
    assert _line(out[False]["tau_in"], t, 240.0) < 1e-3
    assert np.ptp(out[False]["tau_load"]) < 1e-9 < np.ptp(out[True]["tau_load"])
