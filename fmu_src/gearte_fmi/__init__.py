"""gearte_fmi: thin FMI plumbing shared by the gearte pythonfmu slaves (bundled in each FMU).

Contents (each module's docstring has the details):

- :class:`Fmi2Slave` (:mod:`gearte_fmi.slave`): the base class of every slave. Variables with unit /
  min / max / description, ``<UnitDefinitions>`` and ``<InitialUnknowns>`` so ``fmpy validate`` is clean,
  exceptions logged instead of fmi2Fatal, parameter checks at exitInitializationMode, non-finite input
  and divergence handling, FMU state get/set/serialize, fast getReal/setReal.
- :func:`load_bundled` (:mod:`gearte_fmi.loader`): import the FMU's own copy of a bundled package
  (``gearte_physics``) under a private module name, whatever the host or other FMUs imported.
- :mod:`gearte_fmi.units`: the SI unit table written to ``<UnitDefinitions>``.
- :mod:`gearte_fmi.variables`: pythonfmu ``Real``/``Integer`` with unit/min/max.
- :class:`ParameterError` (:mod:`gearte_fmi.errors`): "parameter <name> must be <allowed>, got <value>".

A new slave: ``fmu_src/<UniqueName>.py`` with ``from gearte_fmi import Fmi2Slave`` and
``class <UniqueName>(Fmi2Slave):`` (the literal text pythonfmu's loader searches for), plus one line in
``build_fmu.SLAVES``. See the example at the top of :mod:`gearte_fmi.slave`.

This package imports only pythonfmu and the standard library (so it loads in any FMU).
"""

from pythonfmu import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from .errors import ParameterError
from .loader import load_bundled
from .slave import Fmi2Slave, guarded

__all__ = ["Fmi2Slave", "guarded", "load_bundled", "ParameterError", "DefaultExperiment", "Fmi2Status"]
