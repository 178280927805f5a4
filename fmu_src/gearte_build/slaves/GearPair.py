"""GearPair: the 6-DOF spur-gear pair of ``gearte_physics.dynamics`` as an FMI 2.0 co-simulation slave.

A thin adapter: the variables below, the parameter -> preset mapping in :meth:`GearPair.setup`, and a
``step`` that is one call into ``GearPairSimulator`` plus one copy of its outputs. All FMI plumbing
(units, validation, error reporting, FMU state) is in ``gearte_fmi``; all physics in the FMU's own
bundled copy of ``gearte_physics`` (loaded by ``gearte_fmi.load_bundled``).

Communication steps: ``doStep(h)`` advances in nominal 1e-4 s sub-steps with the inputs held (a step
that is not a multiple of 1e-4 s ends with one shorter sub-step), so any h in (0, 10] s gives the
trajectory of 1e-4 s steps at the communication points; larger steps are refused with fmi2Error.

Choosing a fault or preset without Strings (tools that cannot set String parameters): the Enumeration
parameters ``preset_id`` and ``fault_class`` with ``fault_severity`` (%) and ``fault_tooth``, whose
meaning is the one table ``gearte_physics.faults.FAULT_CLASS_FORMS``. ``fault_class`` = 0
(``by_string``, the default) takes the fault from the String ``fault``; any other class builds the
fault text of the same grammar with ``gearte_physics.faults.fault_from_class`` (the String ``fault``
must then stay ``healthy``): ``fault_severity`` 0 is the bare word, the preset's physical fault
(preset rig: all five rig faults), so every String fault has an Integer form with the same result.
``preset_id`` = 0 takes the String ``preset``; 1, 2, ... name the presets in ``PRESET_NAMES`` order.

The default inputs (10 N.m on the pinion, the balancing load on the gear) and start speed (600 rpm)
make the default experiment show the loaded mesh: TE is non-zero from the first sample.

Parameter convention: ``preset`` (``table2`` | ``rig``) gives every geometry / material / bearing /
inertia value. Each numeric parameter starts at 0, which means "take it from the preset"; any other
value overrides the preset (its description lists both presets' values). Masses and inertias that the
preset derives from geometry (table2: masses; rig: masses and inertias) are derived again from the
effective geometry and density, so overriding a width or a bore changes them consistently.
"""

from dataclasses import replace

from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability

from gearte_fmi import DEFAULT_EXPERIMENT, Fmi2Slave, ParameterError, load_bundled
from gearte_fmi.slave import STEPPING
from gearte_fmi.variables import Integer

# name, unit, description (the contract of docs/architecture.md: exact names and SI units)
INPUTS = (
    ("tau_in", "N.m", "driving torque on the pinion (input) shaft"),
    ("tau_load", "N.m", "resisting torque on the gear (output) shaft, positive opposes rotation"),
)
OUTPUTS = (
    ("omega_in", "rad/s", "input shaft-end angular speed (where the encoder sits; = pinion body with a "
                          "rigid drive line)"),
    ("omega_out", "rad/s", "output shaft-end angular speed (= gear body with a rigid drive line)"),
    ("theta_in", "rad", "input shaft-end rotation angle (= pinion body with a rigid drive line)"),
    ("theta_out", "rad", "output shaft-end rotation angle (= gear body with a rigid drive line)"),
    ("TE", "m", "static transmission error of the gear bodies along the line of action, "
                "Rb1*theta_p - Rb2*theta_g (positive = teeth compressed)"),
    ("DTE", "m", "dynamic transmission error along the line of action, TE + y_p - y_g"),
    ("TE_angle", "rad", "angular transmission error of the gear bodies at the output, TE/Rb2 = "
                        "theta_p*Z1/Z2 - theta_g"),
    ("x_p", "m", "pinion centre displacement normal to the line of action"),
    ("y_p", "m", "pinion centre displacement along the line of action"),
    ("x_g", "m", "gear centre displacement normal to the line of action"),
    ("y_g", "m", "gear centre displacement along the line of action"),
    ("ax_p", "m/s2", "pinion centre acceleration normal to the line of action"),
    ("ay_p", "m/s2", "pinion centre acceleration along the line of action"),
    ("ax_g", "m/s2", "gear centre acceleration normal to the line of action"),
    ("ay_g", "m/s2", "gear centre acceleration along the line of action"),
    ("k_mesh", "N/m", "stiffness of the loaded tooth pairs at the current pinion angle (0 in flight)"),
    ("F_mesh", "N", "mesh force along the line of action: > 0 drive flank, < 0 back flank, 0 in flight"),
    ("theta_p", "rad", "pinion body rotation angle"),
    ("theta_g", "rad", "gear body rotation angle"),
    ("omega_p", "rad/s", "pinion body angular speed"),
    ("omega_g", "rad/s", "gear body angular speed"),
    ("F_bx_p", "N", "pinion bearing force on the housing, normal to the line of action"),
    ("F_by_p", "N", "pinion bearing force on the housing, along the line of action"),
    ("F_bx_g", "N", "gear bearing force on the housing, normal to the line of action"),
    ("F_by_g", "N", "gear bearing force on the housing, along the line of action"),
    ("a_housing", "m/s2", "housing acceleration at the sensor after the accelerometer and the DAQ's "
                          "anti-aliasing filter (gearte_physics.housing), what the DAQ samples; 0 unless "
                          "housing > 0"),
)
OUTPUT_NAMES = tuple(o[0] for o in OUTPUTS)            # the Real outputs
CONTACT = ("contact", "tooth contact: 1 drive flank, 0 separated (free flight in the backlash), "
                      "-1 back flank")                  # the Integer output
