/* The pinion's tooth faults (gearte_physics/faults.py) in C99: root crack, broken tooth, pitting
 * (circular pit rows and rectangular pits), their effective tooth section (area and inertia along the
 * centre line, with the same validation and messages as faults.ToothSection), the named levels
 * (table3_crack, seed_pitting, rig_fault) and the text grammar of the String parameter fault
 * (faults.parse_fault: healthy | crack:<pct> | pitting:<pct> | broken | double-crack:<pct>, optional
 * @<tooth>, the rig's bare words). JSON object texts are refused (not parsed natively). No FMI here. */
#ifndef GEARTE_FAULTS_H
#define GEARTE_FAULTS_H

#include <stddef.h>

#include "geometry.h"

enum { GF_CRACK = 1, GF_BROKEN = 2, GF_PITTING = 3 };
#define GF_MAX_PITS 16
#define GF_MAX_FAULTS 16
#define GF_MAX_BREAKS (3 * GF_MAX_PITS + 3)

/* a CircularPit (circular = 1: count equal pits of radius_m side by side at y_m) or a RectangularPit
 * (circular = 0: face_length_m along the face over sections y_min_m..y_max_m); depth_m into the flank */
typedef struct {
    int circular;
    double y_m, radius_m;
    int count;
    double y_min_m, y_max_m, face_length_m;
    double depth_m;
} gf_pit;

/* one fault on pinion tooth `tooth`: a RootCrack (c1_m, c2_m, inclination_rad, start_y_m when
 * has_start_y), a BrokenTooth, or a Pitting (pits[0..n_pits)) */
typedef struct {
    int kind;
    int tooth;
    double c1_m, c2_m, inclination_rad;
    int has_start_y;
    double start_y_m;
    int n_pits;
    gf_pit pits[GF_MAX_PITS];
} gf_fault;

/* a FaultSet: faults on distinct teeth (n = 0: healthy) */
typedef struct {
    int n;
    gf_fault faults[GF_MAX_FAULTS];
} gf_fault_set;

/* the effective section of a cracked or pitted tooth (faults.ToothSection) */
typedef struct {
    const gg_gear *gear;
    const gf_fault *fault;
    int kind;
    double width_m;
    double h_crack_m, y_crack_tip_m; /* crack */
    int n_breaks;                    /* breakpoints_y_m, sorted */
    double breaks[GF_MAX_BREAKS];
} gf_section;

/* ToothSection(gear, fault): 0, or 1 with the Python's message ("c1_m must be in (0, ...] m ..., got ...") */
int gf_section_init(gf_section *s, const gg_gear *gear, const gf_fault *fault, char *why, size_t why_n);
/* effective (A m^2, I m^4) at section y_m with healthy half thickness h_m (ToothSection.area_inertia) */
void gf_area_inertia(const gf_section *s, double y_m, double h_m, double *area, double *inertia);
/* width (m) the pits remove at section y_m (0 for a crack) */
double gf_width_removed_m(const gf_section *s, double y_m);

/* FaultSet.validate(pair): teeth distinct and in [0, Z1 - 1], each crack or pitting fits its tooth */
int gf_validate(const gf_fault_set *set, const gg_pair *pair, char *why, size_t why_n);

/* the named levels: table3_crack (percent in (0, 100], 100 a broken tooth), seed_pitting (30, 50, 80) */
int gf_table3_crack(const gg_gear *g, double percent, int tooth, double inclination_rad, gf_fault *out, char *why,
                    size_t why_n);
int gf_seed_pitting(const gg_gear *g, int percent, int tooth, gf_fault *out, char *why, size_t why_n);

/* parse_fault(spec, preset) for a text of the grammar: the faults of the pinion of `pair` (the preset's
 * pair) into *out, 0; or 1 with the Python parser's message. preset_name: "table2", "rig" (the bare
 * words crack, pitting, double-crack name the rig's physical faults with preset rig only). */
int gf_parse_fault(const char *spec, const gg_pair *pair, const char *preset_name, gf_fault_set *out, char *why,
                   size_t why_n);

/* Python's repr of a float (the shortest text that reads back to x), as the messages print values */
void gf_float_repr(double x, char *out, size_t n);

#endif
