/* Tooth faults, their sections and the fault grammar (see faults.h): gearte_physics/faults.py in
 * C99, the same formulas in the same order and the same refusals. The constants (the crack floor, the
 * default pit depth, the paper's pitting levels, the rig's physical faults, the grammar's words) are
 * generated from the Python (faults_constants.h). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "faults.h"
#include "faults_constants.h"
#include "pytext.h"
#include "roots.h"

#define PI 3.141592653589793

static int finite(double x) { return x - x == 0.0; }
/* numpy.minimum / numpy.maximum: NaN propagates */
static double np_min(double a, double b) { return a != a ? a : (b != b ? b : (a < b ? a : b)); }
static double np_max(double a, double b) { return a != a ? a : (b != b ? b : (a > b ? a : b)); }

/* ---- Python's text forms of values, for the messages (pytext.c) -------------------------------- */
void gf_float_repr(double x, char *out, size_t n) { pt_float_repr(x, out, n); }

/* Python's round(x, 4), then its repr */
static void round4_repr(double x, char *out, size_t n) {
    char buf[64];
    snprintf(buf, sizeof buf, "%.4f", x);
    gf_float_repr(strtod(buf, NULL), out, n);
}

/* Python's repr of a str, cut with "..." at n - 1 bytes */
static void str_repr(const char *s, size_t len, char *out, size_t n) { pt_str_repr(s, len, out, n); }

/* ValueError(f"{name} must be {allowed}, got {repr}") */
static int err(char *why, size_t n, const char *name, const char *allowed, const char *got) {
    snprintf(why, n, "%s must be %s, got %s", name, allowed, got);
    return 1;
}

static int err_float(char *why, size_t n, const char *name, const char *allowed, double v) {
    char r[40];
    gf_float_repr(v, r, sizeof r);
    return err(why, n, name, allowed, r);
}

/* ---- the effective section ------------------------------------------------------------------------ */
typedef struct {
    const gg_gear *g;
    double h;
} half_thickness_root;

static double half_thickness_minus(double a, void *ctx) {
    const half_thickness_root *r = (const half_thickness_root *)ctx;
    return gg_profile_half_thickness_m(r->g, a) - r->h;
}

/* ToothSection._y_where_half_thickness: 1 and *y, or 0 (None) */
static int y_where_half_thickness(const gg_gear *g, double h, double *y) {
    double a_lo = gg_tip_alpha_rad(g), a_hi = gg_alpha_root_rad(g), a = 0.0;
    char why[200];
    half_thickness_root r;
    r.g = g;
    r.h = h;
    if (half_thickness_minus(a_lo, &r) >= 0 || half_thickness_minus(a_hi, &r) <= 0) return 0;
    if (gr_brentq(half_thickness_minus, &r, a_lo, a_hi, 1e-15, GR_RTOL_DEFAULT, 100, &a, why, sizeof why) != 0)
        return 0;
    *y = gg_profile_y_m(g, a);
    return 1;
}

static int compare_doubles(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : (x > y ? 1 : 0);
}

