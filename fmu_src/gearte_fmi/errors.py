"""Exceptions a slave raises to have the plumbing report a precise message to the FMI host."""


class ParameterError(ValueError):
    """A parameter value is outside its allowed range.

    Raise it from :meth:`gearte_fmi.Fmi2Slave.setup`; the message the host receives is
    ``"parameter <name> must be <allowed>, got <value>"``.
    """

    def __init__(self, name: str, allowed: str, value: object, detail: str | None = None):
        self.name = name
        self.allowed = allowed
        self.value = value
        msg = f"parameter {name} must be {allowed}, got {value!r}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)
