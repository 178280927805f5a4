"""ServoMotor.fmu: the rig's speed-controlled servo motor (a thin adapter over gearte_physics.servo_motor).

Inputs ``omega`` (measured shaft speed, rad/s) and ``omega_ref`` (speed setpoint, rad/s, used when
``use_omega_ref`` is true); parameter ``speed_rpm`` (setpoint in rpm, used otherwise); output ``tau``
(torque on the pinion shaft, N·m, connect to GearPair's ``tau_in``), the speed loop's torque plus
the drive's torque ripple (cogging and current-loop harmonics at orders of the motor angle;
parameters ``pole_pairs``, ``slots``, ``cogging_Nm``, ``ripple_e{1,2,6}_Nm``, ``ripple_phase_rad``; all
ripple amplitudes 0 = an ideal drive) and the speed wander added to the setpoint (``wander_rms_rad_s``,
``wander_bandwidth_Hz``, ``wander_seed``: a seeded band-limited random wander generated inside the
FMU, `gearte_physics.wander`; 0 = an exact setpoint). The model, its equations and its
assumed values are documented in ``gearte_physics/servo_motor.py``.

``tau_start_Nm`` starts the drive in steady state delivering that torque (for a run started at speed
under load: the load torque referred to the motor shaft). ``tau`` already holds it while the host
initialises, so a connected GearPair sees the right input torque before it computes its static
deflection.
"""

import math

from gearte_fmi import DEFAULT_EXPERIMENT, Fmi2Slave, ParameterError, load_bundled
from gearte_fmi import slave as _slave_module

MAX_SPEED_RPM = 6000.0
"""Highest speed setpoint (rpm)."""