static int init_crack(gf_section *s, const gf_fault *f, double y_root, double y_tip, char *why, size_t n) {
    const gg_gear *g = s->gear;
    double y_start, h_start, sv, c1max, length, y;
    char allowed[200];
    if (!(0 < f->inclination_rad && f->inclination_rad <= PI / 2 + 1e-12))
        return err_float(why, n, "inclination_rad", "in (0, pi/2] rad (0-90 deg from the centre line)",
                         f->inclination_rad);
    y_start = f->has_start_y ? f->start_y_m : y_root;
    if (!(y_root - 1e-12 <= y_start && y_start < y_tip)) {
        snprintf(allowed, sizeof allowed, "in [%.6g, %.6g) m (root section to tip)", y_root, y_tip);
        return err_float(why, n, "start_y_m", allowed, f->start_y_m);
    }
    h_start = gg_half_thickness_at_y_m(g, y_start);
    sv = sin(f->inclination_rad);
    c1max = h_start / sv;
    if (!(0 < f->c1_m && f->c1_m <= c1max * (1 + 1e-9))) {
        snprintf(allowed, sizeof allowed, "in (0, %.6g] m (crack up to the centre line)", c1max);
        return err_float(why, n, "c1_m", allowed, f->c1_m);
    }
    if (f->c2_m < 0 || f->c2_m > c1max * (1 - 1e-9)) {
        snprintf(allowed, sizeof allowed,
                 "in [0, %.6g) m (shorter than the crack's mirror path; longer is a broken tooth)", c1max);
        return err_float(why, n, "c2_m", allowed, f->c2_m);
    }
    if (f->c2_m > 0 && f->c1_m < c1max * (1 - 1e-6)) {
        snprintf(allowed, sizeof allowed, "equal to c1max = %.6g m when c2_m > 0 (crack reaches the centre line first)",
                 c1max);
        return err_float(why, n, "c1_m", allowed, f->c1_m);
    }
    s->h_crack_m = f->c2_m > 0 ? -f->c2_m * sv : h_start - f->c1_m * sv;
    length = f->c1_m + f->c2_m;
    s->y_crack_tip_m = y_start - length * cos(f->inclination_rad);
    /* kink where the profile's half thickness equals h_c; where h + h_c reaches the floor 2 f h */
    if (s->h_crack_m > 0 && y_where_half_thickness(g, s->h_crack_m, &y)) s->breaks[s->n_breaks++] = y;
    if (s->h_crack_m < 0) {
        double f2 = 2.0 * CRACK_MIN_SECTION_FRACTION;
        if (y_where_half_thickness(g, -s->h_crack_m / (1.0 - f2), &y)) s->breaks[s->n_breaks++] = y;
    }
    if (y_root < s->y_crack_tip_m && s->y_crack_tip_m < y_tip) s->breaks[s->n_breaks++] = s->y_crack_tip_m;
    return 0;
}

static void pit_y_range(const gf_pit *p, double *lo, double *hi) {
    if (p->circular) {
        *lo = p->y_m - p->radius_m;
        *hi = p->y_m + p->radius_m;
    } else {
        *lo = p->y_min_m;
        *hi = p->y_max_m;
    }
}

/* CircularPit / RectangularPit .width_removed_m */
static double pit_width_removed(const gf_pit *p, double y) {
    if (p->circular) {
        double d = y - p->y_m, q = p->radius_m * p->radius_m - d * d;
        q = q != q ? q : (q < 0.0 ? 0.0 : q); /* numpy.clip(q, 0, None) */
        return (double)p->count * 2.0 * sqrt(q);
    }
    return (y >= p->y_min_m && y <= p->y_max_m) ? p->face_length_m : 0.0;
}

double gf_width_removed_m(const gf_section *s, double y) {
    double w = 0.0;
    int i;
    if (s->kind != GF_PITTING) return 0.0;
    for (i = 0; i < s->fault->n_pits; i++) w = w + pit_width_removed(&s->fault->pits[i], y);
    return w;
}

