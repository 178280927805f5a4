"""Servo motor of the test rig: a speed loop driving the pinion shaft (no FMI here).

The drive is modelled the way a servo amplifier in speed mode behaves seen from the shaft:

    e       = omega_ref - omega                       speed error (rad/s)
    u       = Kp e + I,      dI/dt = Ki e             PI speed controller -> torque command (N·m)
    u_sat   = clip(u, -tau_max, tau_max)              torque (current) limit
    T_c dtau/dt = u_sat - tau                         closed current loop, first-order lag

``tau`` is the electromagnetic torque applied to the pinion shaft (N·m, positive drives the pinion in
its direction of rotation), which is the GearPair's ``tau_in``: the loop's torque plus the drive's
torque ripple at orders of the motor shaft angle ``phi`` (integrated from the measured speed):

    tau_ripple(phi) = T_cog sin(N_cog phi) + sum_k T_k sin(k p phi),   k = 1, 2, 6

- cogging at ``N_cog = lcm(2 p, N_s)`` per revolution (p pole pairs, N_s stator slots: the
  magnets' attraction to the slots, present at zero current);
- current-loop harmonics at electrical orders 1, 2, 6 (mechanical orders p, 2p, 6p): a DC offset of
  the phase-current sensors gives a ripple at the electrical frequency, a gain mismatch between
  them at twice it, inverter dead time and back-EMF harmonics at six times it.
The ripple is a disturbance added at the shaft; the speed loop sees it only through the speed (its
~34 Hz bandwidth leaves the ripple's 40-240 Hz at 600 rpm unregulated, as on a real drive).

Anti-windup: conditional integration (clamping). When the command sits on the torque limit the
integrator is frozen at the value that puts the command exactly on the limit, so the loop leaves
saturation as soon as the error changes sign.

Discretisation: the speed is sampled once per communication step and held (zero-order hold), so
between limits the controller and the lag are linear with a ramp input and are integrated exactly:
with e constant over a step h, ``u(t) = c0 + r t`` (c0 = Kp e + I0, r = Ki e) and

    tau(h) = c0 + r h - r T_c + (tau0 - c0 + r T_c) exp(-h / T_c).

In saturation the command is the constant limit and ``tau(h) = u_sat + (tau0 - u_sat) exp(-h/T_c)``.
A step that crosses the limit is treated as saturated over the whole step (error O(h) on that one
step only). Cost: a few float operations per step.

The drive the twin models (the seed paper names only "a 45 W G-132A servo motor"):
    The paper's rig runs at 600 rpm on the input shaft with 10 N·m on the output shaft (its §5.2.1).
    With the 50/150 pair the output turns at 200 rpm: the load takes 10 x 2 pi x 200/60 = 209 W, and
    the pinion needs 10 x 50/150 = 3.33 N·m at 62.8 rad/s (plus mesh-friction and bearing losses of
    well under 1 %). (10 N·m at 600 rpm, 628 W, is not the paper's operating point.) A 45 W servo,
    rated torque 45 W / 314 rad/s = 0.14 N·m at a typical 3000 rpm rating, delivers 21 % of that
    power whatever gearing sits between it and the pinion: it can drive the "0 N·m" condition only
    (the brake's residual drag, 0.3 N·m at the output = 0.1 N·m at the pinion, 6.3 W). The twin
    models one drive for both loads, a permanent-magnet AC servo sized for 10 N·m: rated torque
    ``RATED_TORQUE_NM`` = 4.0 N·m (3.33 N·m plus 20 % margin: a 0.75 kW servo rated at 1800 rpm, or
    1 kW at 2400 rpm), peak (limit) torque 12.0 N·m (3 x rated, typical of AC servo drives),
    closed torque-loop time constant T_c = 1 ms (current loop plus the drive's torque filter, a
    ~160 Hz corner: it keeps the speed loop from reacting to the mesh-frequency speed ripple, 500 Hz
    and up at 600 rpm, which a real drive's speed filter also suppresses).
    Speed-loop gains are chosen for the rig preset's rigid-body inertia seen at the pinion,
    J = Ip + Ig (Z1/Z2)^2 ~ 9.4e-4 kg·m² (steel gears 50/150 teeth, module 1 mm, widths 16/20 mm):
    Kp = 0.2 N·m/(rad/s) (speed-loop crossover ~ Kp/J ~ 210 rad/s, ~34 Hz, well below the
    torque loop and the rig's 8.1 kHz mesh mode), Ki = 10 N·m/rad (integral corner Ki/Kp = 50 rad/s,
    integral time 20 ms). Phase lag at crossover: torque loop ~12°, 1e-4 s sample-and-hold ~2°.
    A 50 % load step (10 -> 15 N·m at the output) costs < 4 % speed, recovered within ~0.3 s.
    The motor's rotor inertia is not modelled separately (the gear model's pinion inertia stands
    for the whole input shaft).
    Torque ripple of this drive, as fractions of its rated torque (``COGGING_FRACTION_OF_RATED``,
    ``CURRENT_HARMONIC_FRACTIONS_OF_RATED``: the N·m parameters default to fraction x
    ``RATED_TORQUE_NM``, so this is the one place of these numbers; anchor for the ripple's effect on
    a gear rig at light load: Ottewill & Orkisz 2013, MSSP). The paper's drive is unknown, so no
    datasheet gives them: they are ASSUMED, inside the ranges the literature describes for industrial
    PM servo motors, with the mechanism behind each order cited:
    - cogging, order lcm(2p, N_s) = 24 for 8 poles (p = 4) in 12 slots: 1.5 % of rated = 0.06 N·m.
      The magnets' attraction to the stator teeth, present at zero current; its sources and its
      reduction (skew, slot/pole combination, magnet shaping) to a low percentage of rated torque in
      servo designs: Jahns & Soong 1996, "Pulsating torque minimization techniques for permanent
      magnet AC motor drives - a review", IEEE Trans. Ind. Electron. 43(2), 321-330.
    - current-loop harmonics at electrical orders 1 and 2 (mechanical 4 and 8): a phase-current
      sensor offset gives a torque ripple at the electrical frequency, a gain mismatch between the
      sensors at twice it (Chung & Sul 1998, "Analysis and compensation of current measurement error
      in vector-controlled AC motor drives", IEEE Trans. Ind. Appl. 34(2), 340-345): 0.5 % each;
    - electrical order 6 (mechanical 24): inverter dead time (the 5th and 7th current harmonics,
      Murai, Watanabe & Iwasaki 1987, IEEE Trans. Ind. Appl. 23(5), 881-886) and back-EMF harmonics:
      1 %.
    Cogging and the 6th electrical harmonic fall on the same mechanical order 24 and, with the one
    phase ``ripple_phase_rad``, add in phase (the larger end of |0.06 - 0.04| ... 0.06 + 0.04):
    0.10 N·m at the pinion, as large as the residual drag seen there (0.3 x 50/150 = 0.1 N·m). This is
    what unloads the "0 N·m" mesh: every 0 N·m result of the twin rests on this drive and these
    fractions (docs/physics.md §6). The seed's 45 W motor with the same fractions would ripple by
    0.025 x 0.14 = 0.0036 N·m at order 24, 3.6 % of the drag. All zero = an ideal drive (the rig's
    option ``drive_ripple = false``). The speed loop's crossover (~34 Hz) is far below the rig's mesh
    mode (8.1 kHz).

Speed wander (run-to-run scatter, docs/physics.md "Run-to-run scatter"): the speed the loop holds
wanders about its setpoint; it is added to the setpoint as a seeded band-limited random wander
(`gearte_physics.wander`: rms ``wander_rms_rad_s``, tones up to ``wander_bandwidth_Hz``, seed
``wander_seed``), 0 by default (an exact setpoint). Its size comes from `cosim.scatter.RunScatter`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .wander import MAX_BANDWIDTH_HZ, Wander

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
CURRENT_HARMONICS = (1, 2, 6)
"""Electrical orders of the current-loop torque harmonics (offset, gain mismatch, dead time)."""
RATED_TORQUE_NM = 4.0
"""Rated torque of the modelled drive (N·m): sized for the rig's 10 N·m at 600 rpm (module docstring)."""
COGGING_FRACTION_OF_RATED = 0.015
"""Cogging amplitude as a fraction of the rated torque (module docstring: assumption and sources)."""
CURRENT_HARMONIC_FRACTIONS_OF_RATED = (0.005, 0.005, 0.01)
"""Current-loop harmonic amplitudes at the electrical orders ``CURRENT_HARMONICS``, fractions of rated."""