STEP_S = DEFAULT_EXPERIMENT.step_size  # the simulator's nominal step: doStep sub-steps with it
#: a communication step within this of n nominal steps is n nominal steps (hosts pass differences of
#: time points: fmpy 1.0000000000000026e-4, libcosim 1e5 ns * 1e-9)
_STEP_TOL_S = 1e-12
TAU_IN_START_NM = 10.0  # default input: 10 N.m on the pinion (the load balances it on the gear)

#: fault_class item 0 (take the String parameter ``fault``); items 1.. are gearte_physics.faults.FAULT_CLASS_FORMS
FAULT_BY_STRING = ("by_string", "the fault is the String parameter fault")

# numeric parameters that default to the preset (0 = from preset): the physical range [lo, hi] of
# each (the model description's min/max and the check at exitInitializationMode: one place). Each
# end is usable with both presets' other values; combinations are checked by the geometry (teeth
# without undercut, a bore below the root circle, a shaft inertia with a flexible shaft), by name.
# name, unit, lo, hi, what, where in the Preset
PRESET_PARAMETERS = (
    ("module", "m", 1.5e-3, 0.05, "module of both gears (0.2 mm instrument gears .. 50 mm mill drives)",
     lambda p: p.pair.pinion.module_m),
    ("z_p", None, 18, 200, "number of pinion teeth", lambda p: p.pair.pinion.teeth),
    ("z_g", None, 43, 1000, "number of gear teeth", lambda p: p.pair.gear.teeth),
    ("pressure_angle", "rad", 0.34, 0.4363, "standard pressure angle (19.5 .. 25 deg)",
     lambda p: p.pair.pinion.pressure_angle_rad),
    ("addendum_coef", None, 0.8, 1.1, "addendum coefficient ha* (stub .. high-addendum teeth)",
     lambda p: p.pair.pinion.addendum_coef),
    ("clearance_coef", None, 0.1, 0.5, "tip clearance coefficient c*", lambda p: p.pair.pinion.clearance_coef),
    ("width_p", "m", 1e-4, 1.0, "pinion face width", lambda p: p.pair.pinion.width_m),
    ("width_g", "m", 1e-4, 1.0, "gear face width", lambda p: p.pair.gear.width_m),
    ("bore_radius_p", "m", 3e-3, 0.4, "pinion bore radius (below the root circle)",
     lambda p: p.pair.pinion.bore_radius_m),
    ("bore_radius_g", "m", 3e-3, 0.4, "gear bore radius (below the root circle)", lambda p: p.pair.gear.bore_radius_m),
    ("E", "Pa", 1e9, 1e12, "Young's modulus of both gears (polymers 1e9 .. carbides 1e12)",
     lambda p: p.pair.youngs_modulus_Pa),
    ("nu", None, 0.1, 0.49, "Poisson's ratio of both gears", lambda p: p.pair.poisson_ratio),
    ("density", "kg/m3", 500.0, 25000.0, "material density (for derived masses/inertias)",
     lambda p: p.density_kg_per_m3),
    ("I_p", "kg.m2", 1e-7, 100.0, "pinion polar moment of inertia", lambda p: p.inertia_pinion_kgm2),
    ("I_g", "kg.m2", 1e-7, 100.0, "gear polar moment of inertia", lambda p: p.inertia_gear_kgm2),
    ("m_p", "kg", 1e-3, 1e4, "pinion mass", lambda p: p.mass_pinion_kg),
    ("m_g", "kg", 1e-3, 1e4, "gear mass", lambda p: p.mass_gear_kg),
    ("k_bearing", "N/m", 1e5, 1e11, "radial bearing stiffness (x and y, both gears)",
     lambda p: p.bearing_stiffness_N_per_m),
    ("c_bearing", "N.s/m", 1.0, 1e7, "radial bearing damping (x and y, both gears)",
     lambda p: p.bearing_damping_Ns_per_m),
    ("J_shaft_in", "kg.m2", 1e-7, 10.0, "input shaft-end inertia (used with a flexible input side)",
     lambda p: p.inertia_shaft_in_kgm2),
    ("J_shaft_out", "kg.m2", 1e-7, 10.0, "output shaft-end inertia (used with a flexible output side)",
     lambda p: p.inertia_shaft_out_kgm2),
)
# Real parameters whose 0 is a physical value (rigid, no backlash): -1 = from preset
# name, unit, lo, hi, what, where in the Preset
SIGNED_PRESET_PARAMETERS = (
    ("backlash", "m", 0.0, 2e-3, "normal backlash along the line of action", lambda p: p.backlash_m),
    ("k_shaft_in", "N.m/rad", 0.0, 1e8, "torsional stiffness between the pinion body and the input shaft end "
                                        "(couplings and shaft); 0 = rigid", lambda p: p.k_shaft_in_Nm_per_rad),
    ("k_shaft_out", "N.m/rad", 0.0, 1e8, "torsional stiffness between the gear body and the output shaft end; "
                                         "0 = rigid", lambda p: p.k_shaft_out_Nm_per_rad),
)


