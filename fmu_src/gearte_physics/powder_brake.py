"""Magnetic powder brake of the test rig, loading the output shaft (no FMI here).

    T_b dT/dt = T_set - T                         excitation (coil + powder) lag, first order
    tau       = (T + T_r) tanh(omega / omega_s)   smooth sign: the torque always opposes rotation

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass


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
    """

    time_constant_s: float = 0.05
    omega_smooth_rad_s: float = 0.5
    torque_max_Nm: float = 50.0
    residual_torque_Nm: float = 0.0

    def __post_init__(self) -> None:
        for name, value in (("time_constant_s", self.time_constant_s),
                            ("omega_smooth_rad_s", self.omega_smooth_rad_s),
                            ("torque_max_Nm", self.torque_max_Nm)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if not (math.isfinite(self.residual_torque_Nm) and 0.0 <= self.residual_torque_Nm <= self.torque_max_Nm):
            raise ValueError(f"residual_torque_Nm must be in [0, {self.torque_max_Nm}] N·m, "
                             f"got {self.residual_torque_Nm}")


class PowderBrake:
    """The brake's torque lag and smooth sign.

    Example
    -------
    >>> b = PowderBrake(PowderBrakeParameters())
    >>> b.initialise(torque_start_Nm=10.0)
    >>> round(b.step(torque_set_Nm=10.0, omega_rad_s=20.9, h_s=1e-4), 6)
    10.0
    """

    __slots__ = ("params", "torque_Nm", "_h", "_a", "_inv_ws", "_tb", "_tmax", "_tres")

    def __init__(self, params: PowderBrakeParameters | None = None) -> None:
        self.params = params if params is not None else PowderBrakeParameters()
        p = self.params
        self._tb = p.time_constant_s
        self._inv_ws = 1.0 / p.omega_smooth_rad_s
        self._tmax = p.torque_max_Nm
        self._tres = p.residual_torque_Nm
        self._h = -1.0
        self._a = 0.0
        self.torque_Nm = 0.0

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

    def output(self, omega_rad_s: float) -> float:
        """Brake torque on the shaft for the present magnitude (N·m, positive opposes rotation)."""
        return (self.torque_Nm + self._tres) * math.tanh(omega_rad_s * self._inv_ws)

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
        return (t + self._tres) * math.tanh(omega_rad_s * self._inv_ws)

    def get_state(self) -> tuple[float]:
        """(torque_Nm,): the whole internal state."""
        return (self.torque_Nm,)

    def set_state(self, state: tuple[float]) -> None:
        self.torque_Nm = float(state[0])
