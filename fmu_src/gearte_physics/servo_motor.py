"""Servo motor of the test rig: a speed loop driving the pinion shaft (no FMI here).

The drive is modelled the way a servo amplifier in speed mode behaves seen from the shaft:

    e       = omega_ref - omega                       speed error (rad/s)
    u       = Kp e + I,      dI/dt = Ki e             PI speed controller -> torque command (N·m)
    u_sat   = clip(u, -tau_max, tau_max)              torque (current) limit
    T_c dtau/dt = u_sat - tau                         closed current loop, first-order lag

``tau`` is the electromagnetic torque applied to the pinion shaft (N·m, positive drives the pinion in
its direction of rotation), which is the GearPair's ``tau_in``.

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

Assumed values (the seed paper names only "a 45 W G-132A servo motor"):
    The paper's rig is run at 600 rpm with 10 N·m on the output shaft. With the 150/50 gear pair that
    is 10 * 50/150 = 3.33 N·m at the pinion (plus mesh-friction losses), i.e. 210 W at 600 rpm,
    which a 45 W motor cannot deliver continuously (its rated torque is of the order of 0.1-0.2 N·m).
    We therefore assume a suitably rated servo of the ~1 kW class: rated torque 4.0 N·m (covers
    3.33 N·m plus losses), peak (limit) torque 12.0 N·m (3 x rated, typical of AC servo drives),
    closed torque-loop time constant T_c = 1 ms (current loop plus the drive's torque filter, a
    ~160 Hz corner: it keeps the speed loop from reacting to the mesh-frequency speed ripple, 500 Hz
    and up at 600 rpm, which a real drive's speed filter also suppresses).
    Speed-loop gains are chosen for the rig preset's rigid-body inertia seen at the pinion,
    J = Ip + Ig (Z1/Z2)^2 ~ 9.4e-4 kg·m² (steel gears 50/150 teeth, module 1 mm, widths 16/20 mm):
    Kp = 0.2 N·m/(rad/s) (speed-loop crossover ~ Kp/J ~ 210 rad/s, ~34 Hz, well below the
    torque loop and the ~4 kHz mesh mode), Ki = 10 N·m/rad (integral corner Ki/Kp = 50 rad/s,
    integral time 20 ms). Phase lag at crossover: torque loop ~12°, 1e-4 s sample-and-hold ~2°.
    A 50 % load step (10 -> 15 N·m at the output) costs < 4 % speed, recovered within ~0.3 s.
    The motor's rotor inertia is not modelled separately (the gear model's pinion inertia stands
    for the whole input shaft).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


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
        Rated continuous torque, N·m (informative; not enforced). Default 4.0.
    """

    kp_Nm_s_per_rad: float = 0.2
    ki_Nm_per_rad: float = 10.0
    current_time_constant_s: float = 1e-3
    torque_limit_Nm: float = 12.0
    rated_torque_Nm: float = 4.0

    def __post_init__(self) -> None:
        _require(self.kp_Nm_s_per_rad >= 0.0, "kp_Nm_s_per_rad", ">= 0", self.kp_Nm_s_per_rad)
        _require(self.ki_Nm_per_rad >= 0.0, "ki_Nm_per_rad", ">= 0", self.ki_Nm_per_rad)
        _require(self.current_time_constant_s > 0.0, "current_time_constant_s", "> 0",
                 self.current_time_constant_s)
        _require(self.torque_limit_Nm > 0.0, "torque_limit_Nm", "> 0", self.torque_limit_Nm)
        _require(self.rated_torque_Nm > 0.0, "rated_torque_Nm", "> 0", self.rated_torque_Nm)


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
    >>> round(tau, 6)
    1.0
    """

    __slots__ = ("params", "integrator_Nm", "tau_Nm", "_h", "_a", "_kp", "_ki", "_tc", "_lim")

    def __init__(self, params: ServoMotorParameters | None = None) -> None:
        self.params = params if params is not None else ServoMotorParameters()
        p = self.params
        self._kp = p.kp_Nm_s_per_rad
        self._ki = p.ki_Nm_per_rad
        self._tc = p.current_time_constant_s
        self._lim = p.torque_limit_Nm
        self._h = -1.0
        self._a = 0.0
        self.integrator_Nm = 0.0
        self.tau_Nm = 0.0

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

    def step(self, omega_ref_rad_s: float, omega_rad_s: float, h_s: float) -> float:
        """Advance by ``h_s`` (s) with speed error held; return the shaft torque at the end (N·m)."""
        if h_s != self._h:
            self._h = h_s
            self._a = math.exp(-h_s / self._tc)
        e = omega_ref_rad_s - omega_rad_s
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
        return tau1

    def get_state(self) -> tuple[float, float]:
        """(integrator_Nm, tau_Nm): the whole internal state."""
        return (self.integrator_Nm, self.tau_Nm)

    def set_state(self, state: tuple[float, float]) -> None:
        self.integrator_Nm, self.tau_Nm = float(state[0]), float(state[1])


def rpm_to_rad_s(speed_rpm: float) -> float:
    """Convert a speed in rpm to rad/s."""
    return speed_rpm * RPM_TO_RAD_S
