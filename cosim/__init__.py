"""cosim: the gearte co-simulation side (CLI, rig master, SSP, sensors, batches, dataset I/O).

Importing this package imports nothing heavy: submodules pull in fmpy/matplotlib only when used.
"""

from gearte_physics import __version__

__all__ = ["__version__"]
