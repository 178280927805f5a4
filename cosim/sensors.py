"""The rig's measurement chain (paper §5, docs/physics.md §6): encoders, accelerometer, noise, filters.

Pure numpy/scipy, no FMI and no plotting: the classifier reuses these functions on exported data.

- Quadrature encoders: 10,000 pulses/rev × 4 edges = 40,000 counts/rev, sampled with the model
  (10 kHz). `encoder_counts` quantises a shaft angle, `encoder_angle_rad` turns counts back into a
  measured angle, `measured_te_rad` forms the count TE θ_in,meas·Z1/Z2 − θ_out,meas (the one TE sign
  convention of the project: TE > 0 when the output shaft lags, like the model's ``TE_angle``).
  `encoder_mountings` draws each encoder's disc eccentricity and coupling misalignment from a
  mounting number (`EncoderMounting`); `encoders` gives both channels: the paper's count TE
  (`te_count_rad`) and the better instrument, the edge-time-stamped TE (`te_timed_rad`).
- Accelerometer: 10.25 mV/(m/s²), its own acquisition card at 10.24 kHz (`accelerometer`).
- `add_noise`: Gaussian white noise at an SNR, signal power of the zero-mean signal by default
  (`reference="zero-mean"`) or of the raw signal (`reference="raw"`).
- `bandpass`: zero-phase Butterworth band-pass, 10–1000 Hz by default (`sosfiltfilt`, odd padding
  of one settling time); `trim=True` discards the start-up/run-out transient of a finite record,
  `bandpass_settling_samples` (3 periods of the low edge, 0.3 s at 10 Hz) at each end.
- `resample_to_angle`: resampling to a fixed number of samples per revolution from measured angles
  (order domain), for speed-independent signals.
- `dominant_orders`: the strongest spectral lines of a signal in orders of a shaft rate.

Example
-------
>>> import numpy as np
>>> from cosim import sensors
>>> t = np.arange(10_000) / 10_000.0                         # 1 s at 10 kHz
>>> theta_in = 2 * np.pi * 10.0 * t                           # 600 rpm
>>> theta_out = theta_in * 50 / 150 - 1e-5                    # output lags by 10 µrad
>>> te = sensors.measured_te_rad(sensors.encoder_counts(theta_in),
...                              sensors.encoder_counts(theta_out), z1=50, z2=150)
>>> bool(abs(te.mean() - 1e-5) < 2e-4)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _sig():
    """scipy.signal, imported on first use (about 1 s: a process that never filters never pays it)."""
    from scipy import signal

    return signal


ENCODER_PPR = 10_000
"""Encoder pulses per revolution (PN72-E6S10000)."""
QUADRATURE = 4
"""Edges counted per pulse (A/B quadrature, ×4)."""
COUNTS_PER_REV = ENCODER_PPR * QUADRATURE
"""Counts per revolution: 40,000."""
ENCODER_FS_HZ = 10_000.0
"""Encoder acquisition rate (Hz); the rig samples the model at this rate."""
ACCEL_SENSITIVITY_V_PER_M_PER_S2 = 10.25e-3
"""Accelerometer sensitivity: 10.25 mV/(m/s²)."""
ACCEL_FS_HZ = 10_240.0
"""Accelerometer acquisition rate (Hz)."""
DAQ_RANGE_V = 5.0
"""The accelerometer card's input range, ±V (NI 9234: ±5 V). With the paper's 10.25 mV/(m/s²) sensor
(a PCB 352C33, ±50 g = ±490 m/s² measurement range, ±5 V output) the channel reads at most
±487.8 m/s²; a sample at or beyond it is clipped (`clipped_fraction`)."""
ACCEL_SENSORS = {
    "PCB 352C33": {"sensitivity_V_per_m_per_s2": 10.2e-3, "range_m_per_s2": 490.3},
    "PCB 352C03": {"sensitivity_V_per_m_per_s2": 1.02e-3, "range_m_per_s2": 4903.0},
}
"""Datasheet figures of two ICP accelerometers (PCB Piezotronics: 100 mV/g ±50 g and 10 mV/g ±500 g);
the paper's 10.25 mV/(m/s²) is a calibrated 352C33. A ±500 g sensor reads 10x higher accelerations at
10x the noise floor and 10x coarser DAQ codes."""
TIMER_CLOCK_HZ = 80e6
"""Counter clock (Hz) that time-stamps encoder edges in the time-interval TE method (`encoder_timed_angle_rad`)."""
BANDPASS_HZ = (10.0, 1000.0)
"""The rig's TE band-pass (Hz): removes shaft-rate imbalance/misalignment and high-frequency noise."""

NOISE_REFERENCES = ("zero-mean", "raw")


