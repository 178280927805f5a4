"""gearte_physics: the physics of a faulty spur-gear pair (numpy/scipy only, no FMI).

Geometry and presets, faults, potential-energy mesh stiffness, 6-DOF dynamics, and the rig's motor
and brake models. This package is bundled inside every gearte FMU.
"""

__version__ = "0.1.0"