static int init_pitting(gf_section *s, const gf_fault *f, double y_root, double y_tip, char *why, size_t n) {
    const gg_gear *g = s->gear;
    double ys[2001], dl_max = 0.0;
    char allowed[200], got[200], a[40], b[40], c[40];
    int i, have_max = 0;
    if (f->n_pits <= 0) return err(why, n, "pits", "a non-empty list", "()");
    if (f->n_pits > GF_MAX_PITS) {
        snprintf(allowed, sizeof allowed, "at most %d pits on one tooth (native build)", GF_MAX_PITS);
        snprintf(got, sizeof got, "%d", f->n_pits);
        return err(why, n, "pits", allowed, got);
    }
    for (i = 0; i < f->n_pits; i++) {
        const gf_pit *p = &f->pits[i];
        double lo, hi, yc, full;
        pit_y_range(p, &lo, &hi);
        if (p->circular) {
            if (!(p->radius_m > 0)) return err_float(why, n, "radius_m", "> 0 m", p->radius_m);
            if (p->count < 1) {
                snprintf(got, sizeof got, "%d", p->count);
                return err(why, n, "count", "an integer >= 1", got);
            }
        } else if (!(p->face_length_m > 0 && hi > lo)) {
            gf_float_repr(p->face_length_m, a, sizeof a);
            gf_float_repr(lo, b, sizeof b);
            gf_float_repr(hi, c, sizeof c);
            snprintf(got, sizeof got, "(%s, %s, %s)", a, b, c);
            return err(why, n, "face_length_m / y range", "> 0", got);
        }
        if (lo < y_root - 1e-12 || hi > y_tip + 1e-12) {
            snprintf(allowed, sizeof allowed, "inside the tooth, [%.4g, %.4g] mm", y_root * 1e3, y_tip * 1e3);
            round4_repr(lo * 1e3, a, sizeof a);
            round4_repr(hi * 1e3, b, sizeof b);
            snprintf(got, sizeof got, "(%s, %s)", a, b);
            return err(why, n, "pit y range", allowed, got);
        }
        yc = 0.5 * (lo + hi);
        full = 2.0 * gg_half_thickness_at_y_m(g, yc);
        if (!(0 < p->depth_m && p->depth_m < full)) {
            snprintf(allowed, sizeof allowed, "in (0, %.6g) m (less than the tooth thickness at the pit centre)", full);
            return err_float(why, n, "depth_m", allowed, p->depth_m);
        }
        s->breaks[s->n_breaks++] = lo;
        s->breaks[s->n_breaks++] = yc;
        s->breaks[s->n_breaks++] = hi;
    }
    {   /* numpy.linspace(y_root, y_tip, 2001) and the breakpoints: the removed width stays below the face */
        double step = (y_tip - y_root) / 2000.0;
        for (i = 0; i < 2001; i++) ys[i] = (double)i * step + y_root;
        ys[2000] = y_tip;
        for (i = 0; i < 2001 + s->n_breaks; i++) {
            double dl = gf_width_removed_m(s, i < 2001 ? ys[i] : s->breaks[i - 2001]);
            if (!have_max || dl > dl_max || dl != dl) dl_max = dl;
            have_max = 1;
            if (dl_max != dl_max) break;
        }
    }
    if (dl_max >= s->width_m) {
        snprintf(allowed, sizeof allowed, "< face width %.4g mm at every section", s->width_m * 1e3);
        round4_repr(dl_max * 1e3, got, sizeof got);
        return err(why, n, "pit face coverage", allowed, got);
    }
    return 0;
}

int gf_section_init(gf_section *s, const gg_gear *gear, const gf_fault *fault, char *why, size_t why_n) {
    double y_root = gg_root_section_y_m(gear), y_tip = gg_profile_y_m(gear, gg_tip_alpha_rad(gear));
    int rc;
    memset(s, 0, sizeof *s);
    s->gear = gear;
    s->fault = fault;
    s->width_m = gear->width_m;
    s->kind = fault->kind;
    if (fault->kind == GF_CRACK)
        rc = init_crack(s, fault, y_root, y_tip, why, why_n);
    else if (fault->kind == GF_PITTING)
        rc = init_pitting(s, fault, y_root, y_tip, why, why_n);
    else
        rc = err(why, why_n, "fault", "a RootCrack or Pitting", "a BrokenTooth");
    if (rc == 0) qsort(s->breaks, (size_t)s->n_breaks, sizeof s->breaks[0], compare_doubles);
    return rc;
}

void gf_area_inertia(const gf_section *s, double y, double h, double *area_out, double *inertia_out) {
    double L = s->width_m;
    if (s->kind == GF_CRACK) {
        double t = y >= s->y_crack_tip_m ? np_max(h + np_min(h, s->h_crack_m), 2.0 * CRACK_MIN_SECTION_FRACTION * h)
                                         : 2.0 * h;
        *area_out = t * L;
        *inertia_out = pow(t, 3.0) * L / 12.0;
        return;
    }
    {   /* pitting (the paper's eqs. 41-43): all the pits crossing the section removed together, the inertia
         * taken about the remaining section's own centroid (faults.ToothSection.area_inertia) */
        double area = 2.0 * h * L, inertia = (2.0 / 3.0) * pow(h, 3.0) * L;
        double d_area = 0.0, d_first = 0.0, d_second = 0.0, rest, shift;
        int i;
        for (i = 0; i < s->fault->n_pits; i++) {
            const gf_pit *p = &s->fault->pits[i];
            double dl = pit_width_removed(p, y), hp = np_min(p->depth_m, 2.0 * h), da = dl * hp, e = h - hp / 2.0;
            d_area = d_area + da;
            d_first = d_first + da * e;
            d_second = d_second + dl * pow(hp, 3.0) / 12.0 + da * (e * e);
        }
        rest = area - d_area;
        shift = d_area > 0 ? (d_first * d_first) / np_max(rest, 1e-300) : 0.0;
        *area_out = rest;
        *inertia_out = inertia - d_second - shift;
    }
}

