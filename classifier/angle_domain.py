"""Angle-domain processing: shaft angle from the encoders, resampling to angle, time-synchronous averages.

Numpy/scipy only (no torch): the condition indicators (`classifier.indicators`) and the baseline
methods build on it, and a user's own recordings go through the same chain (docs/condition-monitoring.md).

The chain, for one recording of the rig (channels of docs/dataset.md):

1. `angle_from_counts`: the measured shaft angle from an encoder's counts (``encoder_in_counts`` for
   the pinion, ``encoder_out_counts`` for the gear; `cosim.sensors.encoder_angle_rad`).
2. `resample_to_angle`: a channel sampled in time (the TE channels on the encoders' 10 kHz time base,
   the accelerometer on its own 10.24 kHz card) resampled at equal steps of that angle, whole
   revolutions from a multiple of 2 pi (`cosim.sensors.resample_to_angle` does the resampling).
3. `tsa`: the time-synchronous average (McFadden 1987; Lebold et al. 2000): the mean of the angle-
   domain signal over whole periods of ``revs_per_period`` shaft revolutions. What is not synchronous
   with that period averages away (noise as 1/sqrt(periods), lines of other orders about as 1/periods).
4. `shaft_tsa` does 1-3 for a dataset recording and returns a `TSAResult` (`shaft_angle_signal`: 1-2,
   the periods before averaging); the period is the hunting period (`hunting_period_revs`), after
   which the same pair of teeth meets again.

Angle origin and tooth numbering: the TSA's sample 0 is at a whole multiple of ``revs_per_period``
revolutions of the shaft's measured angle (encoder count 0, the simulation's angle zero, at which
pinion tooth 0 enters contact: docs/architecture.md). Tooth n of a shaft with z teeth occupies the
TSA angles [n, n + 1) x 2 pi / z of each revolution, counted in the shaft's direction of rotation.

Example
-------
>>> import numpy as np
>>> from classifier import angle_domain as ad
>>> fs = 10_000.0
>>> t = np.arange(20_000) / fs                              # 2 s at 10 kHz
>>> theta = 2 * np.pi * (10.0 * t + 0.5 * t ** 2)           # 600 rpm, speeding up
>>> counts = np.rint(theta / (2 * np.pi) * 40_000).astype(np.int64)
>>> x = np.cos(50 * theta)                                  # order 50 (a mesh order)
>>> xa, theta0 = ad.resample_to_angle(x, t, ad.angle_from_counts(counts, 40_000), t, 1000)
>>> xa.size % 1000, theta0
(0, 0.0)
>>> avg = ad.tsa(xa, 1000)
>>> bool(np.max(np.abs(avg - np.cos(50 * 2 * np.pi * np.arange(1000) / 1000))) < 2e-2)   # linear interpolation: 1.3 %
True
>>> ad.hunting_period_revs(50, 150), ad.hunting_period_revs(19, 48)
(3, 48)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from cosim import dataset as _ds   # numpy-only (architecture.md)
from cosim import sensors as _sensors

SHAFTS = ("pinion", "gear")
"""The two shafts of the pair: the pinion (input, `encoder_in_counts`) and the gear (output)."""
ENCODER_CHANNEL = {"pinion": "encoder_in_counts", "gear": "encoder_out_counts"}
"""Encoder count channel of each shaft (docs/dataset.md)."""
DEFAULT_SAMPLES_PER_REV = 1024
"""Angle-domain samples per pinion revolution by default: what the 10.24 kHz accelerometer gives at
600 rpm (the 10 kHz encoder channels give 1000); the gear gets the same samples per tooth."""


def _int_at_least(value, name: str, low: int) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}") from None
    if v != value or v < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return v


def angle_from_counts(counts, counts_per_rev: int = _sensors.COUNTS_PER_REV) -> np.ndarray:
    """Measured shaft angle (rad) from encoder counts: ``counts * 2 pi / counts_per_rev``.

    Parameters
    ----------
    counts : array_like of int
        Encoder counts (``encoder_in_counts`` / ``encoder_out_counts``), from the encoder's zero.
    counts_per_rev : int, default 40,000
        Counts per revolution (pulses per revolution x 4 for quadrature; the dataset's
        ``meta_json.encoder_counts_per_rev``).
    """
    return _sensors.encoder_angle_rad(counts, counts_per_rev)


def resample_to_angle(x, t_x_s, theta_rad, t_theta_s, samples_per_rev: int,
                      whole_revolutions: bool = True) -> tuple[np.ndarray, float]:
    """Resample a time-sampled signal at uniform shaft angle, from a measured angle channel.

    The angle (sampled at ``t_theta_s``, e.g. the encoder at 10 kHz) is interpolated linearly at the
    signal's instants ``t_x_s`` (e.g. the accelerometer's 10.24 kHz); signal samples outside the angle
    channel's time span are dropped. `cosim.sensors.resample_to_angle` then resamples at
    ``k * 2 pi / samples_per_rev`` (anti-aliased when the signal has more samples per revolution than
    asked for; repeated encoder angles merged).

    Parameters
    ----------
    x : array_like
        Signal, 1-D, sampled at ``t_x_s``.
    t_x_s : array_like
        Sampling instants of ``x`` (s), increasing, same length as ``x``.
    theta_rad : array_like
        Measured shaft angle (rad), non-decreasing (`angle_from_counts`).
    t_theta_s : array_like
        Sampling instants of ``theta_rad`` (s), increasing, same length; the same time origin as
        ``t_x_s`` (the dataset's ``time_s`` and ``accel_time_s`` both start at 0).
    samples_per_rev : int
        Output samples per shaft revolution, >= 4.
    whole_revolutions : bool, default True
        Keep whole revolutions only, the first starting at a multiple of 2 pi of the measured angle.
        False: every output sample the record covers (``classifier.signals`` windows use this).

    Returns
    -------
    x_angle : np.ndarray
        The signal at shaft angles ``theta0_rad + k * 2 pi / samples_per_rev``, k = 0, 1, ...; with
        ``whole_revolutions`` its length is a multiple of ``samples_per_rev``.
    theta0_rad : float
        Shaft angle of ``x_angle[0]`` (rad); a multiple of 2 pi with ``whole_revolutions``.
    """
    a = np.asarray(x, dtype=float)
    tx = np.asarray(t_x_s, dtype=float)
    th = np.asarray(theta_rad, dtype=float)
    tt = np.asarray(t_theta_s, dtype=float)
    if a.ndim != 1 or tx.shape != a.shape:
        raise ValueError(f"x and t_x_s must be 1-D of the same length, got {a.shape} and {tx.shape}")
    if th.ndim != 1 or tt.shape != th.shape or th.size < 2:
        raise ValueError(f"theta_rad and t_theta_s must be 1-D of the same length >= 2, got {th.shape} "
                         f"and {tt.shape}")
    spr = _int_at_least(samples_per_rev, "samples_per_rev", 4)
    same_base = tx.shape == tt.shape and (tx is tt or np.array_equal(tx, tt))
    if same_base:
        theta_at_x = th
    else:
        if tx.size > 1 and np.any(np.diff(tx) <= 0):
            raise ValueError("t_x_s must be strictly increasing")
        if np.any(np.diff(tt) <= 0):
            raise ValueError("t_theta_s must be strictly increasing")
        inside = (tx >= tt[0]) & (tx <= tt[-1])
        a, tx = a[inside], tx[inside]
        if a.size < 2:
            raise ValueError(f"t_x_s must overlap t_theta_s = [{tt[0]:g}, {tt[-1]:g}] s by at least two "
                             "samples")
        theta_at_x = np.interp(tx, tt, th)
    grid, y = _sensors.resample_to_angle(a, theta_at_x, spr)
    if not whole_revolutions:
        return np.asarray(y, dtype=float), float(grid[0])
    step = 2.0 * np.pi / spr
    k0 = int(round(grid[0] / step))
    start = (-k0) % spr
    n_revs = (y.size - start) // spr
    if n_revs < 1:
        raise ValueError(f"x must span at least one whole shaft revolution from a multiple of 2 pi, got "
                         f"{(grid[-1] - grid[0]) / (2 * np.pi):.3g} revolutions from {grid[0]:.4g} rad")
    return (np.asarray(y[start:start + n_revs * spr], dtype=float),
            float((k0 + start) * step))


def hunting_period_revs(z_shaft: int, z_mate: int) -> int:
    """Revolutions of a shaft after which the same pair of teeth meets again: ``z_mate // gcd``.

    Tooth n of the shaft meets mate tooth (n + r z_shaft) mod z_mate in its revolution r; the pattern
    repeats when r z_shaft is a multiple of z_mate, i.e. after ``z_mate / gcd(z_shaft, z_mate)``
    revolutions (the hunting tooth period, in revolutions of this shaft).

    Parameters
    ----------
    z_shaft : int
        Teeth of the gear on the shaft being averaged, >= 1.
    z_mate : int
        Teeth of its mate, >= 1.

    Examples: the rig's 50/150 pair: pinion 3, gear 1; Table 2's 19/48: pinion 48, gear 19.
    """
    zs = _int_at_least(z_shaft, "z_shaft", 1)
    zm = _int_at_least(z_mate, "z_mate", 1)
    return zm // math.gcd(zs, zm)


def tsa(x_angle, samples_per_rev: int, revs_per_period: int = 1) -> np.ndarray:
    """Time-synchronous average: the mean over the whole periods of ``revs_per_period`` revolutions.

    ``TSA[i] = (1 / P) sum_{p=0}^{P-1} x[p L + i]``, ``L = samples_per_rev * revs_per_period``,
    ``P = len(x_angle) // L`` (trailing samples of an incomplete period are not used). Components
    synchronous with the period are kept; the rest falls as 1/sqrt(P) (McFadden 1987).

    Parameters
    ----------
    x_angle : array_like
        Angle-domain signal, 1-D, sample 0 at the period's angle origin (`resample_to_angle`).
    samples_per_rev : int
        Samples per revolution, >= 1.
    revs_per_period : int, default 1
        Revolutions per averaging period, >= 1 (`hunting_period_revs` for the tooth-pair pattern).

    Returns
    -------
    np.ndarray of length ``samples_per_rev * revs_per_period``.
    """
    a = np.asarray(x_angle, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"x_angle must be 1-D, got shape {a.shape}")
    spr = _int_at_least(samples_per_rev, "samples_per_rev", 1)
    rpp = _int_at_least(revs_per_period, "revs_per_period", 1)
    length = spr * rpp
    n = a.size // length
    if n < 1:
        raise ValueError(f"x_angle must hold at least one period of samples_per_rev x revs_per_period = "
                         f"{spr} x {rpp} = {length} samples, got {a.size}")
    return a[: n * length].reshape(n, length).mean(axis=0)


@dataclass(frozen=True)
class TSAResult:
    """A shaft's time-synchronous average of one channel (`shaft_tsa`).

    Attributes
    ----------
    signal : np.ndarray
        The TSA, length ``samples_per_rev * revs_per_period``, in ``unit``; sample 0 at a whole
        multiple of ``revs_per_period`` revolutions of the shaft's measured angle.
    samples_per_rev : int
        Samples per revolution of this shaft.
    revs_per_period : int
        Revolutions of this shaft averaged as one period.
    n_periods : int
        Periods averaged.
    teeth : int
        Teeth of the gear on this shaft.
    unit : str
        Unit of the channel (``rad``, ``m/s2``, ...).
    channel : str
        The dataset channel averaged.
    shaft : str
        ``"pinion"`` or ``"gear"``.
    theta0_rad : float
        Measured shaft angle of the first averaged sample (rad).
    """

    signal: np.ndarray
    samples_per_rev: int
    revs_per_period: int
    n_periods: int
    teeth: int
    unit: str
    channel: str
    shaft: str = "pinion"
    theta0_rad: float = 0.0


def _time_base(arrays: Mapping[str, Any], channel: str, meta: Mapping[str, Any]) -> np.ndarray:
    """Sampling instants (s) of a dataset channel: the accelerometer's or the encoders' time base."""
    accel = channel in _ds.ACCEL_CHANNELS
    key, rate_key = ("accel_time_s", "accel_fs_hz") if accel else ("time_s", "fs_hz")
    n = np.asarray(arrays[channel]).shape[-1]
    if key in arrays and np.asarray(arrays[key]).shape == (n,):
        return np.asarray(arrays[key], dtype=float)
    if rate_key not in meta:
        raise ValueError(f"meta must give {rate_key!r} (Hz) for channel {channel!r}, or arrays must hold "
                         f"{key!r}")
    rate = float(meta[rate_key])
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"meta[{rate_key!r}] must be a finite rate > 0 Hz, got {meta[rate_key]!r}")
    return np.arange(n) / rate


def shaft_tsa(arrays, meta: Mapping[str, Any] | None = None, channel: str = "te_timed_rad",
              shaft: str = "pinion", samples_per_rev: int | None = None,
              revs_per_period: int | None = None) -> TSAResult:
    """TSA of one channel of a dataset recording, per shaft, from that shaft's encoder counts.

    Parameters
    ----------
    arrays : mapping or cosim.dataset.Recording
        Channel name -> array, as in a scenario ``.npz`` (docs/dataset.md); a `cosim.dataset.Recording`
        (then ``meta`` may be omitted).
    meta : mapping
        The scenario's ``meta_json``: ``fs_hz``, ``accel_fs_hz``, ``z1``, ``z2`` and
        ``encoder_counts_per_rev`` (default 40,000) are read.
    channel : str, default ``"te_timed_rad"``
        The channel to average: ``te_timed_rad``, ``te_count_rad``, ``accel_m_per_s2`` (the housing
        accelerometer at 10.24 kHz), or any other channel on either time base.
    shaft : {"pinion", "gear"}
        Whose angle to resample by: the pinion's (``encoder_in_counts``, teeth ``z1``) or the gear's
        (``encoder_out_counts``, teeth ``z2``).
    samples_per_rev : int, optional
        Samples per revolution of that shaft; default 1024 for the pinion and
        ``round(1024 z2 / z1)`` for the gear (the same samples per tooth).
    revs_per_period : int, optional
        Revolutions per averaging period; default the hunting period
        ``hunting_period_revs(teeth, mate teeth)`` (rig: pinion 3, gear 1; Table 2: 48 and 19).
        The record must hold at least one period; 1 gives a per-revolution TSA of a shorter record.

    Returns
    -------
    TSAResult
    """
    arrays, meta = _recording(arrays, meta)
    teeth, spr, rpp = _shaft_layout(meta, shaft, samples_per_rev, revs_per_period)
    x_angle, theta0 = shaft_angle_signal(arrays, meta, channel, shaft, spr, rpp)
    unit = (meta.get("units") or {}).get(channel) or _ds.UNITS.get(channel, "unknown")
    return TSAResult(signal=tsa(x_angle, spr, rpp), samples_per_rev=spr, revs_per_period=rpp,
                     n_periods=x_angle.size // (spr * rpp), teeth=teeth, unit=str(unit), channel=channel,
                     shaft=shaft, theta0_rad=theta0)


def _recording(arrays, meta):
    """(arrays, meta) of a recording given as a mapping plus its meta, or as a Scenario."""
    if meta is None:
        if hasattr(arrays, "arrays") and hasattr(arrays, "meta"):
            return arrays.arrays, arrays.meta
        raise ValueError("meta must be the scenario's meta_json (a mapping) unless arrays is a "
                         "cosim.dataset.Recording")
    return arrays, meta


def _shaft_layout(meta, shaft, samples_per_rev, revs_per_period) -> tuple[int, int, int]:
    """Checked (teeth, samples per revolution, revolutions per period) of a shaft, defaults resolved."""
    if shaft not in SHAFTS:
        raise ValueError(f"shaft must be one of {', '.join(SHAFTS)}, got {shaft!r}")
    for key in ("z1", "z2"):
        if key not in meta:
            raise ValueError(f"meta must give {key!r} (teeth of the {'pinion' if key == 'z1' else 'gear'})")
    z1 = _int_at_least(meta["z1"], "meta['z1']", 1)
    z2 = _int_at_least(meta["z2"], "meta['z2']", 1)
    teeth, mate = (z1, z2) if shaft == "pinion" else (z2, z1)
    spr = (DEFAULT_SAMPLES_PER_REV if shaft == "pinion" else int(round(DEFAULT_SAMPLES_PER_REV * z2 / z1))
           ) if samples_per_rev is None else _int_at_least(samples_per_rev, "samples_per_rev", 4)
    rpp = (hunting_period_revs(teeth, mate) if revs_per_period is None
           else _int_at_least(revs_per_period, "revs_per_period", 1))
    return teeth, spr, rpp


def shaft_angle_signal(arrays, meta: Mapping[str, Any] | None = None, channel: str = "te_timed_rad",
                       shaft: str = "pinion", samples_per_rev: int | None = None,
                       revs_per_period: int | None = None) -> tuple[np.ndarray, float]:
    """The channel at uniform angle of a shaft, whole periods from a multiple of ``revs_per_period``.

    What `shaft_tsa` averages (same parameters and defaults): the channel resampled by the shaft's
    encoder angle (`resample_to_angle`), its first sample at a whole multiple of ``revs_per_period``
    revolutions, cut to whole periods. Returns ``(x_angle, theta0_rad)``, ``theta0_rad`` the measured
    shaft angle of ``x_angle[0]``; ``x_angle.reshape(-1, samples_per_rev * revs_per_period)`` are the
    periods (for windows of the angle-domain signal, or a TSA of part of the record).
    """
    arrays, meta = _recording(arrays, meta)
    teeth, spr, rpp = _shaft_layout(meta, shaft, samples_per_rev, revs_per_period)
    enc = ENCODER_CHANNEL[shaft]
    for name in (channel, enc):
        if name not in arrays:
            raise ValueError(f"channel {name!r} is not in the recording (it has: "
                             f"{', '.join(sorted(arrays)) or 'nothing'})")
    cpr = meta.get("encoder_counts_per_rev", _sensors.COUNTS_PER_REV)
    theta = angle_from_counts(np.asarray(arrays[enc]), cpr)
    t_theta = _time_base(arrays, enc, meta)
    x = np.asarray(arrays[channel], dtype=float)
    t_x = t_theta if channel not in _ds.ACCEL_CHANNELS else _time_base(arrays, channel, meta)
    if x.shape != t_x.shape:
        raise ValueError(f"channel {channel!r} must have one sample per instant of its time base, got "
                         f"shape {x.shape} against {t_x.shape}")
    x_angle, theta0 = resample_to_angle(x, t_x, theta, t_theta, spr)
    rev0 = int(round(theta0 / (2.0 * np.pi)))
    skip = (-rev0) % rpp                # start the period at a whole multiple of rpp revolutions
    x_angle = x_angle[skip * spr:]
    n_periods = x_angle.size // (spr * rpp)
    if n_periods < 1:
        raise ValueError(f"revs_per_period = {rpp} {shaft} revolutions (the hunting period unless given) "
                         f"must fit in the record, which holds {x_angle.size // spr + skip} whole "
                         f"revolutions ({skip} skipped to start at a multiple of {rpp}); record longer "
                         "or pass revs_per_period=1")
    return x_angle[: n_periods * spr * rpp], float(theta0 + skip * 2.0 * np.pi)