def cogging_order(pole_pairs: int, slots: int) -> int:
    """Cogging periods per mechanical revolution: lcm(2 p, N_s) (8 poles, 12 slots -> 24)."""
    return math.lcm(2 * int(pole_pairs), int(slots))


def shaft_order_ripple(theta_rad: float, harmonics, _sin=math.sin) -> float:
    """Sum of sines at orders of a shaft angle: ``sum A sin(k theta + phase)`` for (k, A, phase)."""
    total = 0.0
    for k, a, ph in harmonics:   # an explicit loop: ~2.5x faster than sum() over a generator
        total += a * _sin(k * theta_rad + ph)
    return total


def merge_orders(harmonics) -> tuple[tuple[int, float, float], ...]:
    """Terms of equal order added as phasors (cogging and the 6th electrical harmonic share order 24
    for 8 poles in 12 slots): one sine per order, zero terms dropped."""
    acc: dict[int, complex] = {}
    for k, a, ph in harmonics:
        acc[k] = acc.get(k, 0j) + a * complex(math.cos(ph), math.sin(ph))
    return tuple((k, abs(z), math.atan2(z.imag, z.real)) for k, z in sorted(acc.items()) if abs(z) > 0.0)


@dataclass(frozen=True)
class ServoMotorParameters:
    """Parameters of the speed-controlled servo.

    Parameters
    ----------
    kp_Nm_s_per_rad : float
        Proportional gain of the speed loop, N·m per rad/s. Default 0.2.
    ki_Nm_per_rad : float
        Integral gain of the speed loop, N·m per rad (N·m per rad/s per s). Default 10.
    current_time_constant_s : float
        Time constant of the closed current (torque) loop, s. Default 1e-3.
    torque_limit_Nm : float
        Peak torque of the drive (symmetric limit), N·m. Default 12.0.
    rated_torque_Nm : float
        Rated continuous torque, N·m (informative; not enforced; the ripple defaults scale from
        ``RATED_TORQUE_NM``, not from this field). Default ``RATED_TORQUE_NM`` = 4.0.
    pole_pairs : int
        Pole pairs p of the motor, >= 1. Default 4 (8 poles).
    slots : int
        Stator slots N_s, >= 1. Default 12 (cogging order lcm(2p, N_s) = 24).
    cogging_Nm : float
        Cogging torque amplitude, N·m, >= 0. Default ``COGGING_FRACTION_OF_RATED`` x ``RATED_TORQUE_NM``
        = 0.015 x 4.0 = 0.06.
    ripple_e1_Nm, ripple_e2_Nm, ripple_e6_Nm : float
        Current-loop torque harmonics at electrical orders 1, 2, 6 (mechanical p, 2p, 6p), N·m, >= 0.
        Defaults ``CURRENT_HARMONIC_FRACTIONS_OF_RATED`` x ``RATED_TORQUE_NM`` = 0.02, 0.02, 0.04
        (0.5, 0.5, 1 % of rated).
    ripple_phase_rad : float
        Phase of every ripple term at motor angle 0, rad (the rotor's angle at the start of the run
        relative to its magnets). Default 0.
    wander_rms_rad_s : float
        RMS of the speed wander added to the setpoint, rad/s, >= 0. Default 0 (none).
    wander_bandwidth_Hz : float
        Highest frequency of the wander, Hz, > 0. Default 30 (within the speed loop's ~34 Hz).
    wander_seed : int
        Seed of the wander's tones, >= 0. Default 0.
    """

    kp_Nm_s_per_rad: float = 0.2
    ki_Nm_per_rad: float = 10.0
    current_time_constant_s: float = 1e-3
    torque_limit_Nm: float = 12.0
    rated_torque_Nm: float = RATED_TORQUE_NM
    pole_pairs: int = 4
    slots: int = 12
    cogging_Nm: float = COGGING_FRACTION_OF_RATED * RATED_TORQUE_NM
    ripple_e1_Nm: float = CURRENT_HARMONIC_FRACTIONS_OF_RATED[0] * RATED_TORQUE_NM
    ripple_e2_Nm: float = CURRENT_HARMONIC_FRACTIONS_OF_RATED[1] * RATED_TORQUE_NM
    ripple_e6_Nm: float = CURRENT_HARMONIC_FRACTIONS_OF_RATED[2] * RATED_TORQUE_NM
    ripple_phase_rad: float = 0.0
    wander_rms_rad_s: float = 0.0
    wander_bandwidth_Hz: float = 30.0
    wander_seed: int = 0

    def __post_init__(self) -> None:
        _require(self.wander_rms_rad_s >= 0.0, "wander_rms_rad_s", ">= 0 rad/s", self.wander_rms_rad_s)
        _require(self.wander_bandwidth_Hz > 0.0, "wander_bandwidth_Hz", "> 0 Hz", self.wander_bandwidth_Hz)
        if isinstance(self.wander_seed, bool) or int(self.wander_seed) != self.wander_seed or self.wander_seed < 0:
            raise ValueError(f"wander_seed must be an integer >= 0, got {self.wander_seed}")
        _require(self.kp_Nm_s_per_rad >= 0.0, "kp_Nm_s_per_rad", ">= 0", self.kp_Nm_s_per_rad)
        _require(self.ki_Nm_per_rad >= 0.0, "ki_Nm_per_rad", ">= 0", self.ki_Nm_per_rad)
        _require(self.current_time_constant_s > 0.0, "current_time_constant_s", "> 0",
                 self.current_time_constant_s)
        _require(self.torque_limit_Nm > 0.0, "torque_limit_Nm", "> 0", self.torque_limit_Nm)
        _require(self.rated_torque_Nm > 0.0, "rated_torque_Nm", "> 0", self.rated_torque_Nm)
        for name in ("pole_pairs", "slots"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or not 1 <= int(v) <= 1000:
                raise ValueError(f"{name} must be an integer in [1, 1000], got {v}")
        for name in ("cogging_Nm", "ripple_e1_Nm", "ripple_e2_Nm", "ripple_e6_Nm"):
            v = getattr(self, name)
            _require(0.0 <= v <= self.torque_limit_Nm, name, f"in [0, torque_limit_Nm = {self.torque_limit_Nm}] N·m", v)
        _require(True, "ripple_phase_rad", "finite", self.ripple_phase_rad)

    def ripple_harmonics(self) -> tuple[tuple[int, float, float], ...]:
        """(mechanical order, amplitude N·m, phase rad) of every non-zero ripple term."""
        p, ph = int(self.pole_pairs), self.ripple_phase_rad
        terms = [(cogging_order(p, self.slots), self.cogging_Nm, ph)]
        terms += [(k * p, a, ph) for k, a in zip(CURRENT_HARMONICS,
                                                (self.ripple_e1_Nm, self.ripple_e2_Nm, self.ripple_e6_Nm))]
        return tuple((k, float(a), float(phase)) for k, a, phase in terms if a > 0.0)

    def ripple_Nm(self, motor_angle_rad: float) -> float:
        """Torque ripple at a motor shaft angle (N·m), `shaft_order_ripple` of `ripple_harmonics`."""
        return shaft_order_ripple(motor_angle_rad, self.ripple_harmonics())


def _require(ok: bool, name: str, rule: str, value: float) -> None:
    if not (ok and math.isfinite(value)):
        raise ValueError(f"{name} must be {rule}, got {value}")


class ServoMotor:
    """The servo's speed loop, stepped with the shaft speed held over each step.

    Example
    -------
    >>> m = ServoMotor(ServoMotorParameters())
    >>> m.initialise(tau_start_Nm=1.0)
    >>> tau = m.step(omega_ref_rad_s=62.83, omega_rad_s=62.83, h_s=1e-4)
    >>> round(m.tau_Nm, 6), round(tau - m.params.ripple_Nm(62.83e-4), 6)   # loop torque, + ripple
    (1.0, 1.0)
    """

    __slots__ = ("params", "integrator_Nm", "tau_Nm", "angle_rad", "_h", "_a", "_kp", "_ki", "_tc", "_lim",
                 "_harm", "_wander")

    def __init__(self, params: ServoMotorParameters | None = None) -> None:
        self.params = params if params is not None else ServoMotorParameters()
        p = self.params
        self._kp = p.kp_Nm_s_per_rad
        self._ki = p.ki_Nm_per_rad
        self._tc = p.current_time_constant_s
        self._lim = p.torque_limit_Nm
        self._harm = merge_orders(p.ripple_harmonics())
        self._wander = Wander(p.wander_rms_rad_s, p.wander_bandwidth_Hz, int(p.wander_seed))
        self._h = -1.0
        self._a = 0.0
        self.integrator_Nm = 0.0
        self.tau_Nm = 0.0
        self.angle_rad = 0.0

    def initialise(self, tau_start_Nm: float = 0.0) -> None:
        """Start in steady state delivering ``tau_start_Nm`` (N·m) with zero speed error.

        The integrator holds the torque (so a run started at speed under load needs no run-up).
        """
        if not math.isfinite(tau_start_Nm) or abs(tau_start_Nm) > self._lim:
            raise ValueError(
                f"tau_start_Nm must be within ±{self._lim} N·m (the torque limit), got {tau_start_Nm}"
            )
        self.integrator_Nm = float(tau_start_Nm)
        self.tau_Nm = float(tau_start_Nm)
        self.angle_rad = 0.0
        self._wander.set_time(0.0)

    def shaft_torque_Nm(self) -> float:
        """Torque on the shaft now (N·m): the loop's torque plus the ripple at the motor angle."""
        if not self._harm:
            return self.tau_Nm
        return self.tau_Nm + shaft_order_ripple(self.angle_rad, self._harm)

    def step(self, omega_ref_rad_s: float, omega_rad_s: float, h_s: float) -> float:
        """Advance by ``h_s`` (s) with speed error held; return the shaft torque at the end (N·m),
        ripple included (the loop's own torque is ``tau_Nm``). The motor angle advances by
        ``omega_rad_s * h_s`` (the measured speed held over the step). The speed wander, if any, adds
        to ``omega_ref_rad_s`` (its value at the step's start)."""
        if h_s != self._h:
            self._h = h_s
            self._a = math.exp(-h_s / self._tc)
        e = omega_ref_rad_s - omega_rad_s
        if self._wander.active:
            e += self._wander.next(h_s)
        kp_e = self._kp * e
        i0 = self.integrator_Nm
        i1 = i0 + self._ki * e * h_s
        lim = self._lim
        tc = self._tc
        a = self._a
        tau0 = self.tau_Nm
        u0 = kp_e + i0
        u1 = kp_e + i1
        if -lim <= u0 <= lim and -lim <= u1 <= lim:
            r = self._ki * e
            tau1 = u1 - r * tc + (tau0 - u0 + r * tc) * a
        else:
            # saturated (or crossing the limit) during this step: command on the limit, integrator
            # clamped so that the command sits exactly on the limit (conditional integration)
            u_sat = lim if u1 > lim else (-lim if u1 < -lim else u1)
            if u1 > lim:
                i1 = min(i1, max(i0, lim - kp_e))
            elif u1 < -lim:
                i1 = max(i1, min(i0, -lim - kp_e))
            tau1 = u_sat + (tau0 - u_sat) * a
        self.integrator_Nm = i1
        self.tau_Nm = tau1
        if not self._harm:
            return tau1
        self.angle_rad = math.fmod(self.angle_rad + omega_rad_s * h_s, 2.0 * math.pi)
        return tau1 + shaft_order_ripple(self.angle_rad, self._harm)

    def get_state(self) -> tuple[float, float, float, float]:
        """(integrator_Nm, tau_Nm, angle_rad, wander time s): the whole internal state."""
        return (self.integrator_Nm, self.tau_Nm, self.angle_rad, self._wander.time_s)

    def set_state(self, state) -> None:
        self.integrator_Nm, self.tau_Nm = float(state[0]), float(state[1])
        self.angle_rad = float(state[2]) if len(state) > 2 else 0.0
        self._wander.set_time(float(state[3]) if len(state) > 3 else 0.0)


def rpm_to_rad_s(speed_rpm: float) -> float:
    """Convert a speed in rpm to rad/s."""
    return speed_rpm * RPM_TO_RAD_S