class _FieldPath:
    """Records the attributes a PRESET_PARAMETERS getter reads: ``getter(_FieldPath()).path``."""

    def __init__(self, path=()):
        self.path = path

    def __getattr__(self, name):
        return _FieldPath(self.path + (name,))


#: the Preset field each numeric parameter sets -> that parameter, from the getters of the tables above:
#: ("pair", "pinion", "bore_radius_m") -> "bore_radius_p", ("inertia_shaft_in_kgm2",) -> "J_shaft_in". The
#: geometry shared by both gears (module, pressure_angle, addendum_coef, clearance_coef) is read through
#: the pinion. The native build's copy is generated from it (gearte_native.codegen).
PRESET_FIELD_PARAMETERS = {row[-1](_FieldPath()).path: row[0]
                           for row in PRESET_PARAMETERS + SIGNED_PRESET_PARAMETERS}


def parameter_message(text: str, where: tuple = ()) -> str:
    """The physics' ``"<field> must be ..."`` about a field of the Preset part ``where`` (``()`` the
    Preset and the GearPairParameters made from it, ``("pair",)``, ``("pair", "pinion")``,
    ``("pair", "gear")``) as ``"parameter <name> must be ..."``, ``name`` the FMU parameter that sets the
    field (a gear's shared geometry: the pinion's); any other text as it is."""
    field, sep, rest = text.partition(" must be ")
    if not sep or " " in field:
        return text
    name = PRESET_FIELD_PARAMETERS.get(where + (field,))
    if name is None and where == ("pair", "gear"):
        name = PRESET_FIELD_PARAMETERS.get(("pair", "pinion", field))
    return text if name is None else f"parameter {name} must be {rest}"


def stiff_modes_message(e) -> str:
    """The physics' refusal of real modes faster than 5/h that cannot be projected
    (``gearte_physics.errors.StiffModesError``) in the FMU's parameters: c_bearing and k_bearing (both
    gears), m_p, m_g, zeta_mesh, and the FMU's nominal step STEP_S (not a parameter), with the way out."""
    v, h = e.values, e.h_s
    rot = "forward rotation" if e.direction > 0 else "reverse rotation"
    span = f" ({min(e.rates_per_s):.3g} .. {max(e.rates_per_s):.3g} 1/s)" if e.rates_per_s else ""
    c_max = 5.0 / h * min(v["mass_pinion_kg"], v["mass_gear_kg"])
    return (f"parameters c_bearing = {v['bearing_damping_pinion_Ns_per_m']:.6g} N.s/m, k_bearing = "
            f"{v['bearing_stiffness_pinion_N_per_m']:.6g} N/m, m_p = {v['mass_pinion_kg']:.6g} kg, m_g = "
            f"{v['mass_gear_kg']:.6g} kg, zeta_mesh = {v['zeta_mesh']:.6g} give stiff modes that cannot be projected: "
            f"in contact configuration {e.config} ({rot}) real modes faster than 5/h = {5.0 / h:.3g} 1/s{span} (h = "
            f"{h:g} s, the nominal step) are not separable ({e.reason}), so the centre accelerations would be wrong; "
            f"allowed: every real rate below 5/h: the bearings' fast rate ~c_bearing/m (c_bearing < {c_max:.3g} "
            f"N.s/m at these masses, or larger m_p and m_g), their slow rate ~k_bearing/c_bearing, the mesh's by "
            f"less zeta_mesh")


#: |omega_in_start| (rad/s): 5000 rad/s = 47,700 rpm, inside the simulator's range (1e4 rad/s)
OMEGA_START_MAX_RAD_S = 5000.0


# Process-wide cache of built models. Building a model (stiffness, specimen errors, corner tables)
# takes tens of ms, so instances with the same parameters in one process (fmi2Reset, rollback, batches
# of runs, repeated rig runs) share one GearPairParameters object; each instance still has its own
# simulator state. The transition tables live in the physics' own byte-bounded cache
# (exact_step.TABLE_CACHE, keyed by content, shared across models). Keyed by the private physics module
# too, so FMUs carrying different physics never share.
_MODELS: dict = {}
_MODELS_MAX = 4


def _shared_model(dyn, key, make_params):
    params = _MODELS.pop(key, None)
    if params is None:
        params = make_params()
        while len(_MODELS) >= _MODELS_MAX:
            _MODELS.pop(next(iter(_MODELS)))
    _MODELS[key] = params  # most recently used last
    return dyn.GearPairSimulator(params, step_s=STEP_S)


