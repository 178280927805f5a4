"""The base class of every gearte pythonfmu slave: FMI plumbing written once, models stay thin.

A slave script (``fmu_src/gearte_build/slaves/<Name>.py``, unique file name) looks like this::

    from gearte_fmi import Fmi2Slave, load_bundled       # this base class, named for pythonfmu
    from pythonfmu import DefaultExperiment

    class ServoMotor(Fmi2Slave):                          # keep exactly "class X(Fmi2Slave):"
        description = "Speed-controlled servo motor"
        default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-4)

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.physics = load_bundled("gearte_physics", self.resources, submodules=("motor",))
            self.add_input("omega", 0.0, unit="rad/s", description="measured shaft speed")
            self.add_parameter("speed_rpm", 600.0, min=0.0, max=3000.0, description="set speed, rpm")
            self.add_output("tau", unit="N.m", description="motor torque on the shaft")

        def setup(self):                 # exitInitializationMode; raise ValueError/ParameterError
            self.motor = self.physics.motor.Servo(self.speed_rpm)
            self.y[0] = self.motor.torque(self.omega)

        def step(self, t, h):            # doStep: one call into the model, then copy the outputs
            self.y[0] = self.motor.step(self.omega, h)

        def get_model_state(self):       # optional: what FMU state get/set must also save
            return self.motor.get_state()

        def set_model_state(self, s):
            self.motor.set_state(s)

Why the class is called ``Fmi2Slave``: pythonfmu's C loader finds the model class in the slave script
with the regular expression ``^class (\\w+)\\(\\s*Fmi2Slave\\s*\\)\\s*:``, so the script must say
``class X(Fmi2Slave):``; this class subclasses :class:`pythonfmu.Fmi2Slave` under the same name.

What the base class does, so slaves need not:

- **Variables** (:meth:`add_input`, :meth:`add_parameter`, :meth:`add_output`, :meth:`add_local_string`)
  with unit, display unit, min, max and description; ``<UnitDefinitions>`` for the units used and
  ``<ModelStructure><InitialUnknowns>`` for the outputs (``initial="calculated"``), so ``fmpy validate``
  reports no problems. Inputs and parameters are plain attributes (``self.tau_in``); outputs live in
  the list :attr:`y` in declaration order (write ``self.y[:] = values`` or ``self.y[i] = v``).
- **Fast value access**: ``getReal``/``setReal`` go through per-value-reference closures, no type
  dispatch per value.
- **Statuses** (with the gearte build of pythonfmu's export library, ``gearte_native``, which passes
  ``fmi2_status_protocol=1`` to the slave): every refused call returns **fmi2Error** with a log message
  naming the variable and the allowed range: bad parameters at exitInitializationMode, illegal call
  sequences, unknown value references, writes to outputs or to fixed parameters after initialisation,
  non-finite inputs, bad communication steps, divergence, FMU states that cannot be restored. Methods
  returning values raise :class:`~gearte_fmi.errors.FmiError`, which that library maps to its
  ``fmi2_status`` and logs; any other exception becomes fmi2Error, logged on one line (type, message,
  innermost frame). Never
  fmi2Fatal: the instance stays usable (reset, restore a state, fix the input). With stock pythonfmu
  (other platforms) return values are ignored and exceptions are fatal, so the slave falls back to
  logging the message and returning fmi2Discard from the next doStep (the pre-gearte_native scheme).
- **No exception reaches stock pythonfmu**: every callback is guarded (:func:`guarded`); with the
  gearte library the guard re-raises as FmiError after logging the exception on one line.
- **Parameter validation at exitInitializationMode**: every parameter is checked against its min/max
  (all violations reported at once, each as ``"parameter <name> must be <allowed>, got <value>"``),
  then :meth:`setup` runs; a ``ValueError`` (e.g. :class:`~gearte_fmi.errors.ParameterError`) from it is
  reported the same way; exitInitializationMode returns fmi2Error and every later doStep too.
- **Non-finite inputs** are refused in setReal (fmi2Error, the previous value is kept) and doStep
  returns fmi2Error until a finite value is set.
- **Divergence**: a ``FloatingPointError`` (e.g. ``gearte_physics.errors.DivergenceError``) from
  :meth:`step`, or non-finite outputs after it (``check_finite_outputs``), is logged with the time and
  the step returns fmi2Error; the instance then refuses to step until an FMU state is restored or it
  is reset (FMI 2.0 §2.1.3: after fmi2Error, restore a state or reset).
- **Fixed parameters** set after initialisation are refused with a message naming the parameter; a
  communication step that is not a finite number in (0, :attr:`max_communication_step_s`] is refused
  (fmi2Error, the state is kept).
- **FMU state get/set/serialize** (``canGetAndSetFMUstate``/``canSerializeFMUstate`` are declared in
  the model description): saves inputs, parameters, outputs, the lifecycle flags and whatever
  :meth:`get_model_state` returns (as plain numbers); every restored value is checked before any is
  taken (types, finite, parameter ranges, a consistent lifecycle, :meth:`check_model_state`, then
  the model's own ``set_model_state``); restoring into an instance whose model was built
  for other parameters (another instance, after fmi2Reset, before initialisation) rebuilds the model
  from the state's parameters first, then restores it; a state of another FMU, a corrupt one or one
  the model refuses is refused with fmi2Error and the instance is left as it was. Serialized as plain
  JSON (:mod:`gearte_fmi.state`), never pickle.
- **Host Python** (:mod:`gearte_fmi.host`): at instantiation, a Python older than 3.10 or one lacking
  :attr:`host_requirements` is refused with a message naming what is missing.
- **Host import path**: pythonfmu leaves ``<fmu>/resources`` first on ``sys.path``; the base class
  removes it once the slave is loaded, so the host's own later imports never pick up bundled copies.
- **fmi2Reset**: pythonfmu re-creates the Python object (``__init__`` runs again), so a reset instance
  starts from the start values; slaves must keep no mutable state at class or module level.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import sys
import traceback
from abc import abstractmethod
from functools import partial
from pathlib import Path
from typing import Any, Callable, Optional
from xml.etree.ElementTree import Element, SubElement

import pythonfmu
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability

from . import state as _state
from .errors import FmiError, ParameterError
from .host import check_host_python
from .units import unit_definitions_xml
from .variables import Boolean, Enumeration, Integer, Real, String

_KIND_TEXT = {Real: "a finite number", Integer: "an integer in [-2147483648, 2147483647]",
              Boolean: "true or false", String: "a text"}


def _a(word: str) -> str:
    """``word`` with its indefinite article: "a Real", "an Integer"."""
    return ("an " if word[:1] in "AEIOU" else "a ") + word


def _is_number(v) -> bool:
    """A JSON number (int or float; not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite_number(v) -> bool:
    """A JSON number that is a finite double (an int beyond the double range is not)."""
    try:
        return _is_number(v) and math.isfinite(v)
    except OverflowError:
        return False


__all__ = ["Fmi2Slave", "guarded", "Fmi2Status", "INSTANTIATED", "INITIALIZATION", "STEPPING", "TERMINATED",
           "OK", "DISCARD", "ERROR"]

#: lifecycle phases (:attr:`Fmi2Slave.phase`); TERMINATED also after a failed exitInitializationMode
INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED = "instantiated", "initialization", "stepping", "terminated"
TIME_REL_TOL = 1e-9
"""doStep's currentCommunicationPoint must be the communication point reached (the start time plus the
sum of the steps, in double precision) within TIME_REL_TOL |t| + TIME_ABS_TOL_S: a master's own t_k (its
sum of the same steps, or t0 + k h) differs from that sum by rounding only, at most k eps |t| after k
steps (1e-9 relative: 4.5e6 steps in the worst case, typically sqrt(k) eps |t|); a skipped or repeated
step is a whole step away (the native build: fmu.c, TIME_REL_TOL)."""
TIME_ABS_TOL_S = 1e-12
"""The absolute part of that tolerance (s): a start time of 0 s."""
TIME_BOUND_S = 1e9
"""The largest |start time| and communication time (s): beyond, a 1e-4 s step is no longer a sum of
doubles exact to 0.1 % (eps(1e9 s) = 1.2e-7 s); the wander's time base has the same bound."""

#: fmi2Status values returned to the gearte export library (plain ints: it reads them as such)
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


def one_line(exc: BaseException, limit: int = 300) -> str:
    """``"<ExceptionType>: <message>"`` on one line (newlines folded into " | ", cut to ``limit``
    characters): what a logger message quotes of an exception, never a multi-line traceback."""
    msg = " | ".join(part.strip() for part in str(exc).splitlines() if part.strip())
    text = f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _where(exc: BaseException) -> str:
    """`` (at <file>:<line> in <function>)`` of the innermost frame of ``exc``'s traceback ("" without one)."""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    f = tb[-1]
    return f" (at {os.path.basename(f.filename)}:{f.lineno} in {f.name})"


def _fallback_list(value):
    return lambda self, vrs, *rest: [value] * len(vrs)


def guarded(fallback: Any = None):
    """Decorate an FMI callback method so that an exception is logged, not raised.

    With the gearte export library (``self._protocol``) an :class:`FmiError` passes through (the
    library returns its status and logs its message) and any other exception is logged with its
    type, message and innermost frame on one line (:func:`one_line`) and re-raised as FmiError (fmi2Error).
    With stock pythonfmu, which turns any exception
    escaping a callback into fmi2Fatal and drops the Python instance (after which the next call can
    crash the host), that line is logged with status fmi2Error via
    :meth:`Fmi2Slave.report` and the method returns ``fallback(self, *args)`` if ``fallback`` is
    callable, else ``fallback``.
    """

    def decorate(method: Callable) -> Callable:
        @functools.wraps(method)
        def wrapper(self, *args):
            try:
                return method(self, *args)
            except FmiError as e:
                if self._protocol:
                    raise
                self.report(str(e), Fmi2Status.error)
                return fallback(self, *args) if callable(fallback) else fallback
            except Exception as e:
                self.report(f"{method.__name__} failed: {one_line(e)}{_where(e)}", Fmi2Status.error)
                if self._protocol:
                    raise FmiError(f"{method.__name__} failed (logged above)") from None
                return fallback(self, *args) if callable(fallback) else fallback

        return wrapper

    return decorate


class _Param:
    __slots__ = ("name", "kind", "var", "min", "max", "allowed", "unit", "tunable", "unset")

    def __init__(self, name, kind, var, min, max, allowed, unit, tunable, unset=None):
        self.name, self.kind, self.var = name, kind, var
        self.min, self.max, self.allowed, self.unit, self.tunable = min, max, allowed, unit, tunable
        self.unset = unset


def _num(x) -> str:
    """A bound as a message shows it: integers as integers (2147483647, not 2.14748e+09)."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    return f"{x:g}"


def _range_text(lo, hi, unit) -> str:
    u = f" {unit}" if unit and unit != "1" else ""
    if lo is not None and hi is not None:
        return f"in [{_num(lo)}, {_num(hi)}]{u}"
    if lo is not None:
        return f">= {_num(lo)}{u}"
    if hi is not None:
        return f"<= {_num(hi)}{u}"
    return "finite"


class Fmi2Slave(pythonfmu.Fmi2Slave):
    """Base of the gearte slaves (see the module docstring for a complete example).

    Subclasses implement :meth:`step` (required), :meth:`setup`, :meth:`get_model_state` and
    :meth:`set_model_state`, and declare their variables in ``__init__`` after ``super().__init__``.

    Class attributes a subclass may override:

    ``check_finite_outputs`` (True)
        after each step, a non-finite output is reported as divergence (costs ~0.1 µs).
    ``can_handle_state`` (True)
        declare and support FMU state get/set/serialize.
    ``max_repeated_messages`` (20)
        how many refusals of doStep are logged before they are suppressed.
    ``max_communication_step_s`` (10.0)
        largest communication step accepted by doStep (s); larger ones are refused with fmi2Error.
    ``host_requirements`` (numpy, scipy)
        packages the host's Python must have, checked at instantiation (:mod:`gearte_fmi.host`).
    """

    check_finite_outputs: bool = True
    can_handle_state: bool = True
    max_repeated_messages: int = 20
    max_communication_step_s: float = 10.0
    host_requirements: tuple = ("numpy>=1.24", "scipy>=1.10")
    #: set from the first instance: does the loading library honour statuses (classmethods need it)
    _class_protocol: bool = False

    def __init__(self, **kwargs):
        check_host_python(type(self).__name__, self.host_requirements)
        self._protocol = bool(kwargs.get("fmi2_status_protocol", 0))
        # libcosim <= 0.11 calls std::terminate on an error status during initialisation (an exception
        # escaping its worker thread): there a refusal before the first step is fmi2Warning with the
        # error message, and the first doStep returns fmi2Error (libcosim: a failed step)
        self._init_refusal = WARNING if "libcosim" in str(kwargs.get("host_quirks", "")) else ERROR
        type(self)._class_protocol = self._protocol
        super().__init__(**kwargs)
        self._y: list[float] = []
        self._time = 0.0   # the communication point reached: the start time plus the sum of the steps (s)
        self._rget: list[Optional[Callable[[], float]]] = []
        self._rset: list[Optional[Callable[[float], None]]] = []
        self._params: dict[str, _Param] = {}
        self._input_names: list[str] = []
        self._output_names: list[str] = []
        self._phase = INSTANTIATED
        self._bad_inputs: dict[str, float] = {}
        self._init_error: Optional[str] = None
        self._step_error: Optional[str] = None
        self._blocked = True
        self._n_refused = 0
        self._setup_values: Optional[dict] = None   # parameter values the current model was built with
        self._echo = os.environ.get("GEARTE_FMI_STDERR", "1") != "0"
        self._leave_host_sys_path()

    def _leave_host_sys_path(self) -> None:
        # pythonfmu puts <fmu>/resources first on sys.path to import the slave script and never takes
        # it away, so the HOST's next "import gearte_physics" (or any bundled name) would silently get
        # this FMU's copy, from a folder the host may delete. The script and its imports are loaded by
        # now, so drop the entry. Only for an extracted FMU (modelDescription.xml beside resources/):
        # pythonfmu's builder removes the path itself after instantiating the class.
        res = self.resources
        if not res or not (Path(res).parent / "modelDescription.xml").is_file():
            return
        here = Path(res).resolve()
        for entry in list(sys.path):
            try:
                if entry and Path(entry).resolve() == here:
                    sys.path.remove(entry)
            except (OSError, ValueError):
                pass

    # ------------------------------------------------------------------ model hooks
    def setup(self) -> None:
        """Build the model from the parameters (exitInitializationMode) and fill :attr:`y`.

        Raise ``ValueError`` / :class:`~gearte_fmi.errors.ParameterError` for a bad parameter.
        """

    @abstractmethod
    def step(self, current_time: float, step_size: float) -> None:
        """Advance the model by ``step_size`` with the current inputs and write :attr:`y`."""

    def get_model_state(self) -> Any:
        """Internal model state for FMU state get (deep-copied by the caller). Default: None."""
        return None

    def check_model_state(self, model: Any, phase: str) -> str:
        """Why the model part of a state to restore (plain JSON data) cannot be right for this slave in
        ``phase`` ("" if it may be): checked before anything is restored; :meth:`set_model_state`
        may still refuse it (raise ``ValueError``), then the instance is left as it was. Default: "".
        """
        return ""

    def model_identity(self) -> str:
        """What, beyond the variables, a state belongs to (e.g. the bundled physics' private module
        name, which hashes its files): part of :meth:`fmu_fingerprint`. Default: ""."""
        return ""

    def set_model_state(self, state: Any) -> None:
        """Restore what :meth:`get_model_state` returned (a private deep copy)."""

    # ------------------------------------------------------------------ declarations
    @property
    def y(self) -> list:
        """Output values in declaration order (mutate in place: ``self.y[:] = values``)."""
        return self._y

    @property
    def phase(self) -> str:
        """Lifecycle phase: INSTANTIATED, INITIALIZATION, STEPPING or TERMINATED (module constants)."""
        return self._phase

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self._output_names)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(self._input_names)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(self._params)

    def _claim(self, name: str) -> None:
        if name in self.__dict__ or hasattr(type(self), name):
            raise ValueError(f"variable name {name!r} clashes with an attribute of {type(self).__name__}")

    def _register(self, var, rget=None, rset=None) -> None:
        self.register_variable(var)
        while len(self._rget) < len(self.vars):
            self._rget.append(None)
            self._rset.append(None)
        self._rget[var.value_reference] = rget
        self._rset[var.value_reference] = rset

    def add_input(self, name: str, start: float, *, description: str, unit: Optional[str] = None,
                  min: Optional[float] = None, max: Optional[float] = None,
                  display_unit: Optional[str] = None) -> None:
        """Declare a continuous Real input, readable as ``self.<name>``.

        A non-finite value set by the host is refused (see the module docstring). ``min``/``max`` are
        written to the model description only (inputs are not clamped).
        """
        self._claim(name)
        self.__dict__[name] = float(start)
        getter = partial(self.__dict__.__getitem__, name)
        var = Real(name, start=float(start), causality=Fmi2Causality.input,
                   variability=Fmi2Variability.continuous, description=description, unit=unit or "1",
                   display_unit=display_unit, min=min, max=max, getter=getter,
                   setter=self._input_setter(name, unit))
        self._register(var, getter, var.setter)
        self._input_names.append(name)

    def _input_setter(self, name: str, unit: Optional[str]) -> Callable[[float], None]:
        d = self.__dict__
        bad = self._bad_inputs
        u = f" ({unit})" if unit else ""

        def set_input(x):
            if x - x == 0.0:  # finite
                d[name] = x
                if bad and name in bad:
                    del bad[name]
                    self._update_blocked()
                return True
            bad[name] = x
            self._blocked = True
            self.report(f"input {name} must be a finite number{u}, got {x!r}: value ignored, "
                        f"doStep returns an error until {name} is finite", Fmi2Status.error)
            return False

        return set_input

    def add_parameter(self, name: str, start, *, description: str, unit: Optional[str] = None,
                      min=None, max=None, allowed: Optional[str] = None,
                      display_unit: Optional[str] = None, tunable: bool = False,
                      items: Optional[tuple] = None, type_name: Optional[str] = None,
                      unset=None, unset_means: str = "from preset") -> None:
        """Declare a parameter, readable as ``self.<name>``; its type follows ``start``.

        ``unset``: a value outside [min, max] that means "not given" (``unset_means``, e.g. take it
        from the preset); the model description then declares min(unset, min) .. max, the check
        accepts ``unset`` or [min, max], and the message says ``"0 (= from preset) or in [a, b] u"``.

        ``start`` of type str -> String, bool -> Boolean, int -> Integer (Enumeration of declared type
        ``type_name`` if ``items`` = ((name, description), ...) numbered from 0), float -> Real. ``min``/``max``
        go to the model description and are enforced at exitInitializationMode; ``allowed`` overrides
        the range text in the error message (e.g. ``"0 (= from preset) or in (0, 0.1] m"``). Fixed
        parameters (``tunable=False``) can only be set before exitInitializationMode.
        """
        self._claim(name)
        declared_min = min
        if unset is not None:
            if min is None or max is None or min <= unset <= max:
                raise ValueError(f"{name}: unset={unset!r} must lie outside [min, max]")
            declared_min = unset if unset < min else min
            allowed = allowed or f"{_num(unset)} (= {unset_means}) or {_range_text(min, max, unit)}"
        variability = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        common = dict(causality=Fmi2Causality.parameter, variability=variability,
                      initial=Fmi2Initial.exact, description=description)
        if isinstance(start, str):
            kind, conv = String, str
            var = String(name, start=start, **common)
        elif isinstance(start, bool):
            kind, conv = Boolean, bool
            var = Boolean(name, start=start, **common)
        elif isinstance(start, int) and items:
            kind, conv = Integer, int
            min, max = 0, len(items) - 1
            allowed = allowed or " | ".join(f"{i} ({n})" for i, (n, _d) in enumerate(items))
            var = Enumeration(name, type_name or name, items, start=start, **common)
        elif isinstance(start, int):
            kind, conv = Integer, int
            var = Integer(name, start=start, min=declared_min, max=max, **common)
        else:
            kind, conv = Real, float
            start = float(start)
            var = Real(name, start=start, unit=unit or "1", display_unit=display_unit, min=declared_min,
                       max=max, **common)
        self.__dict__[name] = start
        getter = partial(self.__dict__.__getitem__, name)
        var.getter = getter
        var.setter = partial(self._set_parameter, name, conv)
        if kind is Real:
            self._register(var, getter, var.setter)
        else:
            self._register(var)
        self._params[name] = _Param(name, kind, var, min, max, allowed, unit, tunable, unset)

    def _set_parameter(self, name: str, conv: Callable, value) -> bool:
        p = self._params[name]
        if self._phase not in (INSTANTIATED, INITIALIZATION) and not p.tunable:
            self.report(f"parameter {name} is fixed: it can only be set before exitInitializationMode "
                        f"(got {value!r}, ignored)", Fmi2Status.error)
            return False
        self.__dict__[name] = conv(value)
        return True

    def add_output(self, name: str, *, description: str, unit: Optional[str] = None,
                   display_unit: Optional[str] = None, min=None, max=None) -> int:
        """Declare a continuous Real output (``initial="calculated"``); returns its index in :attr:`y`."""
        self._claim(name)
        index = len(self._y)
        self._y.append(0.0)
        getter = partial(self._y.__getitem__, index)
        var = Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.calculated, description=description, unit=unit or "1",
                   display_unit=display_unit, min=min, max=max, getter=getter)
        self._register(var, getter, None)
        self._output_names.append(name)
        return index

    def add_local_string(self, name: str, getter: Callable[[], str], *, description: str) -> None:
        """Declare a read-only String local variable (e.g. which bundled package the FMU runs)."""
        self._claim(name)
        var = String(name, causality=Fmi2Causality.local, variability=Fmi2Variability.fixed,
                     initial=Fmi2Initial.calculated, description=description, getter=getter)
        self._register(var)

    # ------------------------------------------------------------------ reporting
    def report(self, msg: str, status: Fmi2Status = Fmi2Status.error) -> None:
        """Log ``msg`` to the host (and, for errors, to stderr unless ``GEARTE_FMI_STDERR=0``)."""
        self.log(msg, status)
        if self._echo and status >= Fmi2Status.error:
            try:
                sys.stderr.write(f"{self.modelName} '{self.instance_name}' {status.name.upper()}: {msg}\n")
            except Exception:
                pass

    def _update_blocked(self) -> None:
        self._blocked = (self._phase != STEPPING or bool(self._bad_inputs)
                         or self._step_error is not None)

    def _block_reason(self) -> str:
        if self._init_error is not None:
            return f"initialisation failed: {self._init_error}"
        if self._phase == INSTANTIATED or self._phase == INITIALIZATION:
            return "exitInitializationMode has not been called"
        if self._phase == TERMINATED:
            return "the instance is terminated"
        if self._step_error is not None:
            return f"an earlier step failed ({self._step_error}); restore an FMU state or reset"
        bad = ", ".join(f"{k}={v!r}" for k, v in self._bad_inputs.items())
        return f"non-finite input ({bad}); inputs must be finite numbers"

    def _status(self, ok: bool):
        """What a lifecycle/setter callback returns: an fmi2Status int for the gearte library, else None."""
        if self._protocol:
            if ok:
                return OK
            return self._init_refusal if self._phase in (INSTANTIATED, INITIALIZATION) else ERROR
        return None

    def _step_failed(self):
        """What doStep returns when refused: fmi2Error for the gearte library, False (Discard) for stock."""
        return ERROR if self._protocol else False

    def _refuse(self, t: float):
        self._n_refused += 1
        if self._n_refused <= self.max_repeated_messages:
            more = "" if self._n_refused < self.max_repeated_messages else " (further refusals not logged)"
            self.report(f"doStep at t={t:.9g} s refused: {self._block_reason()}{more}", Fmi2Status.error)
        return self._step_failed()

    def _fail_step(self, t: float, what: str):
        self._step_error = f"at t={t:.9g} s: {what}"
        self._blocked = True
        self.report(f"doStep at t={t:.9g} s failed: {what}. The instance refuses further steps until "
                    f"an FMU state is restored or it is reset.", Fmi2Status.error)
        return self._step_failed()

    def _sequence_error(self, call: str, allowed: str):
        self.report(f"{call} called in phase {self._phase!r}: ignored (allowed {allowed}; FMI 2.0 "
                    f"calling sequence)", Fmi2Status.error)
        return self._status(False)

    # ------------------------------------------------------------------ lifecycle
    @guarded(lambda self, *a: self._status(False))
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        if self._phase != INSTANTIATED:
            return self._sequence_error("setupExperiment", "after fmi2Instantiate or fmi2Reset only")
        if not abs(start_time) <= TIME_BOUND_S:
            rule = "finite" if start_time - start_time != 0.0 else "within +-1e+09 s"
            self.report(f"startTime must be {rule}, got {start_time!r}", Fmi2Status.error)
            return self._status(False)
        self._time = float(start_time)
        return self._status(True)

    @guarded(lambda self, *a: self._status(False))
    def enter_initialization_mode(self):
        if self._phase != INSTANTIATED:
            return self._sequence_error("enterInitializationMode", "after fmi2Instantiate or fmi2Reset only")
        self._phase = INITIALIZATION
        return self._status(True)

    def parameter_in_range(self, name: str):
        """Parameter ``name`` pulled into its declared range, for an output shown before
        exitInitializationMode has checked the parameters: a Real that is not a finite number reads as
        its start value, a value beyond [min, max] as the nearer end (the native build's
        ``fmu_parameter_in_range``)."""
        p = self._params[name]
        v = self.__dict__[name]
        if p.kind is Real and not math.isfinite(v):
            v = p.var.start
        if p.min is not None and v < p.min:
            v = p.min
        if p.max is not None and v > p.max:
            v = p.max
        return v

    def check_parameters(self, values: Optional[dict] = None) -> list[str]:
        """Range problems of all parameters (empty if none): ``"parameter x must be ..., got ..."``.

        ``values``: parameter values by name to check instead of the instance's own.
        """
        problems = []
        d = self.__dict__ if values is None else values
        for p in self._params.values():
            v = d[p.name]
            if p.kind is Real and v - v != 0.0:
                problems.append(str(ParameterError(p.name, p.allowed or "a finite number", v)))
            elif p.unset is not None and v == p.unset:
                continue
            elif p.kind in (Real, Integer) and ((p.min is not None and not v >= p.min)
                                                or (p.max is not None and not v <= p.max)):
                problems.append(str(ParameterError(p.name, p.allowed or _range_text(p.min, p.max, p.unit), v)))
        return problems

    def exit_initialization_mode(self):
        if self._phase != INITIALIZATION:
            return self._sequence_error("exitInitializationMode", "after enterInitializationMode only")
        if self._initialise():
            return self._status(True)
        return self._init_refusal if self._protocol else None

    def _initialise(self) -> bool:
        """Check the parameters and run :meth:`setup`; True on success (phase STEPPING)."""
        try:
            problems = self.check_parameters()
            if problems:
                raise ValueError("; ".join(problems))
            self.setup()
        except ValueError as e:     # a ``remedy`` attribute (e.g. a bad environment variable) replaces
            self._fail_init(str(e), getattr(e, "remedy", None))   # "fix the parameter"
        except FloatingPointError as e:
            self._fail_init(f"the initial state is not finite: {e}")
        except Exception as e:
            self._fail_init(f"setup raised {one_line(e)}")
        else:
            self._phase = STEPPING
            self._init_error = None
            self._setup_values = {n: self.__dict__[n] for n in self._params}
            self._update_blocked()
            return True
        return False

    def _fail_init(self, msg: str, remedy: str | None = None) -> None:
        self._init_error = msg
        self._phase = TERMINATED
        self._blocked = True
        self._setup_values = None
        self.report(f"exitInitializationMode: {msg}. {self.modelName} will not step: every doStep "
                    f"returns an error; {remedy or 'fix the parameter and reset or re-instantiate'}.",
                    Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float):
        if self._blocked:
            return self._refuse(current_time)
        if not 0.0 < step_size <= self.max_communication_step_s:
            self.report(f"doStep at t={current_time:.9g} s refused: communicationStepSize must be in "
                        f"(0, {self.max_communication_step_s:g}] s, got {step_size!r} (state kept)",
                        Fmi2Status.error)
            return self._step_failed()
        if not abs(current_time - self._time) <= TIME_REL_TOL * abs(self._time) + TIME_ABS_TOL_S:
            self.report(f"fmi2DoStep from t = {current_time:.10g} s, the {self.modelName} is at t = "
                        f"{self._time:.10g} s", Fmi2Status.error)
            return self._step_failed()
        try:
            self.step(current_time, step_size)
        except FloatingPointError as e:
            return self._fail_step(current_time, f"the model diverged ({type(e).__name__}: {e})")
        except Exception as e:
            return self._fail_step(current_time, f"the model raised {one_line(e)}")
        if self.check_finite_outputs:
            s = sum(self._y)
            if s - s != 0.0:
                bad = [n for n, v in zip(self._output_names, self._y) if not math.isfinite(v)]
                return self._fail_step(current_time, f"the model diverged (non-finite outputs {bad})")
        self._time += step_size
        return OK if self._protocol else True

    @guarded(lambda self, *a: self._status(False))
    def terminate(self):
        self._phase = TERMINATED
        self._update_blocked()
        return self._status(True)

    # ------------------------------------------------------------------ values
    def _bad_reference(self, fmi_name: str, vr, what: str) -> str:
        var = self.vars.get(vr)
        is_ = (f"{var.name!r} is {_a(type(var).__name__)} {var.causality.name}" if var is not None
               else f"no variable of {self.modelName} has it (valid: 0..{len(self.vars) - 1})")
        return f"{fmi_name}: value reference {vr} is not {what} ({is_})"

    def _unknown(self, msg: str, bad_value):
        """An unserviceable read: FmiError (fmi2Error) with the gearte library, else log + bad_value."""
        if self._protocol:
            if self._echo:
                try:
                    sys.stderr.write(f"{self.modelName} '{self.instance_name}' ERROR: {msg}\n")
                except Exception:
                    pass
            raise FmiError(msg)
        self.report(msg, Fmi2Status.error)
        return bad_value

    @guarded(_fallback_list(math.nan))
    def get_real(self, vrs):
        g = self._rget
        try:
            return [g[vr]() for vr in vrs]
        except (IndexError, TypeError):
            out = []
            for vr in vrs:
                f = g[vr] if 0 <= vr < len(g) else None
                if f is None:
                    out.append(self._unknown(self._bad_reference("getReal", vr, "a Real variable"), math.nan))
                else:
                    out.append(f())
            return out

    @guarded(lambda self, *a: self._status(False))
    def set_real(self, vrs, values):
        s = self._rset
        ok = True
        for vr, x in zip(vrs, values):
            f = s[vr] if 0 <= vr < len(s) else None
            if f is None:
                ok = False
                self.report(self._bad_reference("setReal", vr, "a settable Real variable (input or "
                                                "parameter)") + ": ignored", Fmi2Status.error)
            elif f(x) is False:
                ok = False
        return self._status(ok)

    def _typed_get(self, vrs, cls, fmi_name, bad_value):
        out = []
        for vr in vrs:
            var = self.vars.get(vr)
            if not isinstance(var, cls):
                out.append(self._unknown(self._bad_reference(fmi_name, vr, f"{_a(cls.__name__)} variable"),
                                         bad_value))
            else:
                out.append(var.getter())
        return out

    def _typed_set(self, vrs, values, cls, fmi_name):
        ok = True
        for vr, x in zip(vrs, values):
            var = self.vars.get(vr)
            if not isinstance(var, cls) or var.setter is None:
                ok = False
                self.report(self._bad_reference(fmi_name, vr, f"a settable {cls.__name__} variable")
                            + ": ignored", Fmi2Status.error)
            elif var.setter(x) is False:
                ok = False
        return self._status(ok)

    @guarded(_fallback_list(0))
    def get_integer(self, vrs):
        return [int(v) for v in self._typed_get(vrs, Integer, "getInteger", 0)]

    @guarded(_fallback_list(False))
    def get_boolean(self, vrs):
        return [bool(v) for v in self._typed_get(vrs, Boolean, "getBoolean", False)]

    @guarded(_fallback_list(""))
    def get_string(self, vrs):
        return [str(v) for v in self._typed_get(vrs, String, "getString", "")]

    @guarded(lambda self, *a: self._status(False))
    def set_integer(self, vrs, values):
        return self._typed_set(vrs, values, Integer, "setInteger")

    @guarded(lambda self, *a: self._status(False))
    def set_boolean(self, vrs, values):
        return self._typed_set(vrs, values, Boolean, "setBoolean")

    @guarded(lambda self, *a: self._status(False))
    def set_string(self, vrs, values):
        return self._typed_set(vrs, values, String, "setString")

    # ------------------------------------------------------------------ FMU state
    def fmu_fingerprint(self) -> str:
        """Identifies the FMU a state belongs to: model name plus a hash of its variables."""
        fp = self.__dict__.get("_fingerprint")
        if fp is None:
            h = hashlib.sha1()
            for v in self.vars.values():
                h.update(f"{v.name}:{type(v).__name__}:{v.causality}\0".encode())
            h.update(self.model_identity().encode())
            fp = self.__dict__["_fingerprint"] = f"{self.modelName}:{h.hexdigest()[:16]}"
        return fp

    @guarded(lambda self: {})
    def _get_fmu_state(self) -> dict:
        names = list(self._params) + self._input_names
        return _state.plain({
            "format": "gearte_fmi_state",
            "version": 1,
            "fmu": self.fmu_fingerprint(),
            "values": {n: self.__dict__[n] for n in names},
            "y": list(self._y),
            "time": self._time,
            "phase": self._phase,
            "bad_inputs": dict(self._bad_inputs),
            "init_error": self._init_error,
            "step_error": self._step_error,
            "model": self.get_model_state(),
        })

    #: the keys of a state dict (:meth:`_get_fmu_state`)
    _STATE_KEYS = frozenset(("format", "version", "fmu", "values", "y", "time", "phase", "bad_inputs", "init_error",
                             "step_error", "model"))
    _MAX_TEXT = 100_000   # longest String value or error text a restored state may hold

    def _check_state(self, state) -> str:
        """Why ``state`` cannot be restored into this instance ("" if it can): every value checked
        (types, finite, parameter ranges in phase stepping, a consistent lifecycle) before anything
        is restored."""
        if not isinstance(state, dict) or state.get("format") != "gearte_fmi_state":
            why = state.get("error") if isinstance(state, dict) and state.get("error") else "not an FMU state"
            return f"{why} of {self.modelName}"
        if state.get("version") != 1:
            return f"FMU state version {state.get('version')!r} is not supported (1)"
        if set(state) != self._STATE_KEYS:
            missing, extra = sorted(self._STATE_KEYS - set(state)), sorted(set(state) - self._STATE_KEYS)
            return f"the state's keys are wrong (missing {missing}, unexpected {extra})"
        if state["fmu"] != self.fmu_fingerprint():
            return (f"the state belongs to FMU {state['fmu']!r}, this instance is "
                    f"{self.fmu_fingerprint()!r}")
        names = set(self._params) | set(self._input_names)
        values = state["values"]
        if not isinstance(values, dict) or set(values) != names:
            return "the state's variables do not match this FMU's"
        for name, v in values.items():
            why = self._value_problem(name, v)
            if why:
                return why
        if not (_is_number(state["time"]) and abs(state["time"]) <= TIME_BOUND_S):
            return f"the state's communication time must be within +-1e+09 s, got {state['time']!r:.200}"
        phase = state["phase"]
        if phase not in (INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED):
            return f"unknown phase {phase!r} in the state"
        y = state["y"]
        if not isinstance(y, list) or len(y) != len(self._y):
            return f"the state's outputs must be a list of {len(self._y)} numbers"
        for name, v in zip(self._output_names, y):
            if not _finite_number(v):
                return f"the state's output {name} must be a finite number, got {v!r:.200}"
        bad = state["bad_inputs"]
        if not isinstance(bad, dict) or not set(bad) <= set(self._input_names) or \
                not all(_is_number(v) for v in bad.values()):
            return "the state's refused inputs must map input names to numbers"
        for key in ("init_error", "step_error"):
            text = state[key]
            if text is not None and not (isinstance(text, str) and len(text) <= self._MAX_TEXT):
                return f"the state's {key} must be null or a text of at most {self._MAX_TEXT} characters"
        if state["init_error"] is not None and phase != TERMINATED:
            return f"a state with a failed initialisation must be in phase {TERMINATED!r}, not {phase!r}"
        if state["step_error"] is not None and phase not in (STEPPING, TERMINATED):
            return f"a state with a failed step must be in phase {STEPPING!r} or {TERMINATED!r}, not {phase!r}"
        if phase == STEPPING:
            problems = self.check_parameters({n: values[n] for n in self._params})
            if problems:
                return "; ".join(problems)
        return self.check_model_state(state["model"], phase)

    def _value_problem(self, name: str, v) -> str:
        """Why ``v`` cannot be the restored value of parameter or input ``name`` ("" if it can)."""
        p = self._params.get(name)
        kind = Real if p is None else p.kind   # inputs are Real
        what = "input" if p is None else "parameter"
        if kind is Real:
            ok = _finite_number(v)
        elif kind is Integer:
            ok = isinstance(v, int) and not isinstance(v, bool) and -2 ** 31 <= v < 2 ** 31
        elif kind is Boolean:
            ok = isinstance(v, bool)
        else:
            ok = isinstance(v, str) and len(v) <= self._MAX_TEXT
        if ok:
            return ""
        return f"the state's {what} {name} must be {_KIND_TEXT[kind]}, got {v!r:.200}"

    def _restore_type(self, name: str, value):
        p = self._params.get(name)
        kind = Real if p is None else p.kind   # inputs are Real
        return {Real: float, Integer: int, Boolean: bool, String: str}[kind](value)

    @guarded(lambda self, *a: self._status(False))
    def _set_fmu_state(self, state: dict):
        why = self._check_state(state)
        if why:
            self.report(f"setFMUstate refused: {why} (instance unchanged)", Fmi2Status.error)
            return self._status(False)
        d = self.__dict__
        backup = (dict(d), list(self._y), dict(self._bad_inputs))
        try:
            values = {n: self._restore_type(n, v) for n, v in state["values"].items()}
            params = {n: values[n] for n in self._params}
            model = state["model"]
            if state["phase"] == STEPPING and model is not None and params != self._setup_values:
                # the model here was built for other parameters (another instance, after fmi2Reset,
                # or not built yet): build it for the state's parameters first
                d.update(values)
                self._bad_inputs.clear()
                self.setup()
                self._setup_values = params
            d.update(values)
            self._y[:] = [float(x) for x in state["y"]]
            self._time = float(state["time"])
            self._phase = state["phase"]
            self._bad_inputs.clear()
            self._bad_inputs.update(state["bad_inputs"])
            self._init_error = state["init_error"]
            self._step_error = state["step_error"]
            self._n_refused = 0
            if state["phase"] != STEPPING:
                self._setup_values = None
            self.set_model_state(model)
            self._update_blocked()
        except Exception as e:
            d.clear()
            d.update(backup[0])
            self._y[:] = backup[1]
            self._bad_inputs.clear()
            self._bad_inputs.update(backup[2])
            self.report(f"setFMUstate refused: the model cannot take this state ({type(e).__name__}: {e}); "
                        f"instance unchanged", Fmi2Status.error)
            return self._status(False)
        return self._status(True)

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        return _state.to_bytes(state)

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> dict:
        # stock pythonfmu calls this on the class and makes any exception fatal: return a marker the
        # next setFMUstate refuses instead; the gearte library maps FmiError to fmi2Error right here
        try:
            return _state.from_bytes(data)
        except ValueError as e:
            msg = f"deSerializeFMUstate refused: {e}".replace("not a serialized gearte FMU state",
                                                                f"not a serialized state of this {cls.__name__}", 1)
            if cls._class_protocol:
                raise FmiError(msg) from None
            return {"format": "invalid", "error": msg}

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options: dict = dict()) -> Element:
        options = dict(model_options)
        if self.can_handle_state:
            options.setdefault("canGetAndSetFMUstate", True)
            options.setdefault("canSerializeFMUstate", True)
        root = super().to_xml(options)
        at = max(i for i, child in enumerate(root) if child.tag in ("ModelExchange", "CoSimulation")) + 1
        used = {v.unit for v in self.vars.values() if getattr(v, "unit", None)}
        if used:
            root.insert(at, unit_definitions_xml(used))
            at += 1
        enums = {}
        for v in self.vars.values():
            if isinstance(v, Enumeration):
                enums.setdefault(v.type_name, v)
        if enums:
            types = Element("TypeDefinitions")
            for v in enums.values():
                types.append(v.type_xml())
            root.insert(at, types)
        # ModelStructure: outputs are computed in doStep from the state, never directly from the
        # inputs at the same instant (no direct feedthrough): dependencies="" (FMI 2.0 §2.2.8). Their
        # initial values (InitialUnknowns, initial="calculated") depend on the inputs and parameters.
        index = {id(v): i + 1 for i, v in enumerate(self.vars.values())}
        knowns = " ".join(str(index[id(v)]) for v in self.vars.values()
                          if v.causality in (Fmi2Causality.input, Fmi2Causality.parameter))
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            for unknown in outputs:
                unknown.set("dependencies", "")
        initial_unknowns = [
            i for i, v in enumerate(self.vars.values())
            if v.causality == Fmi2Causality.output and v.initial in (None, Fmi2Initial.calculated,
                                                                      Fmi2Initial.approx)
        ]
        if initial_unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for i in initial_unknowns:
                SubElement(node, "Unknown", {"index": str(i + 1), "dependencies": knowns})
        return root