int gf_validate(const gf_fault_set *set, const gg_pair *pair, char *why, size_t why_n) {
    int z1 = pair->pinion.teeth, i, j;
    char allowed[100], got[40];
    if (set->n < 0 || set->n > GF_MAX_FAULTS) {
        snprintf(allowed, sizeof allowed, "in [0, %d] (native build)", GF_MAX_FAULTS);
        snprintf(got, sizeof got, "%d", set->n);
        return err(why, why_n, "number of faults", allowed, got);
    }
    for (i = 0; i < set->n; i++) {
        const gf_fault *f = &set->faults[i];
        if (f->kind != GF_CRACK && f->kind != GF_BROKEN && f->kind != GF_PITTING) {
            snprintf(got, sizeof got, "kind %d", f->kind);
            return err(why, why_n, "fault", "a RootCrack, BrokenTooth or Pitting", got);
        }
        if (f->tooth < 0) {
            snprintf(got, sizeof got, "%d", f->tooth);
            return err(why, why_n, "tooth", "a non-negative integer", got);
        }
        for (j = 0; j < i; j++)
            if (set->faults[j].tooth == f->tooth) {
                snprintf(got, sizeof got, "tooth %d twice", f->tooth);
                return err(why, why_n, "tooth", "different for each fault (one fault per tooth)", got);
            }
    }
    for (i = 0; i < set->n; i++) {
        const gf_fault *f = &set->faults[i];
        if (!(f->tooth < z1)) {
            snprintf(allowed, sizeof allowed, "in [0, %d] (pinion teeth)", z1 - 1);
            snprintf(got, sizeof got, "%d", f->tooth);
            return err(why, why_n, "tooth", allowed, got);
        }
        if (f->kind != GF_BROKEN) {
            gf_section s;
            if (gf_section_init(&s, &pair->pinion, f, why, why_n)) return 1;
        }
    }
    return 0;
}

/* ---- the named levels ------------------------------------------------------------------------------ */
int gf_table3_crack(const gg_gear *g, double percent, int tooth, double inclination_rad, gf_fault *out, char *why,
                    size_t why_n) {
    double c1max, path;
    memset(out, 0, sizeof *out);
    out->tooth = tooth;
    if (!(0 < percent && percent <= 100)) return err_float(why, why_n, "crack level", "in (0, 100] %", percent);
    if (percent >= 100) {
        out->kind = GF_BROKEN;
        return 0;
    }
    c1max = gg_root_half_thickness_m(g) / sin(inclination_rad);
    path = 2.0 * c1max * percent / 100.0;
    out->kind = GF_CRACK;
    out->c1_m = path < c1max ? path : c1max; /* min(path, c1max) */
    out->c2_m = path - c1max > 0.0 ? path - c1max : 0.0;
    out->inclination_rad = inclination_rad;
    return 0;
}

int gf_seed_pitting(const gg_gear *g, int percent, int tooth, gf_fault *out, char *why, size_t why_n) {
    double k = g->module_m / TABLE2_MODULE_M, r = 1.0e-3 * k, depth = DEFAULT_PIT_DEPTH_M * k;
    int i, ok = 0;
    char got[20];
    for (i = 0; i < N_PITTING_LEVELS; i++) ok |= percent == PITTING_LEVELS_PCT[i];
    memset(out, 0, sizeof *out);
    if (!ok) {
        snprintf(got, sizeof got, "%d", percent);
        return err(why, why_n, "pitting level", "one of " PITTING_LEVELS_TEXT " %", got);
    }
    out->kind = GF_PITTING;
    out->tooth = tooth;
    out->n_pits = 1;
    out->pits[0].circular = 1;
    out->pits[0].y_m = gg_y_at_radius_m(g, gg_pitch_radius_m(g));
    out->pits[0].radius_m = r;
    out->pits[0].depth_m = depth;
    out->pits[0].count = percent == 30 ? 4 : 7;
    if (percent == 80) {
        out->n_pits = 2;
        out->pits[1] = out->pits[0];
        out->pits[1].y_m = gg_y_at_radius_m(g, gg_pitch_radius_m(g) + 1.5e-3 * k);
        out->pits[1].count = 5;
    }
    return 0;
}

