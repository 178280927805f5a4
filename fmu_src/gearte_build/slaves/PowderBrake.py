"""PowderBrake.fmu: the rig's magnetic powder brake (a thin adapter over gearte_physics.powder_brake).

Input ``omega`` (output-shaft speed, rad/s); torque setpoint from parameter ``torque_Nm`` or, when
``use_torque_ref`` is true, from input ``torque_ref`` (N·m); output ``tau`` (N·m, positive opposes
positive rotation: connect to GearPair's ``tau_load``), with the brake's torque ripple at shaft orders
1 and 2 (``ripple_1x_frac``, ``ripple_2x_frac``, ``ripple_phase_rad``; 0 = an ideal brake) and its random
torque fluctuation (``fluctuation_rms_frac``, ``fluctuation_bandwidth_Hz``, ``fluctuation_seed``: a seeded
band-limited random wander generated inside the FMU, `gearte_physics.wander`; 0 = none). The model, its equations and its assumed
values are documented in ``gearte_physics/powder_brake.py``.

The brake starts in steady state at its setpoint (a run started at speed under load needs no
run-up), and ``tau`` already holds ``T tanh(omega/omega_s)`` while the host initialises: for the
parameters as set, pulled into their declared ranges (a NaN or infinite one read as its start value;
exitInitializationMode refuses them), so it is always a defined number.
"""

import math

from gearte_fmi import DEFAULT_EXPERIMENT, Fmi2Slave, load_bundled

from gearte_fmi import slave as _slave_module


class PowderBrake(Fmi2Slave):
    author = "gearte"
    description = "Magnetic powder brake: torque setpoint, first-order lag, smooth sign opposing rotation"
    default_experiment = DEFAULT_EXPERIMENT

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        physics = load_bundled("gearte_physics", self.resources, submodules=("powder_brake",))
        self._pb = physics.powder_brake
        d = self._pb.PowderBrakeParameters()
        self.add_input("omega", 0.0, unit="rad/s", display_unit="rpm",
                       description="output-shaft speed (connect GearPair.omega_out)")
        self.add_input("torque_ref", 0.0, unit="N.m",
                       description="brake torque setpoint, used when use_torque_ref is true")
        self.add_parameter("torque_Nm", 0.0, unit="N.m", min=0.0, max=d.torque_max_Nm,
                           description="brake torque setpoint, used when use_torque_ref is false")
        self.add_parameter("use_torque_ref", False,
                           description="true: setpoint from input torque_ref; false: from torque_Nm")
        self.add_parameter("time_constant_s", d.time_constant_s, unit="s", min=1e-6,
                           max=100.0, description="first-order lag of the brake torque behind its setpoint")
        self.add_parameter("omega_smooth_rad_s", d.omega_smooth_rad_s, unit="rad/s", min=1e-6,
                           description="speed scale of the smooth sign tanh(omega/omega_s)")
        self.add_parameter("residual_torque_Nm", d.residual_torque_Nm, unit="N.m", min=0.0,
                           max=d.torque_max_Nm,
                           description="drag at zero excitation (powder remanence, seals, output "
                                       "bearings), added to the setpoint")
        self.add_parameter("ripple_1x_frac", d.ripple_1x_frac, min=0.0, max=0.5,
                           description="torque ripple at brake shaft order 1, fraction of the torque (0: none)")
        self.add_parameter("ripple_2x_frac", d.ripple_2x_frac, min=0.0, max=0.5,
                           description="torque ripple at brake shaft order 2, fraction of the torque (0: none)")
        self.add_parameter("ripple_phase_rad", d.ripple_phase_rad, unit="rad", min=-math.tau, max=math.tau,
                           description="phase of the torque ripple at brake angle 0 (a phase is one modulo "
                                       "2 pi: [-2 pi, 2 pi] holds every one)")
        self.add_parameter("fluctuation_rms_frac", d.fluctuation_rms_frac, min=0.0, max=0.2,
                           description="rms of the seeded random torque fluctuation, fraction of the torque (0: none)")
        self.add_parameter("fluctuation_bandwidth_Hz", d.fluctuation_bandwidth_Hz, unit="Hz", min=1e-6,
                           max=self._pb.MAX_BANDWIDTH_HZ,
                           description="highest frequency of the torque fluctuation (at most the Nyquist "
                                       "frequency of the rig's 1e-4 s step)")
        self.add_parameter("fluctuation_seed", d.fluctuation_seed, min=0, max=2**31 - 1,
                           description="seed of the torque fluctuation (the same seed: the same fluctuation on any host)")
        self.add_output("tau", unit="N.m",
                        description="brake torque, positive opposes rotation (connect GearPair.tau_load)")
        self.brake = None

    #: the brake model's parameters (PowderBrakeParameters' fields), each an FMU parameter of that name
    MODEL_PARAMETERS = ("time_constant_s", "omega_smooth_rad_s", "residual_torque_Nm", "ripple_1x_frac",
                        "ripple_2x_frac", "ripple_phase_rad", "fluctuation_rms_frac", "fluctuation_bandwidth_Hz",
                        "fluctuation_seed")

    def _start_torque(self, clamp=False):
        t = self.torque_ref if self.use_torque_ref else (
            self.parameter_in_range("torque_Nm") if clamp else self.torque_Nm)
        return min(max(t, 0.0), self._pb.PowderBrakeParameters().torque_max_Nm)

    def _model(self, clamp=False):
        """The brake model for the present parameters, at the start torque. ``clamp`` pulls them into
        their declared ranges first (`parameter_in_range`: a NaN or infinite value reads as the start
        value), to show a defined ``tau`` before exitInitializationMode has checked them."""
        pb = self._pb
        value = self.parameter_in_range if clamp else self.__dict__.__getitem__
        p = {name: value(name) for name in self.MODEL_PARAMETERS}
        p["fluctuation_seed"] = int(p["fluctuation_seed"])
        brake = pb.PowderBrake(pb.PowderBrakeParameters(**p))
        brake.initialise(self._start_torque(clamp))
        return brake

    def setup(self):
        self.brake = self._model()
        self.y[0] = self.brake.output(self.omega)

    def get_real(self, vrs):
        # before exitInitializationMode the output already shows the start torque
        if self._phase != _slave_module.STEPPING:
            self.y[0] = self._model(clamp=True).output(self.omega)
        return super().get_real(vrs)

    def step(self, current_time, step_size):
        t_set = self.torque_ref if self.use_torque_ref else self.torque_Nm
        self.y[0] = self.brake.step(t_set, self.omega, step_size)

    def get_model_state(self):
        return None if self.brake is None else self.brake.get_state()

    def set_model_state(self, state):
        if state is not None and self.brake is not None:
            self.brake.set_state(state)
