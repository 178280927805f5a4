"""The project's gear pairs, in one place: the paper's Table 2 simulation pair and its test rig.

Values are written here in the paper's units (mm, degrees) and converted to SI exactly once, in
:func:`_build`. Everything else in the project reads the SI fields of :class:`Preset`.

``table2`` (Wang et al. 2025, Table 2; originally Tian 2004 / Chaari):
    m 3.175 mm, Z 19/48, alpha0 20 deg, ha* 1, c* 0.25, width 16 mm, E 2.068e11 Pa, nu 0.3,
    "aperture" 17 / 43 mm read as the bore DIAMETER (r_int 8.5 / 21.5 mm; docs/physics.md §2),
    inertias 4.3659e-4 / 8.3602e-3 kg m^2, bearing stiffness 6.56e7 N/m and damping 1.8e5 N s/m
    (both gears, both directions). Masses are not given: derived from geometry (steel disc of pitch
    radius with the bore removed, density 7850 kg/m^3).

``rig`` (the paper's §5 test rig): m 1 mm, Z 50/150, widths 16/20 mm, alpha0 20 deg. ASSUMED (not in
the paper): ha* 1, c* 0.25 (standard), steel E 2.06e11 Pa, nu 0.3, density 7850 kg/m^3; bores 15 / 40 mm
diameter (typical shaft seats; they keep Sainsot's hf = Rr/r_int at 3.2 / 3.7, inside its fitted
range); inertias and masses from the same disc model as above; bearing stiffness and damping taken
equal to Table 2's (6.56e7 N/m, 1.8e5 N s/m) for lack of rig data.

Example
-------
>>> from gearte_physics.presets import get_preset
>>> p = get_preset("table2")
>>> p.pair.pinion.teeth, round(p.pair.contact_ratio, 4)
(19, 1.6456)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .geometry import GearGeometry, GearPair

__all__ = ["Preset", "get_preset", "PRESET_NAMES", "STEEL_DENSITY_KG_PER_M3"]

STEEL_DENSITY_KG_PER_M3 = 7850.0

# ---- the presets as the paper states them (paper units) ------------------------------------------
_PAPER = {
    "table2": dict(
        module_mm=3.175, teeth=(19, 48), pressure_angle_deg=20.0, addendum_coef=1.0,
        clearance_coef=0.25, width_mm=(16.0, 16.0), bore_diameter_mm=(17.0, 43.0),
        youngs_modulus_Pa=2.068e11, poisson_ratio=0.3, density_kg_per_m3=STEEL_DENSITY_KG_PER_M3,
        inertia_kgm2=(4.3659e-4, 8.3602e-3), mass_kg=None,
        bearing_stiffness_N_per_m=6.56e7, bearing_damping_Ns_per_m=1.8e5,
        description="Wang et al. 2025 Table 2 simulation pair (m 3.175 mm, Z 19/48)",
    ),
    "rig": dict(
        module_mm=1.0, teeth=(50, 150), pressure_angle_deg=20.0,
        addendum_coef=1.0,            # assumed: standard full-depth teeth
        clearance_coef=0.25,          # assumed: standard
        width_mm=(16.0, 20.0), bore_diameter_mm=(15.0, 40.0),   # bores assumed
        youngs_modulus_Pa=2.06e11,    # assumed: steel
        poisson_ratio=0.3,            # assumed: steel
        density_kg_per_m3=STEEL_DENSITY_KG_PER_M3,              # assumed: steel
        inertia_kgm2=None,            # assumed: from geometry (disc model)
        mass_kg=None,                 # assumed: from geometry (disc model)
        bearing_stiffness_N_per_m=6.56e7,   # assumed: Table 2's value
        bearing_damping_Ns_per_m=1.8e5,     # assumed: Table 2's value
        description="Wang et al. 2025 test rig (m 1 mm, Z 50/150, widths 16/20 mm)",
    ),
}

PRESET_NAMES: tuple[str, ...] = tuple(_PAPER)


@dataclass(frozen=True)
class Preset:
    """A gear pair with the inertial and support data the dynamics needs (all SI).

    Attributes
    ----------
    name : str
    pair : GearPair
        Geometry and material.
    inertia_pinion_kgm2, inertia_gear_kgm2 : float
        Polar mass moments of inertia (kg m^2).
    mass_pinion_kg, mass_gear_kg : float
        Masses (kg); derived from geometry and density when the source does not give them.
    bearing_stiffness_N_per_m, bearing_damping_Ns_per_m : float
        Radial bearing stiffness (N/m) and damping (N s/m), same in x and y for both gears.
    density_kg_per_m3 : float
    derived : tuple[str, ...]
        Names of the fields computed from geometry rather than given by the source.
    description : str
    """

    name: str
    pair: GearPair
    inertia_pinion_kgm2: float
    inertia_gear_kgm2: float
    mass_pinion_kg: float
    mass_gear_kg: float
    bearing_stiffness_N_per_m: float
    bearing_damping_Ns_per_m: float
    density_kg_per_m3: float
    derived: tuple[str, ...]
    description: str


def _build(name: str) -> Preset:
    d = _PAPER[name]
    mm = 1e-3
    a0 = math.radians(d["pressure_angle_deg"])
    gears = [
        GearGeometry(
            module_m=d["module_mm"] * mm, teeth=d["teeth"][i], pressure_angle_rad=a0,
            width_m=d["width_mm"][i] * mm, bore_radius_m=d["bore_diameter_mm"][i] * mm / 2.0,
            addendum_coef=d["addendum_coef"], clearance_coef=d["clearance_coef"],
        )
        for i in (0, 1)
    ]
    pair = GearPair(gears[0], gears[1], youngs_modulus_Pa=d["youngs_modulus_Pa"],
                    poisson_ratio=d["poisson_ratio"])
    rho = d["density_kg_per_m3"]
    derived = []
    if d["inertia_kgm2"] is None:
        inertia = tuple(g.disc_inertia_kgm2(rho) for g in gears)
        derived += ["inertia_pinion_kgm2", "inertia_gear_kgm2"]
    else:
        inertia = d["inertia_kgm2"]
    if d["mass_kg"] is None:
        mass = tuple(g.disc_mass_kg(rho) for g in gears)
        derived += ["mass_pinion_kg", "mass_gear_kg"]
    else:
        mass = d["mass_kg"]
    return Preset(
        name=name, pair=pair, inertia_pinion_kgm2=inertia[0], inertia_gear_kgm2=inertia[1],
        mass_pinion_kg=mass[0], mass_gear_kg=mass[1],
        bearing_stiffness_N_per_m=d["bearing_stiffness_N_per_m"],
        bearing_damping_Ns_per_m=d["bearing_damping_Ns_per_m"], density_kg_per_m3=rho,
        derived=tuple(derived), description=d["description"],
    )


_PRESETS: dict[str, Preset] = {}


def get_preset(name: str | Preset) -> Preset:
    """Return the named preset (``"table2"`` or ``"rig"``); a :class:`Preset` passes through."""
    if isinstance(name, Preset):
        return name
    if name not in _PAPER:
        raise ValueError(f"preset must be one of {', '.join(PRESET_NAMES)}, got {name!r}")
    if name not in _PRESETS:
        _PRESETS[name] = _build(name)
    return _PRESETS[name]


# ---- the rig's physical faults (paper §5, Figure 23), in paper units -------------------------------
# Read by gearte_physics.faults.rig_fault(); kept here so every preset fact lives in this file.
RIG_FAULTS_PAPER = {
    # "The crack length is 0.2 mm and the crack angle is 0 deg": read as a crack normal to the tooth
    # centre line (depth into the tooth = its length), i.e. inclination 90 deg from the centre line in
    # the convention of h_c1 = h_start - c1 sin(v). Starts at the root of the loaded flank.
    "crack": dict(length_mm=0.2, inclination_from_centre_line_deg=90.0),
    # "The second crack of the double crack is separated from the previous crack by one tooth."
    "double-crack": dict(length_mm=0.2, inclination_from_centre_line_deg=90.0, tooth_spacing=2),
    # "Broken tooth: one tooth is removed from the gear."
    "broken": dict(),
    # "The pitting lengths are 4 mm, 2 mm, and 4 mm, the width is 2 mm, and the depth is 1 mm. The
    # three pitting areas are concentrated close to the top of the tooth."  Read as three rectangular
    # pits side by side along the face (4 + 2 + 4 mm), each spanning 2 mm of tooth height measured
    # down from the tip circle (assumed), 1 mm deep into the loaded flank. Where 1 mm exceeds the local
    # tooth thickness near the tip, the pit goes right through (the section loses that face length).
    "pitting": dict(face_lengths_mm=(4.0, 2.0, 4.0), radial_extent_mm=2.0, depth_mm=1.0,
                    top_below_tip_mm=0.0),
}