/* faults.rig_fault: the rig's physical fault named `word` on `tooth` (word: crack, double-crack, pitting, broken) */
static void rig_fault(const char *word, const gg_gear *g, int tooth, gf_fault_set *out) {
    memset(out, 0, sizeof *out);
    if (strcmp(word, "broken") == 0) {
        out->n = 1;
        out->faults[0].kind = GF_BROKEN;
        out->faults[0].tooth = tooth;
    } else if (strcmp(word, "crack") == 0 || strcmp(word, "double-crack") == 0) {
        int dbl = word[0] == 'd', i;
        double length = dbl ? RIG_DOUBLE_CRACK_LENGTH_MM : RIG_CRACK_LENGTH_MM;
        double inc = (dbl ? RIG_DOUBLE_CRACK_INCLINATION_DEG : RIG_CRACK_INCLINATION_DEG) * (PI / 180.0);
        out->n = dbl ? 2 : 1;
        for (i = 0; i < out->n; i++) {
            gf_fault *f = &out->faults[i];
            f->kind = GF_CRACK;
            f->tooth = i == 0 ? tooth : (tooth + RIG_DOUBLE_CRACK_TOOTH_SPACING) % g->teeth;
            f->c1_m = length * 1e-3;
            f->c2_m = 0.0;
            f->inclination_rad = inc;
        }
    } else { /* pitting: rectangular pits side by side along the face, the top of the tooth */
        double top_r = gg_tip_radius_m(g) - RIG_PITTING_TOP_BELOW_TIP_MM * 1e-3;
        double y_hi = gg_y_at_radius_m(g, top_r), y_lo = gg_y_at_radius_m(g, top_r - RIG_PITTING_RADIAL_EXTENT_MM * 1e-3);
        int i;
        gf_fault *f = &out->faults[0];
        out->n = 1;
        f->kind = GF_PITTING;
        f->tooth = tooth;
        f->n_pits = RIG_PITTING_N;
        for (i = 0; i < RIG_PITTING_N; i++) {
            f->pits[i].circular = 0;
            f->pits[i].y_min_m = y_lo;
            f->pits[i].y_max_m = y_hi;
            f->pits[i].face_length_m = RIG_PITTING_FACE_LENGTHS_MM[i] * 1e-3;
            f->pits[i].depth_m = RIG_PITTING_DEPTH_MM * 1e-3;
        }
    }
}

/* ---- the grammar ------------------------------------------------------------------------------------ */
/* str.isspace for ASCII (Python's str.strip, int(), float() strip these) */
static int py_space(char c) { return c == ' ' || (c >= '\t' && c <= '\r') || (c >= '\x1c' && c <= '\x1f'); }

static void strip(const char **s, size_t *len) {
    while (*len && py_space((*s)[0])) {
        (*s)++;
        (*len)--;
    }
    while (*len && py_space((*s)[*len - 1])) (*len)--;
}

/* digits with single underscores between them (Python's numeric literals): copies the digits to
 * out (advancing *k), returns how many characters of s were read (0: none) */
static size_t digit_part(const char *s, size_t len, char *out, size_t *k, size_t cap) {
    size_t i = 0;
    if (!(len && s[0] >= '0' && s[0] <= '9')) return 0;
    while (i < len) {
        if (s[i] >= '0' && s[i] <= '9') {
            if (*k + 1 < cap) out[(*k)++] = s[i];
            i++;
        } else if (s[i] == '_' && i + 1 < len && s[i + 1] >= '0' && s[i + 1] <= '9') {
            i++;
        } else {
            break;
        }
    }
    return i;
}

/* faults._grammar_tooth: the tooth text after '@' (ASCII digits, blanks around them) in [0, z1 - 1];
 * 0 and *tooth, or 1 with the message naming the whole fault text (its repr: spec_r) */
