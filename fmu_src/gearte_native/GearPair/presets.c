/* The project's gear pairs (see presets.h): presets_constants.h's table and the derived masses. */
#include <string.h>

#include "presets.h"
#include "presets_constants.h"

#define PI 3.141592653589793 /* math.pi */

const gp_preset *gp_preset_by_name(const char *name) {
    int i;
    if (!name) return NULL;
    for (i = 0; i < GP_N_PRESETS; i++)
        if (strcmp(GP_PRESETS[i].name, name) == 0) return &GP_PRESETS[i];
    return NULL;
}

const gp_preset *gp_preset_at(int i) { return i >= 0 && i < GP_N_PRESETS ? &GP_PRESETS[i] : NULL; }

int gp_preset_count(void) { return GP_N_PRESETS; }

const char *gp_preset_names_text(void) { return GP_PRESET_NAMES_TEXT; }

/* math.pi * (R ** 2 - r ** 2) * width (x ** 2 is x * x: both correctly rounded) */
double gp_disc_volume_m3(const gg_gear *g) {
    double R = gg_pitch_radius_m(g), r = g->bore_radius_m;
    return PI * (R * R - r * r) * g->width_m;
}

double gp_disc_mass_kg(const gg_gear *g, double density_kg_per_m3) { return density_kg_per_m3 * gp_disc_volume_m3(g); }

double gp_disc_inertia_kgm2(const gg_gear *g, double density_kg_per_m3) {
    double R = gg_pitch_radius_m(g), r = g->bore_radius_m;
    return 0.5 * gp_disc_mass_kg(g, density_kg_per_m3) * (R * R + r * r);
}

/* disc_mass_kg + shaft_mass_kg: density * math.pi * bore ** 2 * shaft_length */
double gp_derived_mass_kg(const gp_preset *p, const gg_gear *g, int gear_index, double density_kg_per_m3) {
    double r = g->bore_radius_m;
    return gp_disc_mass_kg(g, density_kg_per_m3) + density_kg_per_m3 * PI * (r * r) * p->shaft_length_m[gear_index];
}