class ServoMotor(Fmi2Slave):
    author = "gearte"
    description = "Servo motor in speed control: PI speed loop, first-order current loop, torque limit"
    default_experiment = DEFAULT_EXPERIMENT

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        physics = load_bundled("gearte_physics", self.resources, submodules=("servo_motor",))
        self._sm = physics.servo_motor
        d = self._sm.ServoMotorParameters()
        self.add_input("omega", 0.0, unit="rad/s", display_unit="rpm",
                       description="measured shaft speed (connect GearPair.omega_in)")
        self.add_input("omega_ref", 600.0 * self._sm.RPM_TO_RAD_S, unit="rad/s", display_unit="rpm",
                       description="speed setpoint, used when use_omega_ref is true")
        self.add_parameter("speed_rpm", 600.0, unit="rpm", min=0.0, max=MAX_SPEED_RPM,
                           description="speed setpoint in rpm, used when use_omega_ref is false")
        self.add_parameter("use_omega_ref", False,
                           description="true: setpoint from input omega_ref; false: from speed_rpm")
        self.add_parameter("tau_start_Nm", 0.0, unit="N.m", min=-d.torque_limit_Nm, max=d.torque_limit_Nm,
                           description="torque at the start (steady state, zero speed error)")
        self.add_parameter("kp_Nm_s_per_rad", d.kp_Nm_s_per_rad, unit="N.m.s/rad", min=0.0,
                           description="speed-loop proportional gain")
        self.add_parameter("ti_s", d.kp_Nm_s_per_rad / d.ki_Nm_per_rad, unit="s", min=1e-6,
                           max=100.0, description="speed-loop integral time Kp/Ki")
        self.add_parameter("tc_s", d.current_time_constant_s, unit="s", min=1e-6,
                           max=1.0, description="closed current-loop (torque) time constant")
        self.add_parameter("tau_max_Nm", d.torque_limit_Nm, unit="N.m", min=1e-6,
                           max=1e4, description="torque limit of the drive (peak torque)")
        self.add_parameter("pole_pairs", d.pole_pairs, min=1, max=1000,
                           description="pole pairs p (current-loop harmonics at mechanical orders p, 2p, 6p)")
        self.add_parameter("slots", d.slots, min=1, max=1000,
                           description="stator slots (cogging at order lcm(2p, slots))")
        self.add_parameter("cogging_Nm", d.cogging_Nm, unit="N.m", min=0.0,
                           description="cogging torque amplitude (0: none)")
        for k in (1, 2, 6):
            self.add_parameter(f"ripple_e{k}_Nm", getattr(d, f"ripple_e{k}_Nm"), unit="N.m", min=0.0,
                               description=f"current-loop torque harmonic at electrical order {k} (0: none)")
        self.add_parameter("ripple_phase_rad", d.ripple_phase_rad, unit="rad", min=-math.tau, max=math.tau,
                           description="phase of the torque ripple at motor angle 0 (a phase is one modulo "
                                       "2 pi: [-2 pi, 2 pi] holds every one)")
        self.add_parameter("wander_rms_rad_s", d.wander_rms_rad_s, unit="rad/s", min=0.0,
                           max=MAX_SPEED_RPM * self._sm.RPM_TO_RAD_S,
                           description="rms of the seeded random speed wander added to the setpoint (0: none; "
                                       "at most the setpoint's whole range, 6000 rpm)")
        self.add_parameter("wander_bandwidth_Hz", d.wander_bandwidth_Hz, unit="Hz", min=1e-6,
                           max=self._sm.MAX_BANDWIDTH_HZ,
                           description="highest frequency of the speed wander (at most the Nyquist "
                                       "frequency of the rig's 1e-4 s step)")
        self.add_parameter("wander_seed", d.wander_seed, min=0, max=2**31 - 1,
                           description="seed of the speed wander (the same seed: the same wander on any host)")
        self.add_output("tau", unit="N.m", description="motor torque on the shaft, ripple included "
                                                        "(connect GearPair.tau_in)")
        self.motor = None

    def setup(self):
        if abs(self.tau_start_Nm) > self.tau_max_Nm:
            raise ParameterError("tau_start_Nm", f"within ±tau_max_Nm = ±{self.tau_max_Nm:g} N.m",
                                 self.tau_start_Nm)
        for name in ("cogging_Nm", "ripple_e1_Nm", "ripple_e2_Nm", "ripple_e6_Nm"):   # (the native's order)
            if not getattr(self, name) <= self.tau_max_Nm:
                raise ParameterError(name, f"in [0, tau_max_Nm = {self.tau_max_Nm:g}] N.m", getattr(self, name))
        params = self._sm.ServoMotorParameters(
            kp_Nm_s_per_rad=self.kp_Nm_s_per_rad, ki_Nm_per_rad=self.kp_Nm_s_per_rad / self.ti_s,
            current_time_constant_s=self.tc_s, torque_limit_Nm=self.tau_max_Nm,
            pole_pairs=self.pole_pairs, slots=self.slots, cogging_Nm=self.cogging_Nm,
            ripple_e1_Nm=self.ripple_e1_Nm, ripple_e2_Nm=self.ripple_e2_Nm, ripple_e6_Nm=self.ripple_e6_Nm,
            ripple_phase_rad=self.ripple_phase_rad, wander_rms_rad_s=self.wander_rms_rad_s,
            wander_bandwidth_Hz=self.wander_bandwidth_Hz, wander_seed=int(self.wander_seed))
        self.motor = self._sm.ServoMotor(params)
        self.motor.initialise(self.tau_start_Nm)
        self._w_set = self.speed_rpm * self._sm.RPM_TO_RAD_S
        self.y[0] = self.motor.shaft_torque_Nm()

    def get_real(self, vrs):
        # before exitInitializationMode the output already shows the start torque
        if self._phase != _slave_module.STEPPING:
            self.y[0] = self.tau_start_Nm   # the ripple starts at motor angle 0 (zero at phase 0)
        return super().get_real(vrs)

    def step(self, current_time, step_size):
        w_ref = self.omega_ref if self.use_omega_ref else self._w_set
        self.y[0] = self.motor.step(w_ref, self.omega, step_size)

    def get_model_state(self):
        return None if self.motor is None else self.motor.get_state()

    def set_model_state(self, state):
        if state is not None and self.motor is not None:
            self.motor.set_state(state)