static int grammar_tooth(const char *s, size_t len, int z1, const char *spec_r, int *tooth, char *why, size_t n) {
    char allowed[120];
    long long v = 0;
    size_t i;
    int ok;
    strip(&s, &len);
    ok = len > 0;
    for (i = 0; ok && i < len; i++) {
        ok = s[i] >= '0' && s[i] <= '9';
        if (ok && v < 1000000000LL) v = v * 10 + (s[i] - '0');   /* (saturated: out of range) */
    }
    if (ok && v < z1) {
        *tooth = (int)v;
        return 0;
    }
    snprintf(allowed, sizeof allowed, "<fault>@<tooth> with the tooth an integer in [0, %d] (pinion teeth)", z1 - 1);
    return err(why, n, "fault", allowed, spec_r);
}

static int word_ci(const char *s, size_t len, const char *w) {
    size_t i;
    if (strlen(w) != len) return 0;
    for (i = 0; i < len; i++) {
        char c = s[i];
        if (c >= 'A' && c <= 'Z') c = (char)(c - 'A' + 'a');
        if (c != w[i]) return 0;
    }
    return 1;
}

static int parse_decimal(const char *s, size_t len, char *buf, size_t *kp, size_t cap);

/* Python's float(text): 1 and *value, or 0 */
static int py_float(const char *s, size_t len, double *value) {
    char *buf;
    size_t k = 0, cap;
    int neg = 0, ok;
    strip(&s, &len);
    if (len && (s[0] == '+' || s[0] == '-')) {
        neg = s[0] == '-';
        s++;
        len--;
    }
    if (word_ci(s, len, "inf") || word_ci(s, len, "infinity")) {
        *value = neg ? -HUGE_VAL : HUGE_VAL;
        return 1;
    }
    if (word_ci(s, len, "nan")) {
        *value = neg ? -NAN : NAN;
        return 1;
    }
    cap = len + 3; /* the digits, '.', 'e', two signs at most, NUL */
    buf = (char *)malloc(cap);
    if (!buf) return 0;
    if (neg) buf[k++] = '-';
    ok = parse_decimal(s, len, buf, &k, cap);
    if (ok) {
        buf[k] = '\0';
        *value = strtod(buf, NULL);
    }
    free(buf);
    return ok;
}

/* the decimal grammar of Python's float() after the sign: 1 with its digits (no underscores) in buf */
static int parse_decimal(const char *s, size_t len, char *buf, size_t *kp, size_t cap) {
    size_t k = *kp, i, used;
    used = digit_part(s, len, buf, &k, cap);
    i = used;
    if (i < len && s[i] == '.') {
        size_t frac;
        if (k + 1 < cap) buf[k++] = '.';
        i++;
        frac = digit_part(s + i, len - i, buf, &k, cap);
        if (used == 0 && frac == 0) return 0;
        i += frac;
    } else if (used == 0) {
        return 0;
    }
    if (i < len && (s[i] == 'e' || s[i] == 'E')) {
        size_t e;
        if (k + 1 < cap) buf[k++] = 'e';
        i++;
        if (i < len && (s[i] == '+' || s[i] == '-')) {
            if (k + 1 < cap) buf[k++] = s[i];
            i++;
        }
        e = digit_part(s + i, len - i, buf, &k, cap);
        if (e == 0) return 0;
        i += e;
    }
    if (i != len || k + 1 >= cap) return 0;
    *kp = k;
    return 1;
}

/* faults._num: the level as a finite number, or 1 with the message */
static int level_number(const char *s, size_t len, const char *name, double *v, char *why, size_t n) {
    char r[300];
    if (!py_float(s, len, v)) {
        str_repr(s, len, r, sizeof r);
        return err(why, n, name, "a number (percent)", r);
    }
    if (!finite(*v)) {
        str_repr(s, len, r, sizeof r);
        return err(why, n, name, "a finite number (percent)", r);
    }
    return 0;
}

