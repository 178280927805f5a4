"""Exceptions shared across the physics package."""


class DivergenceError(FloatingPointError):
    """The integrated state became non-finite (the model diverged)."""


class StateError(ValueError):
    """A simulator state the model cannot take (a restored state, or one the step kernel refuses)."""


class EnvironmentSettingError(ValueError):
    """An environment variable the physics reads has a value it cannot take. ``remedy`` says what to
    do (an FMU's refusal quotes it instead of "fix the parameter")."""

    def __init__(self, variable: str, message: str):
        self.variable = variable
        self.remedy = (f"fix the environment variable {variable} of the host process (or unset it) and "
                       f"re-instantiate")
        super().__init__(message)


class StiffModesError(ValueError):
    """The system has real modes faster than 5/h (overdamped bearings or mesh) whose slow-manifold
    projection cannot be built, so the centre accelerations would be wrong: the model is refused.

    ``config`` and ``direction`` say where (contact configuration, rotation direction); ``values`` holds
    what makes the modes stiff, by :class:`~gearte_physics.mesh_params.GearPairParameters` field
    (``bearing_damping_pinion_Ns_per_m``, ``bearing_damping_gear_Ns_per_m``,
    ``bearing_stiffness_pinion_N_per_m``, ``bearing_stiffness_gear_N_per_m``, ``mass_pinion_kg``,
    ``mass_gear_kg``, ``zeta_mesh``) and ``h_s``, the step (s); ``rates_per_s`` the stiff modes' decay rates
    (1/s) and ``reason`` why they cannot be projected, for a caller that names its own parameters."""

    def __init__(self, message: str, *, config: int, direction: int, h_s: float, rates_per_s, values: dict,
                 reason: str):
        self.config = config
        self.direction = direction
        self.h_s = h_s
        self.rates_per_s = tuple(rates_per_s)
        self.values = dict(values)
        self.reason = reason
        super().__init__(message)
