"""The signals a classifier can be trained on, by name, and how each is made from a scenario file.

Each signal is one 1-D array per scenario plus its sampling rate (Hz for time-domain signals,
samples per input-shaft revolution for angle-domain ones). The processing (band-pass, angle-domain
resampling, noise) is the shared sensor chain in `cosim.sensors` (numpy/scipy only); this module only
picks channels and calls it.

| name            | channels (scenario .npz)                         | processing                                  |
|-----------------|--------------------------------------------------|---------------------------------------------|
| `te`            | `te_count_rad`                                   | none (the paper's count TE, rad)            |
| `te-bandpass`   | `te_count_rad`                                   | band-pass 10-1000 Hz, zero phase (§5.1)     |
| `te-timed`      | `te_timed_rad`                                   | none (encoder TE by edge time-stamps, rad)  |
| `te-timed-bandpass` | `te_timed_rad`                               | band-pass 10-1000 Hz, zero phase            |
| `te-model`      | `te_m`                                           | none (model TE, m; the paper's simulation)  |
| `dte`           | `dte_m`                                          | none (dynamic TE, m)                        |
| `vib-disp`      | `y_p_m`                                          | none (pinion displacement along the LOA, m) |
| `vib-acc`       | `accel_m_per_s2` (else `accel_V`)                | none (accelerometer, 10.24 kHz)             |
| `vib-housing`   | `a_housing`                                      | resampled to 10.24 kHz (housing accelerometer after its anti-aliasing filter) |
| `te-angle`      | `te_timed_rad`, `encoder_in_counts`              | angle-domain resampling, then band-pass of orders 1-100 (= 10-1000 Hz at 600 rpm) |
| `te-count-angle` | `te_count_rad`, `encoder_in_counts`             | as `te-angle`, from the count TE            |
| `vib-acc-angle` | `accel_m_per_s2` (else `accel_V`), `encoder_in_counts` | angle-domain resampling             |
| `vib-housing-angle` | `a_housing`, `encoder_in_counts`             | angle-domain resampling                     |

Every TE channel follows one sign: TE = theta_in Z1/Z2 - theta_out (> 0 when the output lags).
`te_count_rad` comes from whole encoder counts (157 µrad per count), as the paper acquires it: at
the rig's loads the mesh-rate TE ripple is far below a count, so it resolves shaft-rate events
(and the encoders' own mounting errors, several counts once per revolution) only; the time-interval
channel `te_timed_rad` (edges time-stamped at 80 MHz, docs/dataset.md) is the better instrument and
resolves the ripple, as TE test rigs do. `a_housing` (the housing accelerometer, band-limited before
sampling) exists only in datasets made with a GearPair FMU that has that output; `vib-acc` on older
datasets is the pinion-centre point value, point-sampled without anti-aliasing, hence aliased
(docs/physics.md, "Housing accelerometer chain").

Band-passed signals (`te-bandpass`, `te-timed-bandpass`, `te-angle`, `te-count-angle`) are shorter
than their recording by the band-pass's settling time at each end (0.3 s, or 3 revolutions in the
angle domain; `cosim.sensors.BANDPASS_SETTLE_PERIODS`), which is discarded: its start-up transient
would otherwise dominate the first windows of every band-passed recording.

Angle-domain signals have `samples_per_rev` samples per input-shaft (pinion) revolution: by default
1000 for TE and 1024 for acceleration, which is what the 10 kHz / 10.24 kHz channels give at 600 rpm
(the paper's "same samples per revolution" trick of §5.1, done from the encoder angle instead of by
changing the sampling rate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ACCEL_CHANNELS = ("accel_m_per_s2", "accel_V")
COUNTS_PER_REV = 40_000            # 10,000 ppr x 4 (quadrature) unless meta_json says otherwise
BANDPASS_HZ = (10.0, 1000.0)       # the paper's band-pass of the rig TE (§5.1)
REFERENCE_SPEED_RPM = 600.0        # the rig's rated speed: angle-domain band edges are scaled from it
HOUSING_CHANNEL = "a_housing"      # GearPair output (docs/fmu.md), at fs_hz: housing acceleration after the
                                   # sensor and the anti-aliasing filter
OLD_CHANNELS = {"te_count_rad": "te_encoder_rad", "te_timed_rad": "te_encoder_timed_rad"}
"""Channel names of earlier datasets (opposite TE sign): named in the error when only they exist."""


@dataclass(frozen=True)
class Signal:
    """A named input signal: which channels it needs and how it is processed."""

    name: str
    channels: tuple[tuple[str, ...], ...]   # each entry: alternatives, the first present is used
    rate_key: str                           # "fs_hz", "accel_fs_hz" or "angle"
    unit: str
    description: str
    role: str                               # "te" or "vibration" (the two rows of the paper's tables)
    samples_per_rev: int | None = None      # angle-domain only

    @property
    def angle_domain(self) -> bool:
        return self.rate_key == "angle"

    def required_channels(self) -> list[str]:
        """Human-readable list of the channels needed ("a|b" for alternatives)."""
        return ["|".join(alt) for alt in self.channels]


SIGNALS: dict[str, Signal] = {s.name: s for s in [
    Signal("te", (("te_count_rad",),), "fs_hz", "rad", "count TE at the output shaft (the paper's)", "te"),
    Signal("te-bandpass", (("te_count_rad",),), "fs_hz", "rad",
           "count TE, band-passed 10-1000 Hz (zero phase)", "te"),
    Signal("te-timed", (("te_timed_rad",),), "fs_hz", "rad",
           "encoder TE at the output shaft, time-interval method", "te"),
    Signal("te-timed-bandpass", (("te_timed_rad",),), "fs_hz", "rad",
           "time-interval encoder TE, band-passed 10-1000 Hz (zero phase)", "te"),
    Signal("te-model", (("te_m",),), "fs_hz", "m", "model TE along the line of action", "te"),
    Signal("dte", (("dte_m",),), "fs_hz", "m", "model dynamic TE", "te"),
    Signal("vib-disp", (("y_p_m",),), "fs_hz", "m", "pinion vibration displacement (line of action)",
           "vibration"),
    Signal("vib-acc", (ACCEL_CHANNELS,), "accel_fs_hz", "m/s² (or V)", "accelerometer", "vibration"),
    Signal("vib-housing", ((HOUSING_CHANNEL,),), "accel_fs_hz", "m/s²",
           "housing accelerometer (a_housing), resampled to the DAQ's 10.24 kHz", "vibration"),
    Signal("te-angle", (("te_timed_rad",), ("encoder_in_counts",)), "angle", "rad",
           "time-interval encoder TE resampled to fixed samples per input revolution, orders 1-100", "te",
           samples_per_rev=1000),
    Signal("te-count-angle", (("te_count_rad",), ("encoder_in_counts",)), "angle", "rad",
           "count TE resampled to fixed samples per input revolution, orders 1-100", "te",
           samples_per_rev=1000),
    Signal("vib-acc-angle", (ACCEL_CHANNELS, ("encoder_in_counts",)), "angle", "m/s² (or V)",
           "accelerometer resampled to fixed samples per input revolution", "vibration",
           samples_per_rev=1024),
    Signal("vib-housing-angle", ((HOUSING_CHANNEL,), ("encoder_in_counts",)), "angle", "m/s²",
           "housing accelerometer resampled to fixed samples per input revolution", "vibration",
           samples_per_rev=1024),
]}


def get_signal(name: str) -> Signal:
    try:
        return SIGNALS[name]
    except KeyError:
        raise ValueError(f"signal must be one of {', '.join(SIGNALS)}, got {name!r}") from None


def resolve_channels(signal: Signal, available, where: str = "dataset") -> list[str]:
    """The concrete channel names `signal` uses among `available`; clear error if one is missing."""
    available = set(available)
    chosen = []
    for alternatives in signal.channels:
        hit = next((c for c in alternatives if c in available), None)
        if hit is None:
            hint = ""
            old = [OLD_CHANNELS[c] for c in alternatives if OLD_CHANNELS.get(c) in available]
            if old:
                hint = (f"; {where} has the earlier versions' channel {old[0]!r} (TE of the opposite sign): "
                        f"regenerate the dataset with gear-cosim batch")
            elif HOUSING_CHANNEL in alternatives:
                hint = ("; a_housing is written only by a GearPair FMU with the housing accelerometer "
                        "output (this version's): rebuild the FMUs and regenerate the dataset, or use vib-acc")
            raise ValueError(
                f"signal {signal.name!r} needs channel {' or '.join(repr(c) for c in alternatives)}, "
                f"which {where} does not have (it has: {', '.join(sorted(available)) or 'nothing'}){hint}")
        chosen.append(hit)
    return chosen


def _sensors():
    from cosim import sensors  # numpy/scipy only (architecture.md); imported lazily

    return sensors


def bandpass(x: np.ndarray, fs: float, low_hz: float, high_hz: float, trim: bool = True) -> np.ndarray:
    """Zero-phase band-pass (the shared sensor chain). `trim` (default) drops the filter's settling
    time at each end, 3 periods of `low_hz` (`cosim.sensors.bandpass_settling_samples`: 0.3 s at
    10 Hz, 3 revolutions in the angle domain), where the start-up transient of a finite record would
    otherwise dominate the first windows."""
    return np.asarray(_sensors().bandpass(x, fs, low_hz, high_hz, trim=trim), dtype=np.float64)


def add_noise(x: np.ndarray, snr_db: float, rng: np.random.Generator,
              reference: str = "zero-mean") -> np.ndarray:
    """Gaussian white noise at `snr_db` (the shared sensor chain; `reference` "zero-mean" or "raw")."""
    return np.asarray(_sensors().add_noise(x, snr_db, rng=rng, reference=reference), dtype=np.float64)


def angle_resample(x: np.ndarray, t_x: np.ndarray, theta_rad: np.ndarray, t_theta: np.ndarray,
                   samples_per_rev: int) -> np.ndarray:
    """`x` (sampled at times `t_x`) resampled at equal steps of the shaft angle `theta_rad` (sampled at
    `t_theta`), `samples_per_rev` per revolution, every sample the record covers
    (`classifier.angle_domain.resample_to_angle` with ``whole_revolutions=False``)."""
    from classifier.angle_domain import resample_to_angle

    y, _ = resample_to_angle(x, t_x, theta_rad, t_theta, int(samples_per_rev), whole_revolutions=False)
    return y


def extract(signal: Signal | str, arrays: dict, meta: dict, samples_per_rev: int | None = None,
            where: str = "scenario") -> tuple[np.ndarray, float]:
    """The signal's samples (float64) and rate (Hz, or samples per revolution) from one scenario.

    `arrays` maps channel names to arrays as stored in the scenario `.npz`; `meta` is its meta_json.
    """
    sig = get_signal(signal) if isinstance(signal, str) else signal
    names = resolve_channels(sig, arrays.keys(), where)
    x = np.asarray(arrays[names[0]], dtype=np.float64)
    if sig.rate_key == "fs_hz":
        fs = float(meta["fs_hz"])
        if sig.name in ("te-bandpass", "te-timed-bandpass"):
            x = bandpass(x, fs, *BANDPASS_HZ)
        return x, fs
    if sig.rate_key == "accel_fs_hz":
        fa = float(meta["accel_fs_hz"])
        if names[0] == HOUSING_CHANNEL:   # on the model's time base: what the 10.24 kHz DAQ reads
            x = np.asarray(_sensors().resample_rate(x, float(meta["fs_hz"]), fa), dtype=np.float64)
        return x, fa
    # angle domain
    spr = int(samples_per_rev or sig.samples_per_rev)
    fs = float(meta["fs_hz"])
    cpr = int(meta.get("encoder_counts_per_rev", COUNTS_PER_REV))
    theta = _sensors().encoder_angle_rad(np.asarray(arrays[names[1]]), cpr)
    n_theta = theta.size
    t_theta = np.arange(n_theta) / fs
    if names[0] in ACCEL_CHANNELS:   # on the accelerometer's time base
        fa = float(meta["accel_fs_hz"])
        t_x = np.arange(x.size) / fa
        t_x = t_x[t_x <= t_theta[-1]]
        x = x[: t_x.size]
    else:
        t_x = t_theta
    y = angle_resample(x, t_x, theta, t_theta, spr)
    if sig.name in ("te-angle", "te-count-angle"):
        # band-pass in orders: 10-1000 Hz at the 600 rpm reference = orders 1-100 of the input shaft
        rev_per_s = REFERENCE_SPEED_RPM / 60.0
        y = bandpass(y, spr, BANDPASS_HZ[0] / rev_per_s, BANDPASS_HZ[1] / rev_per_s)
    return y, float(spr)