int gf_parse_fault(const char *spec, const gg_pair *pair, const char *preset_name, gf_fault_set *out, char *why,
                   size_t why_n) {
    const gg_gear *g = &pair->pinion;
    const char *text = spec, *at, *colon, *word, *level_txt, *tooth_txt;
    size_t len = spec ? strlen(spec) : 0, word_len, level_len, tooth_len, spec_len = len;
    char spec_r[300], name[40], allowed[300];
    int tooth = 0, is_rig;
    double level;
    if (spec == NULL || pair == NULL || preset_name == NULL || out == NULL) {
        snprintf(why, why_n, "fault must be a string, got NULL");
        return 1;
    }
    is_rig = strcmp(preset_name, "rig") == 0;
    memset(out, 0, sizeof *out);
    str_repr(spec, spec_len, spec_r, sizeof spec_r);
    strip(&text, &len);
    if (len && text[0] == '{')
        return err(why, why_n, "fault", "a text of the grammar in the native build (" FAULT_WORDS_TEXT
                   ", optionally :<percent> and @<tooth>): JSON objects are not parsed natively", spec_r);
    at = (const char *)memchr(text, '@', len);
    word = text;
    word_len = at ? (size_t)(at - text) : len;
    tooth_txt = at ? at + 1 : text + len;
    tooth_len = at ? len - word_len - 1 : 0;
    if (at && grammar_tooth(tooth_txt, tooth_len, g->teeth, spec_r, &tooth, why, why_n)) return 1;
    colon = (const char *)memchr(word, ':', word_len);
    level_txt = colon ? colon + 1 : word + word_len;
    level_len = colon ? word_len - (size_t)(colon - word) - 1 : 0;
    if (colon) word_len = (size_t)(colon - word);
    strip(&word, &word_len);
    if (word_ci(word, word_len, "healthy")) {
        if (colon || at) return err(why, why_n, "fault", "plain 'healthy' (no level or tooth)", spec_r);
        return 0;
    }
    if (word_ci(word, word_len, "broken")) {
        if (colon)
            return err(why, why_n, "fault", "plain 'broken' (no level; a 100 % crack is 'crack:100')", spec_r);
        out->n = 1;
        out->faults[0].kind = GF_BROKEN;
        out->faults[0].tooth = tooth;
        return gf_validate(out, pair, why, why_n);
    }
    if (!(word_ci(word, word_len, "crack") || word_ci(word, word_len, "pitting") ||
          word_ci(word, word_len, "double-crack")))
        return err(why, why_n, "fault",
                   "one of " FAULT_WORDS_TEXT " (optionally :<percent> and @<tooth>) or a JSON object", spec_r);
    snprintf(name, sizeof name, "%s level", word[0] == 'd' || word[0] == 'D' ? "double-crack"
                                            : (word[0] == 'c' || word[0] == 'C' ? "crack" : "pitting"));
    if (!colon) {
        if (is_rig) {
            char w[20];
            snprintf(w, sizeof w, "%.*s", (int)(strlen(name) - 6), name);
            rig_fault(w, g, tooth, out);
            return gf_validate(out, pair, why, why_n);
        }
        snprintf(allowed, sizeof allowed, "given as %.*s:<percent> for preset %s (bare words name the rig's "
                 "physical faults, preset rig)", (int)(strlen(name) - 6), name, preset_name);
        return err(why, why_n, name, allowed, spec_r);
    }
    if (level_number(level_txt, level_len, name, &level, why, why_n)) return 1;
    if (name[0] == 'c') {
        out->n = 1;
        if (gf_table3_crack(g, level, tooth, DEFAULT_CRACK_INCLINATION_RAD, &out->faults[0], why, why_n)) return 1;
        return gf_validate(out, pair, why, why_n);
    }
    if (name[0] == 'd') {
        if (!(0 < level && level <= 100)) return err_float(why, why_n, "double-crack level", "in (0, 100] %", level);
        out->n = 2;
        if (gf_table3_crack(g, level, tooth, DEFAULT_CRACK_INCLINATION_RAD, &out->faults[0], why, why_n) ||
            gf_table3_crack(g, level, (tooth + 2) % g->teeth, DEFAULT_CRACK_INCLINATION_RAD, &out->faults[1], why,
                            why_n))
            return 1;
        return gf_validate(out, pair, why, why_n);
    }
    {   /* pitting */
        int ok = level == floor(level), i;
        if (ok) {
            ok = 0;
            for (i = 0; i < N_PITTING_LEVELS; i++) ok |= level == (double)PITTING_LEVELS_PCT[i];
        }
        if (!ok) return err_float(why, why_n, "pitting level", "one of " PITTING_LEVELS_TEXT " %", level);
        out->n = 1;
        if (gf_seed_pitting(g, (int)level, tooth, &out->faults[0], why, why_n)) return 1;
        return gf_validate(out, pair, why, why_n);
    }
}
