"""Magnetic powder brake of the test rig, loading the output shaft (no FMI here).

    T_b dT/dt = T_set - T                         excitation (coil + powder) lag, first order
    tau       = (T + T_r) (1 + r(psi)) tanh(omega / omega_s)
    r(psi)    = a_1 sin(psi + phi) + a_2 sin(2 psi + phi)      torque ripple at brake shaft orders

The smooth sign makes the torque always oppose rotation. ``psi`` is the brake rotor's angle
(integrated from the output-shaft speed). The ripple is the brake's own: a rotor running eccentric
in its housing varies the powder gap once per revolution (order 1), an out-of-round or tilted rotor
twice (order 2); its size is a fraction of the torque (the powder's shear stress scales with the
excitation).

``T_r`` (N·m) is the residual drag at zero excitation (remanence of the powder, seals and the
output-shaft bearings): a real rig is never unloaded, and without it a "0 N·m" run would carry no mesh
load at all, so TE and vibration would be identically zero. ``T_set`` (N·m, >= 0) is the torque setpoint (a parameter or an input of the FMU), ``omega`` the
output-shaft speed (rad/s). ``tau`` is positive when it opposes positive rotation, which is exactly
the GearPair's ``tau_load`` convention.

Discretisation: the setpoint is held over a step, so the lag is integrated exactly,
``T(h) = T_set + (T0 - T_set) exp(-h / T_b)``; the smooth sign uses the speed sampled at the start of
the step. A few float operations per step.

Assumed values: T_b = 50 ms (powder brakes respond in tens of milliseconds to a change of
excitation current), omega_s = 0.5 rad/s (about 5 rpm at the output shaft: below it the brake torque
fades smoothly to zero so the brake never drives the shaft; at the rig's 200 rpm output speed
tanh(20.9/0.5) = 1 exactly in double precision). With an explicit coupling at step h the slope of the
smooth sign acts as a viscous damper c = T_set/omega_s on the output inertia I_g; it stays stable while
h c / I_g < 2, i.e. omega_s > T_set h / (2 I_g) (~0.07 rad/s for 10 N·m, h = 1e-4 s, I_g = 7.8e-3
kg·m²), so the default leaves a margin of 7 at 10 N·m. T_r defaults to 0 here; the rig sets it.
Ripple (explicit assumption, "a few %"): a_1 = 2 %, a_2 = 1 % of the torque (powder-brake
datasheets quote torque stability of a few % over a revolution); both 0 = an ideal brake. At 600 rpm
the brake turns at 200 rpm: 3.3 and 6.7 Hz, below the rig's 10 Hz band-pass edge, but they modulate
the mesh load, and so every mesh-rate TE line, by the same fraction.

Torque fluctuation (run-to-run scatter, docs/physics.md "Run-to-run scatter"): at constant
excitation the torque also wanders randomly, ``tau -> tau (1 + w(t))`` with w a seeded band-limited
random wander (`gearte_physics.wander`: rms ``fluctuation_rms_frac``, tones up to
``fluctuation_bandwidth_Hz``, seed ``fluctuation_seed``), 0 by default. Its size comes from
`cosim.scatter.RunScatter`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .wander import MAX_BANDWIDTH_HZ, Wander


@dataclass(frozen=True)
class PowderBrakeParameters:
    """Parameters of the powder brake.

    Parameters
    ----------
    time_constant_s : float
        First-order lag of the brake torque behind its setpoint, s. Default 0.05.
    omega_smooth_rad_s : float
        Speed scale of the smooth sign tanh(omega/omega_s), rad/s. Default 0.5.
    torque_max_Nm : float
        Largest setpoint accepted, N·m (a powder brake of the rig's size). Default 50.
    residual_torque_Nm : float
        Drag at zero excitation (powder remanence, seals, output bearings), N·m, >= 0. Default 0;
        the rig's SSD sets its assumed value (``cosim.ssp.RIG_RESIDUAL_DRAG_NM``).
    ripple_1x_frac, ripple_2x_frac : float
        Torque ripple at brake shaft orders 1 and 2, as fractions of the torque, in [0, 0.5].
        Defaults 0.02 and 0.01.
    ripple_phase_rad : float
        Phase of the ripple at brake angle 0, rad. Default 0.
    fluctuation_rms_frac : float
        RMS of the random torque fluctuation, fraction of the torque, in [0, 0.2]. Default 0 (none).
    fluctuation_bandwidth_Hz : float
        Highest frequency of the fluctuation, Hz, > 0. Default 3.2 (the excitation lag's corner).
    fluctuation_seed : int
        Seed of the fluctuation's tones, >= 0. Default 0.
    """

    time_constant_s: float = 0.05
    omega_smooth_rad_s: float = 0.5
    torque_max_Nm: float = 50.0
    residual_torque_Nm: float = 0.0
    ripple_1x_frac: float = 0.02
    ripple_2x_frac: float = 0.01
    ripple_phase_rad: float = 0.0
    fluctuation_rms_frac: float = 0.0
    fluctuation_bandwidth_Hz: float = 3.2
    fluctuation_seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fluctuation_rms_frac) and 0.0 <= self.fluctuation_rms_frac <= 0.2):
            raise ValueError(f"fluctuation_rms_frac must be in [0, 0.2] (a fraction of the torque), "
                             f"got {self.fluctuation_rms_frac}")
        if not (math.isfinite(self.fluctuation_bandwidth_Hz) and self.fluctuation_bandwidth_Hz > 0.0):
            raise ValueError(f"fluctuation_bandwidth_Hz must be > 0 Hz, got {self.fluctuation_bandwidth_Hz}")
        s = self.fluctuation_seed
        if isinstance(s, bool) or int(s) != s or s < 0:
            raise ValueError(f"fluctuation_seed must be an integer >= 0, got {s}")
        for name, value in (("time_constant_s", self.time_constant_s),
                            ("omega_smooth_rad_s", self.omega_smooth_rad_s),
                            ("torque_max_Nm", self.torque_max_Nm)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if not (math.isfinite(self.residual_torque_Nm) and 0.0 <= self.residual_torque_Nm <= self.torque_max_Nm):
            raise ValueError(f"residual_torque_Nm must be in [0, {self.torque_max_Nm}] N·m, "
                             f"got {self.residual_torque_Nm}")
        for name in ("ripple_1x_frac", "ripple_2x_frac"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 0.5):
                raise ValueError(f"{name} must be in [0, 0.5] (a fraction of the torque), got {v}")
        if not math.isfinite(self.ripple_phase_rad):
            raise ValueError(f"ripple_phase_rad must be finite, got {self.ripple_phase_rad}")

    def ripple(self, brake_angle_rad: float) -> float:
        """Relative torque ripple r(psi) at a brake rotor angle (dimensionless)."""
        ph = self.ripple_phase_rad
        return (self.ripple_1x_frac * math.sin(brake_angle_rad + ph)
                + self.ripple_2x_frac * math.sin(2.0 * brake_angle_rad + ph))


class PowderBrake:
    """The brake's torque lag and smooth sign.

    Example
    -------
    >>> b = PowderBrake(PowderBrakeParameters())
    >>> b.initialise(torque_start_Nm=10.0)
    >>> tau = b.step(torque_set_Nm=10.0, omega_rad_s=20.9, h_s=1e-4)
    >>> round(b.torque_Nm, 6), round(tau / (1 + b.params.ripple(20.9e-4)), 6)   # magnitude; + ripple
    (10.0, 10.0)
    """

    __slots__ = ("params", "torque_Nm", "angle_rad", "_h", "_a", "_inv_ws", "_tb", "_tmax", "_tres",
                 "_rip", "_r1", "_r2", "_ph", "_wander", "_fl")

    def __init__(self, params: PowderBrakeParameters | None = None) -> None:
        self.params = params if params is not None else PowderBrakeParameters()
        p = self.params
        self._tb = p.time_constant_s
        self._inv_ws = 1.0 / p.omega_smooth_rad_s
        self._tmax = p.torque_max_Nm
        self._tres = p.residual_torque_Nm
        self._rip = p.ripple_1x_frac > 0.0 or p.ripple_2x_frac > 0.0
        self._r1, self._r2, self._ph = p.ripple_1x_frac, p.ripple_2x_frac, p.ripple_phase_rad
        self._wander = Wander(p.fluctuation_rms_frac, p.fluctuation_bandwidth_Hz, int(p.fluctuation_seed))
        self._fl = 0.0
        self._h = -1.0
        self._a = 0.0
        self.torque_Nm = 0.0
        self.angle_rad = 0.0

    def check_setpoint(self, torque_set_Nm: float) -> None:
        """Raise ValueError unless 0 <= torque_set_Nm <= torque_max_Nm."""
        if not (math.isfinite(torque_set_Nm) and 0.0 <= torque_set_Nm <= self._tmax):
            raise ValueError(
                f"torque_Nm must be in [0, {self._tmax}] N·m, got {torque_set_Nm}"
            )

    def initialise(self, torque_start_Nm: float = 0.0) -> None:
        """Start in steady state with the brake torque magnitude at ``torque_start_Nm`` (N·m)."""
        self.check_setpoint(torque_start_Nm)
        self.torque_Nm = float(torque_start_Nm)
        self.angle_rad = 0.0
        self._wander.set_time(0.0)
        self._fl = 0.0

    def output(self, omega_rad_s: float) -> float:
        """Brake torque on the shaft for the present magnitude and angle (N·m, positive opposes
        rotation)."""
        t = self.torque_Nm + self._tres
        if self._rip:   # PowderBrakeParameters.ripple, inlined (called every step)
            psi = self.angle_rad
            t *= 1.0 + self._r1 * math.sin(psi + self._ph) + self._r2 * math.sin(2.0 * psi + self._ph)
        if self._wander.active:
            t *= 1.0 + self._fl
        return t * math.tanh(omega_rad_s * self._inv_ws)

    def step(self, torque_set_Nm: float, omega_rad_s: float, h_s: float) -> float:
        """Advance by ``h_s`` (s) with the setpoint held; return the shaft torque at the end (N·m)."""
        if h_s != self._h:
            self._h = h_s
            self._a = math.exp(-h_s / self._tb)
        if torque_set_Nm < 0.0:  # a setpoint below zero means "off" (the brake cannot drive)
            torque_set_Nm = 0.0
        elif torque_set_Nm > self._tmax:
            torque_set_Nm = self._tmax
        t = torque_set_Nm + (self.torque_Nm - torque_set_Nm) * self._a
        self.torque_Nm = t
        if self._rip:
            self.angle_rad = math.fmod(self.angle_rad + omega_rad_s * h_s, 2.0 * math.pi)
        if self._wander.active:
            self._fl = self._wander.next(h_s)            # the fluctuation sampled at the step's start
        return self.output(omega_rad_s)

    def get_state(self) -> tuple[float, float, float, float]:
        """(torque_Nm, angle_rad, fluctuation time s, fluctuation value): the whole internal state."""
        return (self.torque_Nm, self.angle_rad, self._wander.time_s, self._fl)

    def set_state(self, state) -> None:
        self.torque_Nm = float(state[0])
        self.angle_rad = float(state[1]) if len(state) > 1 else 0.0
        self._wander.set_time(float(state[2]) if len(state) > 2 else 0.0)
        self._fl = float(state[3]) if len(state) > 3 else 0.0
