/* The project's gear pairs (gearte_physics/presets.py) in C99: each Preset's SI fields as the Python
 * builds them (presets_constants.h, GENERATED from gearte_physics.presets: never typed here), and the
 * masses and inertias a preset derives from geometry (GearGeometry.disc_*, Preset.derived_mass_kg), the
 * same operations in the same order. No FMI here. */
#ifndef GEARTE_PRESETS_H
#define GEARTE_PRESETS_H

#include "geometry.h"

/* derived[] flags: which of these the preset derives from geometry and density */
enum { GP_DERIVED_INERTIA_PINION, GP_DERIVED_INERTIA_GEAR, GP_DERIVED_MASS_PINION, GP_DERIVED_MASS_GEAR,
       GP_N_DERIVED };

/* presets.Preset (SI) */
typedef struct {
    const char *name;
    gg_pair pair;
    double inertia_pinion_kgm2, inertia_gear_kgm2, mass_pinion_kg, mass_gear_kg;
    double bearing_stiffness_N_per_m, bearing_damping_Ns_per_m, density_kg_per_m3, backlash_m;
    double k_shaft_in_Nm_per_rad, k_shaft_out_Nm_per_rad, c_shaft_in_Nms_per_rad, c_shaft_out_Nms_per_rad;
    double inertia_shaft_in_kgm2, inertia_shaft_out_kgm2, tip_relief_pinion_m, tip_relief_gear_m;
    double shaft_length_m[2];
    int accuracy_grade;
    int derived[GP_N_DERIVED];
} gp_preset;

/* the preset of that name (presets.get_preset), NULL if none */
const gp_preset *gp_preset_by_name(const char *name);
/* the preset of index i (presets.PRESET_NAMES order), NULL outside; their number */
const gp_preset *gp_preset_at(int i);
int gp_preset_count(void);
/* "table2 | rig" (" | ".join(PRESET_NAMES)) */
const char *gp_preset_names_text(void);

/* GearGeometry.disc_volume_m3, disc_mass_kg, disc_inertia_kgm2 */
double gp_disc_volume_m3(const gg_gear *g);
double gp_disc_mass_kg(const gg_gear *g, double density_kg_per_m3);
double gp_disc_inertia_kgm2(const gg_gear *g, double density_kg_per_m3);
/* Preset.derived_mass_kg(gear, gear_index, density): its disc plus its shaft */
double gp_derived_mass_kg(const gp_preset *p, const gg_gear *g, int gear_index, double density_kg_per_m3);

#endif
