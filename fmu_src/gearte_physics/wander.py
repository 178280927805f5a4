"""Seeded band-limited random wander: the run-to-run fluctuation of the rig's drive and load (no FMI).

A real servo's speed and a real powder brake's torque are never exactly their setpoints: they wander
slowly and randomly about them (run-to-run scatter, docs/physics.md "Run-to-run scatter"). The FMUs
generate that wander themselves, deterministically from a seed, so that any FMI host gets the same:

    w(t) = sum_k a sin(2 pi f_k t + phi_k),   k = 1..K,   a = rms sqrt(2 / K)

with the K frequencies f_k drawn uniformly in (0, bandwidth_Hz] and the phases phi_k uniformly in
[0, 2 pi) from ``numpy.random.default_rng(SeedSequence([WANDER_TAG, seed]))``. Its time-averaged mean
square is exactly ``rms²`` for a record long against 1 / min|f_j - f_k| (K equal tones); it has no
power above ``bandwidth_Hz``; over K = 32 random tones its amplitude distribution is close to Gaussian
(central limit), i.e. a band-limited random process of flat expected spectrum.

Cost: values are computed in chunks of `CHUNK` steps with numpy (K x CHUNK sines, ~0.3 µs per step),
so a step costs one list index. The time base is the generator's own (the sum of the steps taken),
so a host's step sizes change nothing but the sampling of the same w(t).
"""

from __future__ import annotations

import math

import numpy as np

WANDER_TAG = 0x57414E44
"""Random-stream tag ("WAND") of the wander's tones: seed s draws from SeedSequence([WANDER_TAG, s])."""
N_TONES = 32
"""Tones of the sum (enough for a near-Gaussian amplitude distribution)."""
CHUNK = 4096
"""Steps computed at once."""
MAX_BANDWIDTH_HZ = 5000.0
"""Highest ``bandwidth_Hz`` the FMUs accept (their declared max): the Nyquist frequency 1 / (2 h) of the
rig's 1e-4 s step, above which a step samples a tone aliased. A wander is a slow drift (the defaults:
30 Hz for the servo's speed, 3.2 Hz for the brake's torque)."""


def wander_tones(rms: float, bandwidth_Hz: float, seed: int, n_tones: int = N_TONES
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """(frequencies Hz, phases rad, amplitude) of the wander of seed ``seed``.

    Parameters
    ----------
    rms : float
        Root-mean-square of the wander (its unit: rad/s for a speed, 1 for a torque fraction), >= 0.
    bandwidth_Hz : float
        Highest tone frequency (Hz), > 0.
    seed : int
        Seed, >= 0.
    """
    if not (math.isfinite(rms) and rms >= 0.0):
        raise ValueError(f"rms must be a finite number >= 0, got {rms}")
    if not (math.isfinite(bandwidth_Hz) and bandwidth_Hz > 0.0):
        raise ValueError(f"bandwidth_Hz must be a finite number > 0 Hz, got {bandwidth_Hz}")
    if isinstance(seed, bool) or int(seed) != seed or int(seed) < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed}")
    rng = np.random.default_rng(np.random.SeedSequence([WANDER_TAG, int(seed)]))
    f = bandwidth_Hz * (1.0 - rng.random(n_tones))          # uniform in (0, bandwidth]
    ph = rng.uniform(0.0, 2.0 * math.pi, n_tones)
    return f, ph, float(rms) * math.sqrt(2.0 / n_tones)


def wander_values(t_s, rms: float, bandwidth_Hz: float, seed: int) -> np.ndarray:
    """The wander w(t) at times ``t_s`` (s), vectorised (the same values `Wander` steps through)."""
    f, ph, a = wander_tones(rms, bandwidth_Hz, seed)
    t = np.asarray(t_s, dtype=float)
    return a * np.sin(np.multiply.outer(t, 2.0 * math.pi * f) + ph).sum(axis=-1)


class Wander:
    """Steps through w(t) of `wander_values`: ``next(h)`` returns w at the present time, then advances
    the time by ``h`` (s). A zero ``rms`` is a wander that is always 0 (and costs nothing to make).

    Example
    -------
    >>> w = Wander(rms=0.01, bandwidth_Hz=5.0, seed=3)
    >>> v = [w.next(1e-3) for _ in range(3)]
    >>> bool(np.allclose(v, wander_values([0.0, 1e-3, 2e-3], 0.01, 5.0, 3)))
    True
    """

    __slots__ = ("_f2pi", "_ph", "_a", "_buf", "_i", "_t0", "_h", "_t_set", "active")

    def __init__(self, rms: float = 0.0, bandwidth_Hz: float = 1.0, seed: int = 0) -> None:
        f, self._ph, self._a = wander_tones(rms, bandwidth_Hz, seed)
        self._f2pi = 2.0 * math.pi * f
        self.active = rms > 0.0
        self._buf: list[float] = []
        self._i = 0
        self._t0 = 0.0
        self._h = -1.0
        self._t_set = 0.0

    @property
    def time_s(self) -> float:
        """The present time of the wander (s)."""
        return self._t_set if self._h < 0.0 else self._t0 + self._i * self._h

    def _fill(self, h_s: float) -> None:
        self._t0, self._h, self._i = self.time_s, h_s, 0
        if self._h < 0.0:
            raise ValueError(f"h_s must be >= 0 s, got {h_s}")
        t = self._t0 + np.arange(CHUNK) * h_s
        self._buf = (self._a * np.sin(np.multiply.outer(t, self._f2pi) + self._ph).sum(axis=1)).tolist()

    def next(self, h_s: float) -> float:
        """w at the present time (0 when inactive); then the time advances by ``h_s``."""
        if not self.active:
            return 0.0
        if h_s != self._h or self._i >= CHUNK:
            self._fill(h_s)
        v = self._buf[self._i]
        self._i += 1
        return v

    def set_time(self, time_s: float) -> None:
        """Put the wander at time ``time_s`` (s) (an FMU state restored)."""
        self._t_set = float(time_s)
        self._h = -1.0