class GearPair(Fmi2Slave):
    author = "gearte"
    description = ("6-DOF spur gear pair with fault-dependent time-varying mesh stiffness "
                   "(Wang et al. 2025); inputs: shaft torques, outputs: speeds, angles, TE, DTE, "
                   "centre displacements and accelerations, mesh stiffness and force; any communication "
                   "step in (0, 10] s (nominal 1e-4 s sub-steps, inputs held)")
    default_experiment = DEFAULT_EXPERIMENT

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.physics = load_bundled("gearte_physics", self.resources, submodules=(
            "errors", "geometry", "fillet", "presets", "faults", "stiffness", "iso1328", "manufacturing",
            "pair_errors", "housing", "tip_relief", "contact", "mesh_params",
            "mesh_model", "exact_step", "energy", "stepping", "dynamics"))
        self.version = self.physics.__version__
        presets = self.physics.presets
        by_name = {n: presets.get_preset(n) for n in presets.PRESET_NAMES}
        names = " | ".join(presets.PRESET_NAMES)

        t2 = by_name["table2"].pair
        starts = {"tau_in": TAU_IN_START_NM, "tau_load": TAU_IN_START_NM * t2.gear.teeth / t2.pinion.teeth}
        for name, unit, what in INPUTS:
            self.add_input(name, starts[name], unit=unit, description=what)
        self.add_parameter("preset", "table2", allowed=names,
                           description=f"gear pair preset ({names}): every numeric parameter left at 0 "
                                       f"takes its value from it (unless preset_id is not 0)")
        self.add_parameter("preset_id", 0, type_name="PresetId",
                           items=(("by_string", "the preset is the String parameter preset"),)
                           + tuple((n, f"preset {n}") for n in presets.PRESET_NAMES),
                           description="preset without a String: 0 = the String parameter preset, "
                                       + ", ".join(f"{i + 1} = {n}" for i, n in enumerate(presets.PRESET_NAMES)))
        self.add_parameter("fault", "healthy", allowed="a fault of the gear-cosim stiffness --fault grammar",
                           description="pinion tooth fault: healthy | crack:<pct> (root crack, <pct> in "
                                       "(0, 100] % of the full crack path; 100 = broken) | pitting:<30|50|80> "
                                       "(the paper's pitting levels) | broken (tooth missing) | "
                                       "double-crack:<pct> (the crack on teeth t and t + 2), each with an "
                                       "optional @<tooth>: the pinion tooth t, an integer in 0..Z1-1, default "
                                       "0; with preset rig also the bare words crack, pitting, double-crack, "
                                       "broken (the rig's physical faults); or a JSON object text "
                                       "{\"faults\": [{\"type\": \"crack\" | \"pitting\" | \"broken\", "
                                       "\"tooth\": t, ...}]} (lengths in mm, angles in degrees; pythonfmu "
                                       "build only); used when fault_class = 0")
        forms = self.physics.faults.FAULT_CLASS_FORMS
        self.add_parameter("fault_class", 0, type_name="FaultClass",
                           items=(FAULT_BY_STRING,) + tuple((f.word, f.description) for f in forms),
                           description="fault without a String: 0 = the String parameter fault; else "
                                       + ", ".join(f"{i + 1} = {f.word}" for i, f in enumerate(forms))
                                       + "; the level in fault_severity, the tooth in fault_tooth (each "
                                         "item's description says what fault_severity means for it)")
        self.add_parameter("fault_severity", 0.0, unit="1", min=0.0, max=100.0,
                           description="fault level in % for fault_class crack / double-crack (0, 100], "
                                       "pitting 30 | 50 | 80; 0 = the preset's physical fault: preset rig's "
                                       "crack / pitting / double-crack (the String's bare word), none for "
                                       "table2 (refused); must be 0 for healthy and broken")
        self.add_parameter("fault_tooth", 0, min=0, max=10000,
                           description="index of the faulty pinion tooth (0..Z1-1) for fault_class crack, "
                                       "pitting, broken, double-crack (double-crack: and tooth + 2)")
        self.add_parameter("omega_in_start", 62.83185307179586, unit="rad/s", display_unit="rpm",
                           min=-OMEGA_START_MAX_RAD_S, max=OMEGA_START_MAX_RAD_S,
                           description="initial pinion speed; the FMU starts in the "
                           "static equilibrium deflection for the initial inputs")
        self.add_parameter("mu", 0.0, unit="1", min=0.0, max=0.99, description="tooth friction coefficient")
        self.add_parameter("zeta_mesh", 0.07, unit="1", min=0.0, max=2.0, description="mesh damping ratio")
        self.add_parameter("points_per_mesh", 100, min=8, max=2000,
                           description="mesh stiffness samples per mesh period (numerics: fewer = "
                                       "faster initialisation, coarser stiffness interpolation)")
        for gear, which in (("p", "pinion"), ("g", "gear")):
            self.add_parameter(f"runout_{gear}", 0.0, unit="m", min=0.0, max=1e-3,
                               description=f"{which} eccentricity (runout), a geometric TE excitation at "
                                           f"the {which} shaft rate; 0 = none")
            self.add_parameter(f"runout_phase_{gear}", 0.0, unit="rad", min=-10.0, max=10.0,
                               description=f"phase of the {which} eccentricity at theta = 0")
        for name, unit, lo, hi, what, get in PRESET_PARAMETERS:
            u = f" {unit}" if unit else ""
            values = ", ".join(f"{n}: {get(p):.6g}{u}" for n, p in by_name.items())
            start = 0 if name in ("z_p", "z_g") else 0.0
            self.add_parameter(name, start, unit=unit, min=lo, max=hi, unset=start,
                               description=f"{what}; 0 = from preset ({values}), else in [{lo:g}, {hi:g}]{u}")
        for name, unit, lo, hi, what, get in SIGNED_PRESET_PARAMETERS:
            values = ", ".join(f"{n}: {get(p):.6g} {unit}" for n, p in by_name.items())
            self.add_parameter(name, -1.0, unit=unit, min=lo, max=hi, unset=-1.0,
                               description=f"{what}; -1 = from preset ({values}), else in [{lo:g}, {hi:g}] {unit}")
        relief = self.physics.tip_relief
        paths = ", ".join(f"{n}: {relief.bound_text(p.pair.active_length_m * 1e3, 'down')} mm"
                          for n, p in by_name.items())
        for gear, which, field in (("p", "pinion", "tip_relief_pinion_m"), ("g", "gear", "tip_relief_gear_m")):
            values = ", ".join(f"{n}: {getattr(p, field) * 1e6:g} um" for n, p in by_name.items())
            self.add_parameter(f"tip_relief_{gear}", -1.0, unit="m", display_unit="um", min=0.0,
                               max=relief.MAX_RELIEF_M, unset=-1.0,
                               description=f"{which} tip relief amount C_a (profile modification at the "
                                           f"{which} tip, along the line of action; recommended: the "
                                           f"deflection of one tooth pair at the design load, F / k_single, "
                                           f"on both gears, with long relief: the static TE is then constant "
                                           f"at that load); "
                                           f"0 = unmodified; -1 = from preset ({values}), else 0 or in "
                                           f"[{relief.MIN_RELIEF_M:g}, {relief.MAX_RELIEF_M:g}] m")
            self.add_parameter(f"tip_relief_length_{gear}", 0.0, unit="m", display_unit="mm", min=0.0, max=0.5,
                               description=f"roll length of the {which} tip relief along the line of action, "
                                           f"from the {which} tip; 0 = long relief (eps - 1) p_b, to the point "
                                           f"of single-tooth contact; at most the active path of contact of the "
                                           f"effective geometry ({paths}; the declared max covers the largest "
                                           f"module), and at least tip_relief_{gear} / "
                                           f"{relief.MAX_RELIEF_SLOPE:g} (linear) or twice that (parabolic): the "
                                           f"relief's slope at most {relief.MAX_RELIEF_SLOPE:g}; both bounds "
                                           f"apply only when tip_relief_{gear} is non-zero (a length with no "
                                           f"relief modifies nothing)")
        self.add_parameter("tip_relief_shape", 0, type_name="TipReliefShape",
                           items=tuple((n, f"{n} in the roll length") for n in relief.RELIEF_SHAPES),
                           description="shape of both tip reliefs along the roll length: "
                                       + ", ".join(f"{i} = {n}" for i, n in enumerate(relief.RELIEF_SHAPES)))
        self.add_parameter("accuracy_grade", 0, min=0, max=12,
                           description="ISO 1328-1 flank tolerance class of both gears (manufacturing "
                                       "errors: pitch, profile, runout); 0 = perfect geometry")
        self.add_parameter("pinion_specimen", 0, min=0, max=2 ** 31 - 1,
                           description="which physical pinion (seed of its manufacturing errors)")
        self.add_parameter("gear_specimen", 0, min=0, max=2 ** 31 - 1,
                           description="which physical gear (seed of its manufacturing errors)")
        self.add_parameter("housing", 0, min=0, max=2,
                           description="1 = integrate the housing accelerometer chain with the dynamics, "
                                       "coupled both ways (the bearing seats move with the housing modes, "
                                       "the housing feels the bearing forces; then accelerometer -> "
                                       "anti-aliasing filter) and output a_housing; 2 = the same with the "
                                       "seats fixed (one-way: the housing driven by the bearing forces, the "
                                       "limit of a rigid housing); 0 = off (a_housing = 0)")
        self.add_parameter("housing_modes", "", allowed="housing modes (gearte_physics.housing.MODES_GRAMMAR)",
                           description="the housing modes as text, e.g. an impact-hammer fit: "
                                       + self.physics.housing.MODES_GRAMMAR
                                       + "; each bearing seat's static stiffness at least "
                                       + f"{self.physics.housing.MIN_SEAT_TO_BEARING_STIFFNESS:g} x k_bearing"
                                       + " along it, the seat's static stiffness being 1 / sum_r phi_r^2 / "
                                         "(m_r w_r^2) over the modes r (a housing carries its bearings: a "
                                         "softer seat is no bearing seat); used when housing > 0, checked "
                                         "always")
        self.add_parameter("mounting", 0, min=0, max=2 ** 31 - 1,
                           description="which assembly (seed of the gears' eccentricity and runout on "
                                       "their shafts)")
        for name, unit, what in OUTPUTS:
            self.add_output(name, unit=unit, description=what)
        self._contact = 1
        cvar = Integer(CONTACT[0], causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                       initial=Fmi2Initial.calculated, description=CONTACT[1], min=-1, max=1,
                       getter=lambda: self._contact)
        self._claim(CONTACT[0])
        self._register(cvar)
        self.add_local_string("physics_package", self._physics_origin,
                              description="the gearte_physics copy this FMU runs: private module name (with "
                                          "the hash of its files), version, folder it was loaded from")
        self.sim = None
        self._h_host, self._split = STEP_S, (1, 0.0)

    def _physics_origin(self) -> str:
        ph = self.physics
        return f"{ph.__name__} {ph.__version__} {ph.__path__[0]}"

    # ---- parameters -> model -------------------------------------------------------------------
    def effective_preset(self):
        """The preset with every non-zero numeric parameter applied (derived masses re-derived)."""
        presets = self.physics.presets
        geometry = self.physics.geometry
        name = self.preset_name()
        try:
            base = presets.get_preset(name)
        except ValueError:
            raise ParameterError("preset", " | ".join(presets.PRESET_NAMES), self.preset) from None
        d = self.__dict__

        def pick(name, preset_value):
            return preset_value if d[name] == 0 else d[name]

        pp, pg = base.pair.pinion, base.pair.gear
        common = dict(module_m=pick("module", pp.module_m),
                      pressure_angle_rad=pick("pressure_angle", pp.pressure_angle_rad),
                      addendum_coef=pick("addendum_coef", pp.addendum_coef),
                      clearance_coef=pick("clearance_coef", pp.clearance_coef))
        where = ("pair", "pinion")   # the part being built: its fields are named by their parameters
        try:
            pinion = replace(pp, teeth=pick("z_p", pp.teeth), width_m=pick("width_p", pp.width_m),
                             bore_radius_m=pick("bore_radius_p", pp.bore_radius_m), **common)
            where = ("pair", "gear")
            gear = replace(pg, teeth=pick("z_g", pg.teeth), width_m=pick("width_g", pg.width_m),
                           bore_radius_m=pick("bore_radius_g", pg.bore_radius_m), **common)
            where = ("pair",)
            pair = geometry.GearPair(pinion, gear, youngs_modulus_Pa=pick("E", base.pair.youngs_modulus_Pa),
                                     poisson_ratio=pick("nu", base.pair.poisson_ratio))
        except ValueError as e:
            raise ValueError(f"the gear geometry from preset {name!r} and the geometry parameters "
                             f"is invalid: {parameter_message(str(e), where)}") from None
        rho = pick("density", base.density_kg_per_m3)

        def signed(name, preset_value):
            return preset_value if d[name] < 0 else d[name]

        def inertial(name, field, gear_geom, derive):
            if d[name] != 0:
                return d[name]
            return derive(gear_geom, rho) if field in base.derived else getattr(base, field)

        return replace(
            base, pair=pair, density_kg_per_m3=rho,
            inertia_pinion_kgm2=inertial("I_p", "inertia_pinion_kgm2", pinion, type(pinion).disc_inertia_kgm2),
            inertia_gear_kgm2=inertial("I_g", "inertia_gear_kgm2", gear, type(gear).disc_inertia_kgm2),
            mass_pinion_kg=inertial("m_p", "mass_pinion_kg", pinion,
                                    lambda g, r: base.derived_mass_kg(g, 0, r)),
            mass_gear_kg=inertial("m_g", "mass_gear_kg", gear, lambda g, r: base.derived_mass_kg(g, 1, r)),
            bearing_stiffness_N_per_m=pick("k_bearing", base.bearing_stiffness_N_per_m),
            bearing_damping_Ns_per_m=pick("c_bearing", base.bearing_damping_Ns_per_m),
            backlash_m=signed("backlash", base.backlash_m),
            k_shaft_in_Nm_per_rad=signed("k_shaft_in", base.k_shaft_in_Nm_per_rad),
            k_shaft_out_Nm_per_rad=signed("k_shaft_out", base.k_shaft_out_Nm_per_rad),
            inertia_shaft_in_kgm2=pick("J_shaft_in", base.inertia_shaft_in_kgm2),
            inertia_shaft_out_kgm2=pick("J_shaft_out", base.inertia_shaft_out_kgm2),
            tip_relief_pinion_m=signed("tip_relief_p", base.tip_relief_pinion_m),
            tip_relief_gear_m=signed("tip_relief_g", base.tip_relief_gear_m),
        )

    def preset_name(self) -> str:
        """The preset chosen by ``preset_id`` (1, 2, ...) or, for 0, by the String ``preset``."""
        if self.preset_id == 0:
            return self.preset
        return self.physics.presets.PRESET_NAMES[self.preset_id - 1]

    def fault_text(self, preset) -> str:
        """The fault in the grammar of ``parse_fault``: the String ``fault`` or the Integer choice
        (``preset``: the effective preset; its pinion's teeth are the range of ``fault_tooth``)."""
        if self.fault_class == 0:
            return self.fault
        faults = self.physics.faults
        form = faults.FAULT_CLASS_FORMS[self.fault_class - 1]
        word, sev, z_p = form.word, self.fault_severity, preset.pair.pinion.teeth
        if word != "healthy" and not 0 <= self.fault_tooth < z_p:
            raise ParameterError("fault_tooth", f"in [0, {z_p - 1}] (a tooth of the {z_p}-tooth pinion)",
                                 self.fault_tooth)
        if form.levels == "0":
            bad = sev != 0                       # healthy, broken: no level
        else:                                    # 0 = the bare word: the preset's physical fault
            bad = sev == 0 and not faults.has_physical_fault(word, preset)
        if bad:
            raise ParameterError("fault_severity", f"{form.levels} for fault_class {word}", sev,
                                 detail=f"0 = {form.zero}")
        if self.fault.strip().lower() != "healthy":
            raise ParameterError("fault", f"'healthy' when fault_class is not 0 (fault_class = "
                                 f"{self.fault_class} ({word}) already chooses the fault)", self.fault)
        return faults.fault_from_class(word, sev, self.fault_tooth)

    def fault_class_word(self) -> str:
        """The ``fault_class`` item's name (``by_string`` for 0)."""
        if self.fault_class == 0:
            return FAULT_BY_STRING[0]
        return self.physics.faults.FAULT_CLASS_FORMS[self.fault_class - 1].word

    def tip_relief_options(self, preset) -> dict:
        """``from_preset``'s tip relief keywords (amounts: the effective preset's). Refused, naming the
        parameters: a non-zero amount below ``tip_relief.MIN_RELIEF_M``; for a gear with a non-zero
        amount, a length beyond the active path of contact of the effective geometry or a relief
        steeper than ``tip_relief.MAX_RELIEF_SLOPE`` (a length with amount 0 modifies nothing, so every
        declared value is usable alone)."""
        relief = self.physics.tip_relief
        act = preset.pair.active_length_m
        shape = relief.RELIEF_SHAPES[self.tip_relief_shape]
        for gear, field in (("p", "tip_relief_pinion_m"), ("g", "tip_relief_gear_m")):
            amount, name = getattr(preset, field), f"tip_relief_length_{gear}"
            why = relief.amount_problem(amount, f"tip_relief_{gear}")
            if why:
                raise ValueError(f"parameter {why}")
            if amount == 0.0:       # no relief on this gear: its length modifies nothing
                continue
            if self.__dict__[name] > act:
                raise ParameterError(name, f"0 (= long relief) or in (0, {relief.bound_text(act, 'down')}] m (the "
                                           f"active path of contact of this geometry)", self.__dict__[name])
            length = self.__dict__[name] or relief.long_relief_length_m(preset.pair)
            why = relief.relief_slope_problem(amount, length, shape, f"tip_relief_{gear}", name,
                                              long=self.__dict__[name] == 0.0)
            if why:
                raise ValueError(f"parameters {why}")
        return dict(tip_relief_pinion_m=preset.tip_relief_pinion_m, tip_relief_gear_m=preset.tip_relief_gear_m,
                    tip_relief_length_pinion_m=self.tip_relief_length_p,
                    tip_relief_length_gear_m=self.tip_relief_length_g,
                    tip_relief_shape=shape)

    def setup(self):
        preset = self.effective_preset()
        fault = self.fault_text(preset)
        try:
            faults = self.physics.faults.parse_fault(fault, preset=preset)
        except ValueError as e:
            if self.fault_class == 0:
                raise ValueError(f"parameter fault={self.fault!r} is invalid: {e}") from None
            raise ValueError(f"parameters fault_class={self.fault_class} ({self.fault_class_word()}), "
                             f"fault_severity={self.fault_severity:g}, fault_tooth={self.fault_tooth} give "
                             f"fault {fault!r}, which is invalid: {e}") from None
        dyn = self.physics.dynamics
        options = dict(**self.tip_relief_options(preset), mu=self.mu, zeta_mesh=self.zeta_mesh,
                       points_per_mesh=self.points_per_mesh,
                       runout_pinion_m=self.runout_p, runout_phase_pinion_rad=self.runout_phase_p,
                       runout_gear_m=self.runout_g, runout_phase_gear_rad=self.runout_phase_g,
                       accuracy_grade=self.accuracy_grade, pinion_specimen=self.pinion_specimen,
                       gear_specimen=self.gear_specimen, mounting=self.mounting)
        housing = self.housing_chain(preset)
        key = (dyn.__name__, repr(preset), repr(faults), tuple(sorted(options.items())), repr(housing))

        def make_params():
            try:
                return dyn.GearPairParameters.from_preset(preset, faults, observer=housing, **options)
            except ValueError as e:     # a field a parameter sets: named by the parameter
                raise ValueError(parameter_message(str(e))) from None

        try:
            sim = _shared_model(dyn, key, make_params)
        except self.physics.errors.StiffModesError as e:    # named by the FMU's parameters
            raise ValueError(stiff_modes_message(e)) from None
        sim.initialise(self.omega_in_start, self.tau_in, self.tau_load)
        self.sim = sim
        self._copy_outputs()

    def housing_chain(self, preset):
        """The housing chain of parameters ``housing`` and ``housing_modes`` (None with housing = 0).
        ``housing_modes`` is checked whatever ``housing`` is (as ``fault`` is with ``fault_class`` set):
        its grammar, and each bearing seat's static stiffness against ``preset``'s bearings
        (``housing.seat_stiffness_problem``)."""
        hs = self.physics.housing
        try:
            modes = hs.parse_modes(self.housing_modes)
        except ValueError as e:
            raise ValueError(f"parameter housing_modes={hs.echo_text(self.housing_modes)} is invalid"
                             f"{'' if self.housing else ' (housing = 0 does not use it)'}: {e}") from None
        kb = preset.bearing_stiffness_N_per_m
        why = hs.seat_stiffness_problem(modes, (kb, kb))
        if why:
            raise ValueError(f"parameter {why} (k_bearing = {kb:.3g} N/m)")
        if not self.housing:
            return None
        return hs.HousingChain(modes=modes, coupling=hs.COUPLINGS[self.housing - 1])

    def get_real(self, vrs):
        # Before exitInitializationMode the speeds already show the start speed, so a Jacobi host
        # (libcosim, ecos) hands the brake and the motor the right speed at their first step.
        if self.phase != STEPPING:
            self._y[0] = self.omega_in_start
            try:
                pair = self.effective_preset().pair
                self._y[1] = self.omega_in_start * pair.pinion.teeth / pair.gear.teeth
            except ValueError:  # a bad parameter is reported at exitInitializationMode
                pass
        return super().get_real(vrs)

    # ---- the step ------------------------------------------------------------------------------
    def _copy_outputs(self):
        names = self.physics.dynamics.OUTPUT_NAMES
        # the fast path of step() relies on the simulator's order: the Real outputs first, then contact
        if tuple(names[:17]) != OUTPUT_NAMES[:17] or names[17] != CONTACT[0] or \
                tuple(names[18:27]) != OUTPUT_NAMES[17:]:
            raise RuntimeError(f"GearPairSimulator OUTPUT_NAMES {names} do not match the FMU's {OUTPUT_NAMES}")
        self._put(self.sim.output_values())

    def _put(self, v):
        self._contact = int(v[17])
        self._y[:17] = v[:17]
        self._y[17:] = v[18:27]

    def _substeps(self, h):
        """(n, r): h = n nominal steps + a remainder r (0 or in (0, STEP_S), rounded to 1 ps)."""
        n = round(h / STEP_S)
        if abs(h - n * STEP_S) <= _STEP_TOL_S * max(1, n):
            return n, 0.0
        n = int(h / STEP_S)
        r = round(h - n * STEP_S, 12)   # stays on one table per distinct remainder
        return n, (r if r > 0.0 else 0.0)

    def step(self, current_time, step_size):
        # inputs held over the communication step; nominal sub-steps, then the remainder
        if step_size != self._h_host:
            self._h_host, self._split = step_size, self._substeps(step_size)
        n, r = self._split
        sim = self.sim
        ti, tl = self.tau_in, self.tau_load
        for _ in range(n):
            sim.step(ti, tl, STEP_S)
        if r:
            sim.step(ti, tl, r)
        self._put(sim.output_values())

    # ---- FMU state -----------------------------------------------------------------------------
    def get_model_state(self):
        # the simulator's flat array holds every model state: mechanical, shaft and observer states,
        # contact configuration, excitation polynomials (GearPairSimulator.get_state)
        return None if self.sim is None else self.sim.get_state()

    def check_model_state(self, model, phase):
        # the structure here; every value against the model in set_model_state (sim.set_state:
        # segment, configuration, theta, base, lengths ..., refused before anything changes)
        if model is None:
            return "a stepping state must carry the simulator state (model is null)" if phase == STEPPING else ""
        if not isinstance(model, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in model):
            return "the state's model part must be a list of numbers (GearPairSimulator.get_state)"
        return ""

    def model_identity(self):
        return self.physics.__name__    # private module name: hashes the physics files (state layout)

    def set_model_state(self, state):
        if state is None:
            self.sim = None
        elif self.sim is not None:
            self.sim.set_state(state)
            self._contact = int(self.sim.output_values()[17])