def _as_1d_or_nd_float(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0 or a.shape[-1] == 0:
        raise ValueError(f"{name} must be a non-empty array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite everywhere, got non-finite values")
    return a


def _positive(value, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


# ---------------------------------------------------------------------------------------------------
# encoders


def _encoder_grating(counts_per_rev, offset_counts) -> tuple[int, float]:
    """Checked (counts per revolution >= 1, grating offset in [-0.5, 0.5] counts)."""
    cpr = int(counts_per_rev)
    if cpr != counts_per_rev or cpr < 1:
        raise ValueError(f"counts_per_rev must be an integer >= 1, got {counts_per_rev!r}")
    off = float(offset_counts)
    if not (-0.5 <= off <= 0.5):
        raise ValueError(f"offset_counts must be in [-0.5, 0.5], got {offset_counts!r}")
    return cpr, off


def encoder_counts(theta_rad, counts_per_rev: int = COUNTS_PER_REV,
                   offset_counts: float = 0.0) -> np.ndarray:
    """Quantise a shaft angle as an ideal quadrature encoder does.

    Parameters
    ----------
    theta_rad : array_like
        True shaft angle (rad), sampled at the acquisition rate.
    counts_per_rev : int, default 40,000
        Counts per revolution (pulses per revolution × 4 for quadrature), ≥ 1.
    offset_counts : float, default 0
        Position of the encoder grating relative to the shaft's zero angle, in counts, in [-0.5, 0.5]
        (a real encoder's count 0 sits at an arbitrary sub-count phase; the batch draws it from the
        scenario seed).

    Returns
    -------
    np.ndarray of int64
        The count nearest to the angle: ``rint(theta / (2 pi) * counts_per_rev + offset_counts)``.
        With ``encoder_angle_rad`` the quantisation error is at most half a count (plus the offset).
    """
    theta = _as_1d_or_nd_float(theta_rad, "theta_rad")
    cpr, off = _encoder_grating(counts_per_rev, offset_counts)
    return np.rint(theta * (cpr / (2.0 * np.pi)) + off).astype(np.int64)


def encoder_angle_rad(counts, counts_per_rev: int = COUNTS_PER_REV) -> np.ndarray:
    """Measured shaft angle (rad) from encoder counts: ``counts * 2 pi / counts_per_rev``."""
    c = np.asarray(counts)
    if not np.issubdtype(c.dtype, np.integer):
        raise ValueError(f"counts must be an integer array, got dtype {c.dtype}")
    cpr = int(counts_per_rev)
    if cpr != counts_per_rev or cpr < 1:
        raise ValueError(f"counts_per_rev must be an integer >= 1, got {counts_per_rev!r}")
    return c.astype(float) * (2.0 * np.pi / cpr)


def measured_te_rad(counts_in, counts_out, z1: int, z2: int,
                    counts_per_rev: int = COUNTS_PER_REV) -> np.ndarray:
    """Count TE at the output shaft (rad) from the two encoders' counts (the paper's acquisition).

    ``TE = theta_in,meas * z1 / z2 - theta_out,meas`` (physics.md §6). With each shaft's angle
    positive in its own direction of rotation, TE is positive when the output lags its nominal
    position (teeth compressed under drive load), the sign of the model's ``TE_angle``; the static
    value is the mean deflection plus the grating offsets. (Earlier versions of this function
    returned the opposite sign.)

    Parameters
    ----------
    counts_in, counts_out : array_like of int
        Counts of the input (pinion) and output (gear) shaft encoders, same length.
    z1, z2 : int
        Teeth of the pinion (input) and gear (output), ≥ 1.
    counts_per_rev : int, default 40,000
    """
    ci, co = np.asarray(counts_in), np.asarray(counts_out)
    if ci.shape != co.shape:
        raise ValueError(f"counts_in and counts_out must have the same shape, got {ci.shape} and {co.shape}")
    for name, z in (("z1", z1), ("z2", z2)):
        if int(z) != z or int(z) < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {z!r}")
    # Form the difference in integer counts scaled by z2 first to keep precision on long records.
    ci64, co64 = ci.astype(np.int64), co.astype(np.int64)
    diff_counts_times_z2 = ci64 * int(z1) - co64 * int(z2)
    return diff_counts_times_z2.astype(float) * (2.0 * np.pi / (counts_per_rev * int(z2)))


def encoder_timed_angle_rad(theta_rad, fs_hz: float = ENCODER_FS_HZ,
                            counts_per_rev: int = COUNTS_PER_REV, clock_hz: float = TIMER_CLOCK_HZ,
                            offset_counts: float = 0.0) -> np.ndarray:
    """Shaft angle measured by time-stamping the encoder's edges (the time-interval method).

    TE rigs rarely read bare counts: a counter card latches each edge's time on a fast clock, and the
    angle at a sampling instant is the last edge's angle plus the time since that edge over the last
    edge period, times one count. The resolution is then about ``omega / clock_hz`` rad instead of a
    whole count (at 600 rpm and 80 MHz: 0.8 µrad against 157 µrad per count).

    The model is sampled at ``fs_hz`` only, so between samples the angle is taken as linear (the edge
    times are where that line crosses each count); the clock quantises the time since the last edge
    (floor) and the edge period (nearest tick). Where the shaft stands still or turns backwards the
    measurement falls back to the last count.

    Parameters
    ----------
    theta_rad : array_like
        Angle of the encoder disc (rad), 1-D, sampled at ``fs_hz`` (the shaft angle, plus the
        mounting's errors: `EncoderMounting.disc_angle_rad`).
    fs_hz : float, default 10 kHz
        Sampling rate of ``theta_rad`` (Hz), > 0.
    counts_per_rev : int, default 40,000
        Counts per revolution, >= 1.
    clock_hz : float, default 80 MHz
        Counter clock (Hz), > 0.
    offset_counts : float, default 0
        Sub-count phase of the grating, in [-0.5, 0.5] (as in `encoder_counts`).

    Returns
    -------
    np.ndarray
        Measured angle (rad), same shape as ``theta_rad``.
    """
    theta = _as_1d_or_nd_float(theta_rad, "theta_rad")
    if theta.ndim != 1 or theta.size < 2:
        raise ValueError(f"theta_rad must be 1-D with at least 2 samples, got shape {theta.shape}")
    fs = _positive(fs_hz, "fs_hz")
    clock = _positive(clock_hz, "clock_hz")
    cpr, off = _encoder_grating(counts_per_rev, offset_counts)
    x = theta * (cpr / (2.0 * np.pi)) + off                 # angle in counts
    last_edge = np.floor(x)
    rate = np.empty_like(x)                                  # counts per second over the last interval
    rate[1:] = np.diff(x) * fs
    rate[0] = rate[1]
    moving = rate > 0.0
    safe_rate = np.where(moving, rate, 1.0)
    ticks_since = np.floor((x - last_edge) / safe_rate * clock)
    ticks_period = np.maximum(np.rint(clock / safe_rate), 1.0)
    frac = np.where(moving, np.minimum(ticks_since / ticks_period, 1.0), 0.0)
    return (last_edge + frac - off) * (2.0 * np.pi / cpr)


# --- encoder mounting errors ------------------------------------------------------------------------

ENCODER_MOUNTING_TAG = 0x454E434D
"""Random-stream tag of encoder mountings ("ENCM"): a mounting number m draws its encoders' errors
from ``default_rng(SeedSequence([ENCODER_MOUNTING_TAG, m]))`` (docs/physics.md, "The mounting"), a
stream of its own, independent of the gears' mounting stream that GearPair draws from the same number."""
ENCODER_CODE_RADIUS_M = 0.025
"""Radius of the encoder disc's code track (m). Assumption: a 10,000-line disc with a ~16 µm
grating pitch (2 pi x 25 mm / 10,000 = 15.7 µm) has its track at 20-30 mm; 25 mm is taken."""
ENCODER_ECCENTRICITY_RANGE_M = (5e-6, 20e-6)
"""Disc eccentricity on the shaft (m), drawn uniformly per encoder and mounting. Assumption: a disc
centred by hand or on a hub without an adjustment step sits 5-20 µm off the axis; a single read head
then sees a once-per-revolution angle error e / r = 0.2-0.8 mrad (1.3-5.1 counts). Anchor: Remond
1998 (Meas. Sci. Technol. 9) lists disc eccentricity as the dominant once-per-revolution encoder error
in TE measurement; Li et al. 2005 (MSSP) model it as a first-order error."""
ENCODER_MISALIGNMENT_RANGE_RAD = (np.deg2rad(0.1), np.deg2rad(1.0))
"""Angular misalignment of the encoder's shaft coupling (rad), drawn uniformly per encoder and
mounting. Assumption: within the ±1° tolerance of miniature encoder couplings. It acts like a Cardan
joint, tan(theta_disc) = tan(theta) / cos(beta): an angle error (beta²/4) sin 2 theta, a twice per
revolution velocity ripple (0.8-76 µrad, up to 0.5 count)."""


@dataclass(frozen=True)
class EncoderMounting:
    """How one encoder sits on its shaft: disc eccentricity and coupling misalignment.

    Parameters
    ----------
    eccentricity_m : float
        Offset of the disc's centre from the shaft axis (m), >= 0.
    eccentricity_phase_rad : float
        Shaft angle at which the once-per-revolution error peaks minus pi/2 (rad).
    misalignment_rad : float
        Angular misalignment beta of the encoder coupling (rad), >= 0 (< 0.2).
    misalignment_phase_rad : float
        Phase of the twice-per-revolution (Cardan) error (rad).
    code_radius_m : float
        Radius of the code track (m), > 0.
    """

    eccentricity_m: float = 0.0
    eccentricity_phase_rad: float = 0.0
    misalignment_rad: float = 0.0
    misalignment_phase_rad: float = 0.0
    code_radius_m: float = ENCODER_CODE_RADIUS_M

    def __post_init__(self) -> None:
        for name in ("eccentricity_m", "eccentricity_phase_rad", "misalignment_rad",
                     "misalignment_phase_rad", "code_radius_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.eccentricity_m < 0:
            raise ValueError(f"eccentricity_m must be >= 0 m, got {self.eccentricity_m!r}")
        if not (0.0 <= self.misalignment_rad < 0.2):
            raise ValueError(f"misalignment_rad must be in [0, 0.2) rad, got {self.misalignment_rad!r}")
        if self.code_radius_m <= 0:
            raise ValueError(f"code_radius_m must be > 0 m, got {self.code_radius_m!r}")

    @property
    def once_per_rev_rad(self) -> float:
        """Amplitude of the once-per-revolution angle error e / r (rad)."""
        return self.eccentricity_m / self.code_radius_m

    @property
    def twice_per_rev_rad(self) -> float:
        """Amplitude of the twice-per-revolution (Cardan) angle error beta² / 4 (rad)."""
        return 0.25 * self.misalignment_rad ** 2

    def angle_error_rad(self, theta_rad) -> np.ndarray:
        """Disc angle minus shaft angle (rad): ``e/r sin(theta + phi_e) + beta²/4 sin 2(theta + phi_b)``."""
        th = np.asarray(theta_rad, dtype=float)
        return (self.once_per_rev_rad * np.sin(th + self.eccentricity_phase_rad)
                + self.twice_per_rev_rad * np.sin(2.0 * (th + self.misalignment_phase_rad)))

    def disc_angle_rad(self, theta_rad) -> np.ndarray:
        """The angle the read head sees for a shaft angle (rad)."""
        th = np.asarray(theta_rad, dtype=float)
        return th + self.angle_error_rad(th)

    def to_dict(self) -> dict[str, float]:
        return {"eccentricity_m": self.eccentricity_m, "eccentricity_phase_rad": self.eccentricity_phase_rad,
                "misalignment_rad": self.misalignment_rad,
                "misalignment_phase_rad": self.misalignment_phase_rad, "code_radius_m": self.code_radius_m}


PERFECT_ENCODER = EncoderMounting()
"""An encoder mounted without error (disc centred, coupling aligned)."""


def encoder_mountings(mounting: int) -> tuple[EncoderMounting, EncoderMounting]:
    """The input- and output-shaft encoders' mounting errors of mounting number ``mounting``.

    Drawn from ``default_rng(SeedSequence([ENCODER_MOUNTING_TAG, mounting]))``: eccentricity uniform
    in `ENCODER_ECCENTRICITY_RANGE_M`, misalignment uniform in `ENCODER_MISALIGNMENT_RANGE_RAD`,
    phases uniform in [0, 2 pi). The same number gives the same encoders in every run.

    Parameters
    ----------
    mounting : int
        Mounting number, >= 0 (the GearPair parameter ``mounting``).
    """
    if isinstance(mounting, bool) or int(mounting) != mounting or int(mounting) < 0:
        raise ValueError(f"mounting must be an integer >= 0, got {mounting!r}")
    rng = np.random.default_rng(np.random.SeedSequence([ENCODER_MOUNTING_TAG, int(mounting)]))
    out = []
    for _ in range(2):  # input encoder, then output encoder
        e = rng.uniform(*ENCODER_ECCENTRICITY_RANGE_M)
        b = rng.uniform(*ENCODER_MISALIGNMENT_RANGE_RAD)
        ph_e, ph_b = rng.uniform(0.0, 2.0 * np.pi, 2)
        out.append(EncoderMounting(float(e), float(ph_e), float(b), float(ph_b)))
    return out[0], out[1]


TE_CHANNELS = ("te_count_rad", "te_timed_rad")
"""The measured TE channels: the paper's count TE and the time-interval (edge time-stamp) TE."""


def encoders(theta_in_rad, theta_out_rad, z1: int, z2: int, counts_per_rev: int = COUNTS_PER_REV,
             offset_in_counts: float = 0.0, offset_out_counts: float = 0.0, fs_hz: float = ENCODER_FS_HZ,
             clock_hz: float = TIMER_CLOCK_HZ, mounting_in: EncoderMounting | None = None,
             mounting_out: EncoderMounting | None = None) -> dict[str, np.ndarray]:
    """Both shaft encoders at once: counts, measured angles and the two measured TE channels.

    Parameters
    ----------
    theta_in_rad, theta_out_rad : array_like
        Shaft angles where the encoders sit (rad), sampled at ``fs_hz``.
    z1, z2 : int
        Teeth of pinion and gear.
    counts_per_rev : int, default 40,000
    offset_in_counts, offset_out_counts : float
        Sub-count grating phases, in [-0.5, 0.5].
    fs_hz, clock_hz : float
        Sampling rate (Hz) and the counter clock of the time-interval channel (Hz).
    mounting_in, mounting_out : EncoderMounting, optional
        Each encoder's mounting errors (default: perfect). Both channels read the same disc, so
        both see them.

    Returns
    -------
    dict with ``encoder_in_counts``, ``encoder_out_counts`` (int64), ``theta_in_meas_rad``,
    ``theta_out_meas_rad`` (from counts), ``te_count_rad`` (the paper's count TE, `measured_te_rad`:
    one count = 2 pi / counts_per_rev) and ``te_timed_rad`` (the better instrument: the same TE from
    edge time-stamps, `encoder_timed_angle_rad`). Both follow TE = theta_in * z1/z2 - theta_out.
    """
    m_in = mounting_in or PERFECT_ENCODER
    m_out = mounting_out or PERFECT_ENCODER
    disc_in = m_in.disc_angle_rad(_as_1d_or_nd_float(theta_in_rad, "theta_in_rad"))
    disc_out = m_out.disc_angle_rad(_as_1d_or_nd_float(theta_out_rad, "theta_out_rad"))
    ci = encoder_counts(disc_in, counts_per_rev, offset_in_counts)
    co = encoder_counts(disc_out, counts_per_rev, offset_out_counts)
    return {
        "encoder_in_counts": ci,
        "encoder_out_counts": co,
        "theta_in_meas_rad": encoder_angle_rad(ci, counts_per_rev),
        "theta_out_meas_rad": encoder_angle_rad(co, counts_per_rev),
        "te_count_rad": measured_te_rad(ci, co, z1, z2, counts_per_rev),
        "te_timed_rad": (
            encoder_timed_angle_rad(disc_in, fs_hz, counts_per_rev, clock_hz, offset_in_counts)
            * (int(z1) / int(z2))
            - encoder_timed_angle_rad(disc_out, fs_hz, counts_per_rev, clock_hz, offset_out_counts)),
    }


# ---------------------------------------------------------------------------------------------------
# accelerometer


def resample_rate(x, fs_in_hz: float, fs_out_hz: float) -> np.ndarray:
    """Resample a uniformly sampled signal from `fs_in_hz` to `fs_out_hz` (polyphase, anti-aliased).

    The rate ratio is approximated by a fraction with denominator ≤ 1000 (exact for 10 kHz →
    10.24 kHz = 128/125). Output length ``ceil(len(x) * fs_out / fs_in)``; sample k is at time
    ``k / fs_out_hz`` when input sample 0 is at time 0.
    """
    a = _as_1d_or_nd_float(x, "x")
    fin, fout = _positive(fs_in_hz, "fs_in_hz"), _positive(fs_out_hz, "fs_out_hz")
    from fractions import Fraction

    frac = Fraction(fout / fin).limit_denominator(1000)
    up, down = frac.numerator, frac.denominator
    if up == down:
        return a.copy()
    return _sig().resample_poly(a, up, down, axis=-1, padtype="line")


def daq_lsb_V(range_V: float, bits: int) -> float:
    """One code of a bipolar ±``range_V`` ADC of ``bits`` bits (V): ``2 range_V / 2**bits``
    (NI 9234: ±5 V, 24 bits -> 596 nV)."""
    r = _positive(range_V, "range_V")
    if isinstance(bits, bool) or int(bits) != bits or not 1 <= int(bits) <= 32:
        raise ValueError(f"bits must be an integer in [1, 32], got {bits!r}")
    return 2.0 * r / 2.0 ** int(bits)


def quantise_V(v_V, lsb_V: float, range_V: float) -> np.ndarray:
    """An ADC's output (V): nearest code ``rint(v / lsb) lsb``, clipped to ``[-range_V, range_V - lsb]``."""
    lsb, r = _positive(lsb_V, "lsb_V"), _positive(range_V, "range_V")
    return np.clip(np.rint(np.asarray(v_V, dtype=float) / lsb) * lsb, -r, r - lsb)


def band_noise_rms(rms_in_band: float, band_Hz: float, fs_hz: float) -> float:
    """RMS of white noise specified as ``rms_in_band`` over ``band_Hz`` when sampled at ``fs_hz``
    behind an anti-aliasing filter: the part of the band below Nyquist,
    ``rms sqrt(min(fs/2, band) / band)`` (a flat density is assumed)."""
    band, fs = _positive(band_Hz, "band_Hz"), _positive(fs_hz, "fs_hz")
    return float(rms_in_band) * math.sqrt(min(0.5 * fs, band) / band)


def accelerometer(accel_m_per_s2, fs_in_hz: float = ENCODER_FS_HZ, fs_out_hz: float = ACCEL_FS_HZ,
                  sensitivity_V_per_m_per_s2: float = ACCEL_SENSITIVITY_V_PER_M_PER_S2, *,
                  gain: float = 1.0, noise_m_per_s2_rms: float = 0.0, daq_noise_V_rms: float = 0.0,
                  daq_lsb_V: float = 0.0, daq_range_V: float = 5.0,
                  rng: np.random.Generator | int | None = None) -> dict[str, np.ndarray]:
    """The accelerometer channel: the model's acceleration re-acquired at the accelerometer's rate.

    With the defaults the chain is ideal (``accel_V`` = a x sensitivity, ``accel_m_per_s2`` = a) up to
    the card's ±``daq_range_V``, where it clips.
    Otherwise (run-to-run scatter, `cosim.scatter`) the sensor's true sensitivity is ``gain`` times
    the nominal one the lab divides by, the sensor adds white noise of ``noise_m_per_s2_rms`` (at
    the output rate), the card adds ``daq_noise_V_rms`` and quantises to ``daq_lsb_V`` within
    ±``daq_range_V``; ``accel_m_per_s2`` is then the quantised voltage over the nominal sensitivity.

    Parameters
    ----------
    accel_m_per_s2 : array_like
        Acceleration at the sensor (m/s²) sampled at `fs_in_hz`, first sample at t = 0.
    fs_in_hz : float, default 10,000
    fs_out_hz : float, default 10,240
        The accelerometer card's rate.
    sensitivity_V_per_m_per_s2 : float, default 10.25e-3
        Nominal sensor sensitivity (V per m/s²): the calibration value the acquisition divides by.
    gain : float, default 1
        True sensitivity over the nominal one (> 0).
    noise_m_per_s2_rms : float, default 0
        Sensor noise at the output rate (m/s² rms, >= 0; `band_noise_rms` from a datasheet figure).
    daq_noise_V_rms : float, default 0
        The card's input noise (V rms, >= 0).
    daq_lsb_V : float, default 0
        The card's code width (V, >= 0; 0: no quantisation; `daq_lsb_V`).
    daq_range_V : float, default 5
        The card's input range ±range (V): the voltage is clipped to it, always (`DAQ_RANGE_V`).
    rng : numpy.random.Generator or int or None
        Source of the noise (an int is a seed).

    Returns
    -------
    dict with ``accel_time_s``, ``accel_m_per_s2`` (at `fs_out_hz`), ``accel_V`` (sensor output,
    as the card read it, within ±``daq_range_V``), ``channel_range`` ((lo, hi): the stored channel's
    rails in m/s², ``-range / sensitivity`` and ``range / sensitivity``, less one code at the top when
    the card quantises: `quantise_V`) and ``clipped_fraction`` (float: the fraction of the stored
    ``accel_m_per_s2`` samples with ``v <= lo`` or ``v >= hi``, recomputable from the channel and its
    rails).
    """
    sens = _positive(sensitivity_V_per_m_per_s2, "sensitivity_V_per_m_per_s2")
    a = resample_rate(accel_m_per_s2, fs_in_hz, fs_out_hz)
    t = np.arange(a.shape[-1]) / float(fs_out_hz)
    g = _positive(gain, "gain")
    for name, v in (("noise_m_per_s2_rms", noise_m_per_s2_rms), ("daq_noise_V_rms", daq_noise_V_rms),
                    ("daq_lsb_V", daq_lsb_V)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    r = _positive(daq_range_V, "daq_range_V")
    if g == 1.0 and noise_m_per_s2_rms == 0.0 and daq_noise_V_rms == 0.0 and daq_lsb_V == 0.0:
        v = a * sens
        if np.any(np.abs(v) >= r):
            v = np.clip(v, -r, r)
            return _accel_channel(t, v, sens, (-r, r))
        return _accel_channel(t, v, sens, (-r, r), stored=a)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    v = a * (sens * g)
    if noise_m_per_s2_rms > 0.0:
        v = v + gen.standard_normal(a.shape) * (noise_m_per_s2_rms * sens)
    if daq_noise_V_rms > 0.0:
        v = v + gen.standard_normal(a.shape) * daq_noise_V_rms
    if daq_lsb_V > 0.0:
        return _accel_channel(t, quantise_V(v, daq_lsb_V, r), sens, (-r, r - daq_lsb_V))
    return _accel_channel(t, np.clip(v, -r, r), sens, (-r, r))


def _accel_channel(t, v_V, sens: float, rails_V: tuple[float, float], stored=None) -> dict:
    """The accelerometer's outputs from the card's voltages ``v_V`` (within ``rails_V``): the stored
    channel ``accel_m_per_s2`` (``stored``, default ``v_V / sens``), its rails in m/s² (`channel_range`)
    and the fraction of its stored samples on or beyond them (`clipped_fraction`)."""
    a = v_V / sens if stored is None else stored
    lo, hi = rails_V[0] / sens, rails_V[1] / sens
    return {"accel_time_s": t, "accel_m_per_s2": a, "accel_V": v_V, "channel_range": (lo, hi),
            "clipped_fraction": clipped_fraction(a, lo, hi)}


def clipped_fraction(x, lo: float, hi: float | None = None) -> float:
    """Fraction of the samples of ``x`` on or beyond a channel's rails, ``x <= lo`` or ``x >= hi`` (in
    [0, 1]; 0 for no samples): the recording's `clipped_fraction` of a channel whose `channel_range` is
    ``[lo, hi]``. ``clipped_fraction(x, r)``: rails ``-r`` and ``r``.

    >>> clipped_fraction([-5.0, 0.0, 4.9, 5.0], -5.0, 4.9)
    0.75
    """
    v = np.asarray(x, dtype=float)
    if hi is None:
        r = _positive(lo, "range")
        lo, hi = -r, r
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"the channel's rails must be finite numbers lo < hi, got [{lo!r}, {hi!r}]")
    if v.size == 0:
        return 0.0
    return float(np.count_nonzero((v <= lo) | (v >= hi)) / v.size)


# ---------------------------------------------------------------------------------------------------
# noise


def signal_power(x, reference: str = "zero-mean", axis: int = -1) -> np.ndarray | float:
    """Mean power of a signal along `axis`: of the zero-mean signal (variance) or of the raw signal."""
    a = np.asarray(x, dtype=float)
    if reference == "zero-mean":
        return np.var(a, axis=axis)
    if reference == "raw":
        return np.mean(a * a, axis=axis)
    raise ValueError(f"reference must be one of {NOISE_REFERENCES}, got {reference!r}")


def add_noise(signal, snr_db: float, rng: np.random.Generator | int | None = None,
              reference: str = "zero-mean") -> np.ndarray:
    """Add Gaussian white noise at a given SNR: noise power = P_signal / 10^(SNR/10).

    Parameters
    ----------
    signal : array_like
        1-D signal, or 2-D (windows × samples): each row gets its own power and noise.
    snr_db : float
        Signal-to-noise ratio in dB, finite (e.g. 20, 10, 0, -5).
    rng : numpy.random.Generator or int or None
        Source of randomness (an int is a seed).
    reference : {"zero-mean", "raw"}, default "zero-mean"
        How P_signal is computed: on the zero-mean signal (default; TE carries a large static offset
        that would otherwise dominate) or on the raw signal including its mean.

    Returns
    -------
    np.ndarray, same shape as `signal`.
    """
    x = _as_1d_or_nd_float(signal, "signal")
    snr = float(snr_db)
    if not math.isfinite(snr):
        raise ValueError(f"snr_db must be a finite number (dB), got {snr_db!r}")
    if reference not in NOISE_REFERENCES:
        raise ValueError(f"reference must be one of {NOISE_REFERENCES}, got {reference!r}")
    if x.ndim > 2:
        raise ValueError(f"signal must be 1-D or 2-D (windows x samples), got {x.ndim}-D")
    p = np.atleast_1d(signal_power(x, reference))
    if np.any(p <= 0):
        raise ValueError(f"signal must have non-zero power ({reference} reference), got a constant signal")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    sigma = np.sqrt(p / 10.0 ** (snr / 10.0))
    if x.ndim == 2:
        sigma = sigma[:, None]
    return x + gen.standard_normal(x.shape) * sigma


def measured_snr_db(clean, noisy, reference: str = "zero-mean") -> float:
    """SNR (dB) of `noisy` against `clean`: P_signal(clean, reference) / mean((noisy - clean)²)."""
    c, n = np.asarray(clean, float), np.asarray(noisy, float)
    noise = n - c
    return float(10.0 * np.log10(signal_power(c, reference, axis=None) / np.mean(noise * noise)))


# ---------------------------------------------------------------------------------------------------
# filters


def bandpass_sos(fs_hz: float, low_hz: float = BANDPASS_HZ[0], high_hz: float = BANDPASS_HZ[1],
                 order: int = 4) -> np.ndarray:
    """Second-order sections of a Butterworth band-pass (`order` per edge)."""
    fs = _positive(fs_hz, "fs_hz")
    lo, hi = float(low_hz), float(high_hz)
    if not (0 < lo < hi < fs / 2):
        raise ValueError(f"low_hz and high_hz must satisfy 0 < low_hz < high_hz < fs_hz/2 = {fs / 2:g}, "
                         f"got low_hz={low_hz!r}, high_hz={high_hz!r}")
    if int(order) != order or not (1 <= int(order) <= 12):
        raise ValueError(f"order must be an integer in [1, 12], got {order!r}")
    return _sig().butter(int(order), [lo, hi], btype="bandpass", fs=fs, output="sos")


BANDPASS_SETTLE_PERIODS = 3.0
"""Settling time of the band-pass, in periods of its low edge (0.3 s at 10 Hz). A finite record's
ends are not steady state for the filter: what lies below the pass band (a TE's static offset, the
shaft-rate lines of runout and encoder eccentricity, hundreds of µrad) leaks in as a transient that
decays with the high-pass's time constant. Measured on a record with an 800 µrad line at 3.3 Hz, a
100 µrad line at 10 Hz and a 2 µrad mesh line: the error against the same record filtered inside a
10 s stretch is 84 µrad at the first sample with scipy's default padding, 29 µrad with odd padding of
one settling time, and < 0.02 µrad after 3 periods (0.3 s). See `bandpass(trim=True)`."""


def bandpass_settling_samples(fs_hz: float, low_hz: float = BANDPASS_HZ[0]) -> int:
    """Samples of the band-pass's start-up (and run-out) transient: 3 periods of ``low_hz`` at ``fs_hz``."""
    return int(math.ceil(BANDPASS_SETTLE_PERIODS * _positive(fs_hz, "fs_hz") / _positive(low_hz, "low_hz")))


def bandpass(x, fs_hz: float, low_hz: float = BANDPASS_HZ[0], high_hz: float = BANDPASS_HZ[1],
             order: int = 4, axis: int = -1, trim: bool = False) -> np.ndarray:
    """Zero-phase band-pass (Butterworth, forward-backward `sosfiltfilt`), 10–1000 Hz by default.

    The record is extended at both ends by odd reflection over one settling time
    (`bandpass_settling_samples`, or what the record allows), which keeps a static offset and slow
    drifts from starting the filter with a step; the rest of the transient (out-of-band lines whose
    reflection differs from their continuation) decays within the settling time, which
    ``trim=True`` discards.

    Parameters
    ----------
    x : array_like
        Signal sampled at `fs_hz` (any shape; filtered along `axis`).
    fs_hz : float
        Sampling rate (Hz).
    low_hz, high_hz : float
        Pass band edges (Hz), 0 < low_hz < high_hz < fs_hz/2.
    order : int, default 4
        Butterworth order (the forward-backward pass doubles the attenuation; the gain at the
        edges is -6 dB).
    trim : bool, default False
        Drop `bandpass_settling_samples` samples at each end (the output is shorter by twice that;
        the first kept sample is input sample ``bandpass_settling_samples(fs_hz, low_hz)``).
    """
    a = _as_1d_or_nd_float(x, "x")
    sos = bandpass_sos(fs_hz, low_hz, high_hz, order)
    minimum = 3 * (2 * len(sos) + 1)
    n = a.shape[axis]
    settle = bandpass_settling_samples(fs_hz, low_hz)
    if n <= minimum:
        raise ValueError(f"x must have more than {minimum} samples along axis {axis} for this filter, "
                         f"got {n}")
    if trim and n <= 2 * settle + 1:
        raise ValueError(f"x must have more than {2 * settle + 1} samples along axis {axis} to trim the "
                         f"band-pass's settling time ({settle} samples at each end), got {n}")
    y = _sig().sosfiltfilt(sos, a, axis=axis, padtype="odd", padlen=min(settle, n - 1))
    if trim:
        y = np.take(y, np.arange(settle, n - settle), axis=axis)
    return y


# ---------------------------------------------------------------------------------------------------
# angle domain


def resample_to_angle(x, angle_rad, samples_per_rev: int, antialias: bool = True
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Resample a time-sampled signal to a fixed number of samples per shaft revolution.

    Parameters
    ----------
    x : array_like
        Signal (1-D), sampled at the same instants as `angle_rad`.
    angle_rad : array_like
        Shaft angle at each sample (rad), non-decreasing (encoder angles repeat a value when the
        shaft moves less than a count per sample: repeated values are merged; a back-swing of up to
        1/100 revolution is held at the previous maximum). Use the encoder's
        measured angle (`encoder_angle_rad`) for an honest measurement chain.
    samples_per_rev : int
        Output samples per revolution, ≥ 4.
    antialias : bool, default True
        When the signal has more samples per revolution than asked for, interpolate onto an
        integer multiple of the output grid first and decimate with an anti-aliasing FIR
        (`resample_poly`), so content above the new Nyquist order does not fold back.

    Returns
    -------
    angle_grid_rad : np.ndarray
        The output angles ``k * 2 pi / samples_per_rev`` covering the record (aligned to whole
        revolutions of the angle's zero).
    x_angle : np.ndarray
        The signal at those angles: a tone at order q (q cycles per revolution) becomes a tone at
        index frequency q / samples_per_rev whatever the speed.
    """
    a = _as_1d_or_nd_float(x, "x")
    ang = _as_1d_or_nd_float(angle_rad, "angle_rad")
    if a.ndim != 1 or ang.shape != a.shape:
        raise ValueError(f"x and angle_rad must be 1-D of the same length, got {a.shape} and {ang.shape}")
    spr = int(samples_per_rev)
    if spr != samples_per_rev or spr < 4:
        raise ValueError(f"samples_per_rev must be an integer >= 4, got {samples_per_rev!r}")
    d = np.diff(ang)
    if np.any(d < 0):
        if -d.min() > 2.0 * np.pi / 100.0:
            raise ValueError("angle_rad must be non-decreasing (a shaft turning forward; backlash up to "
                             f"1/100 rev is tolerated), got a decrease of {-d.min():g} rad")
        ang = np.maximum.accumulate(ang)  # torsional back-swing of a count or two: hold the angle
    # merge repeated angles (quantised encoder at low speed): mean signal over each plateau. The
    # angle is non-decreasing here, so its plateaus are contiguous: what np.unique gives, without a sort
    first = np.flatnonzero(np.concatenate(([True], np.diff(ang) > 0)))
    uniq, counts = ang[first], np.diff(np.append(first, ang.size))
    if len(uniq) < 2:
        raise ValueError("angle_rad must span more than one distinct value (the shaft must turn)")
    if len(uniq) < len(ang):
        sums = np.add.reduceat(a, first)
        vals = sums / counts
    else:
        vals = a
    step = 2.0 * np.pi / spr
    k0, k1 = int(np.ceil(uniq[0] / step - 1e-9)), int(np.floor(uniq[-1] / step + 1e-9))
    if k1 <= k0:
        raise ValueError(f"angle_rad must cover at least two output samples (2 x {step:g} rad), "
                         f"got a span of {uniq[-1] - uniq[0]:g} rad")
    grid = np.arange(k0, k1 + 1) * step
    in_per_rev = (len(uniq) - 1) / ((uniq[-1] - uniq[0]) / (2.0 * np.pi))
    q = int(np.ceil(in_per_rev / spr)) if antialias else 1
    if q <= 1:
        return grid, np.interp(grid, uniq, vals)
    fine_step = step / q
    n_fine = (k1 - k0) * q + 1
    fine = k0 * step + np.arange(n_fine) * fine_step
    fine = np.minimum(fine, uniq[-1])
    xf = np.interp(fine, uniq, vals)
    xd = _sig().resample_poly(xf, 1, q, padtype="line")
    return grid, xd[: len(grid)]


# ---------------------------------------------------------------------------------------------------
# spectra


def dominant_orders(x, fs_hz: float, shaft_hz: float, n: int = 3, min_order: float = 0.1,
                    max_order: float | None = None) -> list[tuple[float, float]]:
    """The `n` strongest spectral lines of `x` in orders of a shaft rate.

    Parameters
    ----------
    x : array_like
        1-D signal sampled at `fs_hz` (its mean is removed; Hann window).
    fs_hz : float
        Sampling rate (Hz).
    shaft_hz : float
        Reference shaft rate (Hz), e.g. the pinion's speed_rpm / 60.
    n : int
        How many lines, ≥ 1.
    min_order, max_order : float
        Search range in orders (default from 0.1 to the Nyquist frequency).

    Returns
    -------
    list of (order, amplitude) pairs, strongest first; amplitude in the signal's unit (peak, Hann
    corrected). Peaks are local maxima of the magnitude spectrum.
    """
    a = _as_1d_or_nd_float(x, "x")
    if a.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {a.shape}")
    fs, fr = _positive(fs_hz, "fs_hz"), _positive(shaft_hz, "shaft_hz")
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    w = np.hanning(len(a))
    spec = np.abs(np.fft.rfft((a - a.mean()) * w)) * 2.0 / w.sum()
    freqs = np.fft.rfftfreq(len(a), 1.0 / fs)
    orders = freqs / fr
    hi = orders[-1] if max_order is None else float(max_order)
    is_peak = np.zeros(len(spec), bool)
    is_peak[1:-1] = (spec[1:-1] >= spec[:-2]) & (spec[1:-1] > spec[2:])
    is_peak &= (orders >= min_order) & (orders <= hi)
    idx = np.flatnonzero(is_peak)
    idx = idx[np.argsort(spec[idx])[::-1][: int(n)]]
    return [(float(orders[i]), float(spec[i])) for i in idx]
