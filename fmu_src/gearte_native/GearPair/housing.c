/* The housing accelerometer chain (see housing.h): gearte_physics/housing.py in C99, the same
 * formulas in the same order and the same refusals. The constants are generated from the Python
 * (housing_constants.h); Python's text rules (str.strip/split on Unicode spaces, repr, format 'g') are
 * pytext.c's. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "housing.h"
#include "housing_constants.h"
#include "pytext.h"

#define TWO_PI (2.0 * 3.141592653589793)

#if MAX_MODES != HC_MAX_MODES
#error "housing.MAX_MODES changed: update HC_MAX_MODES in housing.h"
#endif

static int finite(double x) { return x - x == 0.0; }

int hc_default_modes(hc_mode *modes) {
    int r, k;
    for (r = 0; r < N_DEFAULT_MODES; r++) {
        modes[r].frequency_Hz = DEFAULT_MODES[r][0];
        modes[r].damping_ratio = DEFAULT_MODES[r][1];
        modes[r].modal_mass_kg = DEFAULT_MODES[r][2];
        for (k = 0; k < 4; k++) modes[r].participation[k] = DEFAULT_MODES[r][3 + k];
        modes[r].sensor_participation = DEFAULT_MODES[r][7];
    }
    return N_DEFAULT_MODES;
}

void hc_echo_text(const char *text, char *out, size_t n) {
    if (text == NULL) {
        snprintf(out, n, "None");
        return;
    }
    pt_echo_text(text, strlen(text), ECHO_CHARS, out, n);
}

/* ---- the text form ---------------------------------------------------------------------------------- */
/* str.strip(): the span [*a, *b) of cp without Python's spaces at either end */
static void strip_span(const uint32_t *cp, size_t *a, size_t *b) {
    while (*a < *b && pt_isspace(cp[*a])) (*a)++;
    while (*b > *a && pt_isspace(cp[*b - 1])) (*b)--;
}

static int is_digit(uint32_t c) { return c >= '0' && c <= '9'; }

/* housing._NUMBER.fullmatch: [+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)? */
static int plain_number(const uint32_t *cp, size_t n) {
    size_t i = 0, d;
    if (i < n && (cp[i] == '+' || cp[i] == '-')) i++;
    if (i < n && is_digit(cp[i])) {
        while (i < n && is_digit(cp[i])) i++;
        if (i < n && cp[i] == '.') {
            i++;
            while (i < n && is_digit(cp[i])) i++;
        }
    } else if (i < n && cp[i] == '.') {
        i++;
        for (d = i; i < n && is_digit(cp[i]); i++) {
        }
        if (i == d) return 0;
    } else {
        return 0;
    }
    if (i < n && (cp[i] == 'e' || cp[i] == 'E')) {
        i++;
        if (i < n && (cp[i] == '+' || cp[i] == '-')) i++;
        for (d = i; i < n && is_digit(cp[i]); i++) {
        }
        if (i == d) return 0;
    }
    return i == n;
}

/* the field a token's name (before '=') is (str.lower() then MODE_FIELDS), or -1 */
static int field_index(const uint32_t *cp, size_t n) {
    int f;
    size_t i;
    for (f = 0; f < N_MODE_FIELDS; f++) {
        const char *w = MODE_FIELD_NAMES[f];
        if (strlen(w) != n) continue;
        for (i = 0; i < n; i++) {
            uint32_t c = cp[i];
            if (c >= 'A' && c <= 'Z') c = c - 'A' + 'a'; /* (no other character lowers into these names) */
            if (c != (uint32_t)(unsigned char)w[i]) break;
        }
        if (i == n) return f;
    }
    return -1;
}

typedef struct {
    const uint32_t *cp;
    char *ascii; /* room for the whole text: a number's characters */
    char *why;
    size_t why_n;
    char where[48];
} parse_ctx;

static int refuse_echo(parse_ctx *x, const char *before, size_t a, size_t b, const char *after) {
    char echo[HC_MSG_SIZE];
    pt_echo_cp(x->cp + a, b - a, ECHO_CHARS, echo, sizeof echo);
    snprintf(x->why, x->why_n, "%s%s%s", before, echo, after);
    return 1;
}

/* one mode's text cp[a, b) (stripped, not empty) */
static int parse_mode(parse_ctx *x, size_t a, size_t b, hc_mode *mode) {
    const uint32_t *cp = x->cp;
    double got[N_MODE_FIELDS][4];
    int have[N_MODE_FIELDS] = {0}, f, k, n_want, n_items;
    char head[HC_MSG_SIZE];
    size_t i = a;
    while (i < b) {
        size_t t0, t1, eq, v0, s, e;
        while (i < b && pt_isspace(cp[i])) i++;
        if (i >= b) break;
        t0 = i;
        while (i < b && !pt_isspace(cp[i])) i++;
        t1 = i;
        for (eq = t0; eq < t1 && cp[eq] != '='; eq++) {
        }
        f = eq < t1 ? field_index(cp + t0, eq - t0) : -1;
        if (f < 0) {
            snprintf(head, sizeof head, "%s: ", x->where);
            {
                char tail[HC_MSG_SIZE];
                snprintf(tail, sizeof tail, " is not a field; the fields are %s (%s)", MODE_FIELDS_TEXT, MODES_GRAMMAR);
                return refuse_echo(x, head, t0, t1, tail);
            }
        }
        if (have[f]) {
            snprintf(x->why, x->why_n, "%s: field %s is given twice", x->where, MODE_FIELD_NAMES[f]);
            return 1;
        }
        v0 = eq + 1;
        n_want = strcmp(MODE_FIELD_NAMES[f], "seats") == 0 ? 4 : 1;
        n_items = 1;
        for (s = v0; s < t1; s++) n_items += cp[s] == ',';
        if (n_items != n_want) {
            snprintf(head, sizeof head, "%s: %s must be %d number%s in %s, got ", x->where, MODE_FIELD_NAMES[f], n_want,
                     n_want > 1 ? "s separated by commas" : "", MODE_FIELD_RANGE_TEXT[f]);
            return refuse_echo(x, head, v0, t1, "");
        }
        for (k = 0, s = v0; k < n_items; k++, s = e + 1) {
            double v = NAN;
            for (e = s; e < t1 && cp[e] != ','; e++) {
            }
            if (plain_number(cp + s, e - s)) {
                size_t j;
                for (j = s; j < e; j++) x->ascii[j - s] = (char)cp[j];
                x->ascii[e - s] = '\0';
                v = pt_strtod_ascii(x->ascii);
            }
            if (!(finite(v) && MODE_FIELD_LO[f] <= v && v <= MODE_FIELD_HI[f])) {
                snprintf(head, sizeof head, "%s: %s must be in %s (a plain decimal number), got ", x->where,
                         MODE_FIELD_NAMES[f], MODE_FIELD_RANGE_TEXT[f]);
                return refuse_echo(x, head, s, e, "");
            }
            got[f][k] = v;
        }
        have[f] = 1;
    }
    {
        char missing[200] = "";
        for (f = 0; f < N_MODE_FIELDS; f++)
            if (!have[f]) {
                size_t m = strlen(missing);
                snprintf(missing + m, sizeof missing - m, "%s%s", m ? ", " : "", MODE_FIELD_NAMES[f]);
            }
        if (missing[0]) {
            snprintf(x->why, x->why_n, "%s: missing %s (%s)", x->where, missing, MODES_GRAMMAR);
            return 1;
        }
    }
    /* MODE_FIELDS order: f, zeta, m, seats, sensor */
    if (!(got[3][0] != 0.0 || got[3][1] != 0.0 || got[3][2] != 0.0 || got[3][3] != 0.0) || got[4][0] == 0.0) {
        snprintf(x->why, x->why_n,
                 "%s: a mode with seats all 0 or sensor 0 is neither driven nor seen; seats must have a non-zero value "
                 "and sensor must not be 0",
                 x->where);
        return 1;
    }
    mode->frequency_Hz = got[0][0];
    mode->damping_ratio = got[1][0];
    mode->modal_mass_kg = got[2][0];
    for (k = 0; k < 4; k++) mode->participation[k] = got[3][k];
    mode->sensor_participation = got[4][0];
    return 0;
}

int hc_parse_modes(const char *text, hc_mode *modes, int *n_modes, char *why, size_t why_n) {
    size_t len, ncp, a, b, i, n_parts, last_a, part;
    uint32_t *cp;
    int valid, rc = 0;
    parse_ctx x;
    if (why_n) why[0] = '\0';
    *n_modes = 0;
    if (text == NULL) {
        snprintf(why, why_n, "housing_modes must be text (%s), got None", MODES_GRAMMAR);
        return 1;
    }
    len = strlen(text);
    cp = (uint32_t *)malloc((len + 1) * sizeof *cp);
    x.ascii = (char *)malloc(len + 1);
    if (cp == NULL || x.ascii == NULL) {
        free(cp);
        free(x.ascii);
        snprintf(why, why_n, "housing_modes: out of memory reading a text of %lu bytes", (unsigned long)len);
        return 1;
    }
    ncp = pt_utf8_decode(text, len, cp, &valid);
    x.cp = cp;
    x.why = why;
    x.why_n = why_n;
    if (!valid) { /* (Python never sees such a text) */
        char echo[HC_MSG_SIZE];
        pt_echo_cp(cp, ncp, ECHO_CHARS, echo, sizeof echo);
        snprintf(why, why_n, "housing_modes must be UTF-8 text (%s), got %s", MODES_GRAMMAR, echo);
        rc = 1;
        goto done;
    }
    a = 0;
    b = ncp;
    strip_span(cp, &a, &b);
    if (a == b) {
        *n_modes = hc_default_modes(modes);
        goto done;
    }
    /* parts = [p.strip() for p in text.split(";")], the last one dropped if empty */
    n_parts = 1;
    last_a = 0;
    for (i = 0; i < ncp; i++)
        if (cp[i] == ';') {
            n_parts++;
            last_a = i + 1;
        }
    a = last_a;
    b = ncp;
    strip_span(cp, &a, &b);
    if (a == b) n_parts--;
    if (!(1 <= n_parts && n_parts <= MAX_MODES)) {
        snprintf(why, why_n, "housing_modes: 1 to %d modes separated by ';', got %lu", MAX_MODES, (unsigned long)n_parts);
        rc = 1;
        goto done;
    }
    for (part = 0, i = 0; part < n_parts; part++) {
        a = i;
        while (i < ncp && cp[i] != ';') i++;
        b = i++;
        strip_span(cp, &a, &b);
        snprintf(x.where, sizeof x.where, "housing_modes: mode %lu", (unsigned long)(part + 1));
        if (a == b) {
            snprintf(why, why_n, "%s is empty (two ';' in a row?); each mode is %s", x.where, MODES_GRAMMAR_EACH);
            rc = 1;
            goto done;
        }
        if (parse_mode(&x, a, b, &modes[part])) {
            rc = 1;
            goto done;
        }
    }
    *n_modes = (int)n_parts;
done:
    free(cp);
    free(x.ascii);
    if (rc) *n_modes = 0;
    return rc;
}

/* ---- the seat stiffness bound ------------------------------------------------------------------------ */
/* math.fsum: the correctly rounded sum (Shewchuk's partials, as CPython's msum) of n finite values */
static double fsum(const double *v, int n) {
    double partials[HC_MAX_MODES + 2], x, y, t, hi, yr, lo = 0.0;
    int np = 0, i, j, k;
    for (k = 0; k < n; k++) {
        x = v[k];
        if (!finite(x)) { /* (not from parsed modes; the plain sum) */
            double s = 0.0;
            for (i = 0; i < n; i++) s += v[i];
            return s;
        }
        for (i = j = 0; j < np; j++) {
            y = partials[j];
            if (fabs(x) < fabs(y)) {
                t = x;
                x = y;
                y = t;
            }
            hi = x + y;
            lo = y - (hi - x);
            if (lo != 0.0) partials[i++] = lo;
            x = hi;
        }
        np = i;
        partials[np++] = x;
    }
    hi = 0.0;
    if (np > 0) {
        hi = partials[--np];
        while (np > 0) {
            x = hi;
            y = partials[--np];
            hi = x + y;
            yr = hi - x;
            lo = y - yr;
            if (lo != 0.0) break;
        }
        if (np > 0 && ((lo < 0.0 && partials[np - 1] < 0.0) || (lo > 0.0 && partials[np - 1] > 0.0))) {
            y = lo * 2.0;
            x = hi + y;
            yr = x - hi;
            if (y == yr) hi = x;
        }
    }
    return hi;
}

int hc_seat_stiffness_problem(const hc_mode *modes, int n_modes, double kp, double kg, const char *what, char *why,
                              size_t why_n) {
    static const char *const seat_names[4] = {"x_p", "y_p", "x_g", "y_g"};
    const double kb[4] = {kp, kp, kg, kg};
    double parts[HC_MAX_MODES];
    int i, r, n = n_modes < 0 ? 0 : (n_modes > HC_MAX_MODES ? HC_MAX_MODES : n_modes);
    if (why_n) why[0] = '\0';
    for (i = 0; i < 4; i++) {
        double c, bound;
        for (r = 0; r < n; r++) {
            double w = TWO_PI * modes[r].frequency_Hz;
            parts[r] = pow(modes[r].participation[i], 2.0) / (modes[r].modal_mass_kg * pow(w, 2.0));
        }
        c = fsum(parts, n);
        bound = MIN_SEAT_TO_BEARING_STIFFNESS * kb[i];
        if (c > 0.0 && !(1.0 / c >= bound)) {
            char s1[48], s2[48], s3[48];
            int best = 0;
            for (r = 1; r < n; r++)
                if (parts[r] > parts[best]) best = r; /* max(): the first largest */
            pt_format_g(1.0 / c, 3, s1, sizeof s1);
            pt_format_g(kb[i], 3, s2, sizeof s2);
            pt_format_g(bound, 3, s3, sizeof s3);
            snprintf(why, why_n,
                     "%s: the bearing seat along %s has a static stiffness sum_r m_r w_r^2 / phi_r^2 (in series) of %s "
                     "N/m, below %s x its bearing's %s N/m = %s N/m (mode %d gives %.0f %% of the seat's compliance: "
                     "raise its m or f, or lower its seats values)",
                     what, seat_names[i], s1, MIN_SEAT_TO_BEARING_STIFFNESS_TEXT, s2, s3, best + 1,
                     nearbyint(100.0 * parts[best] / c)); /* (.0f: half to even, as Python's format) */
            return 1;
        }
    }
    return 0;
}

/* ---- the chain ----------------------------------------------------------------------------------------- */
void hc_chain_init(hc_chain *c, const hc_mode *modes, int n_modes, int coupling) {
    int r;
    memset(c, 0, sizeof *c);
    c->n_modes = n_modes;
    for (r = 0; r < n_modes && r < HC_MAX_MODES; r++) c->modes[r] = modes[r];
    c->sensor_resonance_Hz = CHAIN_DEFAULT_SENSOR_RESONANCE_HZ;
    c->sensor_damping_ratio = CHAIN_DEFAULT_SENSOR_DAMPING_RATIO;
    c->sensitivity_V_per_m_s2 = CHAIN_DEFAULT_SENSITIVITY_V_PER_M_S2;
    c->aa_kind = CHAIN_DEFAULT_AA_KIND_IS_ELLIPTIC ? HC_ELLIPTIC : HC_BUTTERWORTH;
    c->aa_order = CHAIN_DEFAULT_AA_ORDER;
    c->aa_passband_Hz = CHAIN_DEFAULT_AA_PASSBAND_HZ;
    c->aa_ripple_dB = CHAIN_DEFAULT_AA_RIPPLE_DB;
    c->aa_stopband_dB = CHAIN_DEFAULT_AA_STOPBAND_DB;
    c->sample_rate_Hz = CHAIN_DEFAULT_SAMPLE_RATE_HZ;
    c->coupling = coupling;
}

/* _check: f"{name} must be {allowed}, got {value!r}" */
static int refuse_float(char *why, size_t n, const char *name, const char *allowed, double v) {
    char r[48];
    pt_float_repr(v, r, sizeof r);
    snprintf(why, n, "%s must be %s, got %s", name, allowed, r);
    return 1;
}

static int refuse_int(char *why, size_t n, const char *name, const char *allowed, int v) {
    snprintf(why, n, "%s must be %s, got %d", name, allowed, v);
    return 1;
}

/* HousingMode.__post_init__ */
static int check_mode(const hc_mode *m, char *why, size_t n) {
    int k;
    if (!(finite(m->frequency_Hz) && m->frequency_Hz > 0))
        return refuse_float(why, n, "frequency_Hz", "> 0 Hz", m->frequency_Hz);
    if (!(0 < m->damping_ratio && m->damping_ratio < 1))
        return refuse_float(why, n, "damping_ratio", "in (0, 1)", m->damping_ratio);
    if (!(finite(m->modal_mass_kg) && m->modal_mass_kg > 0))
        return refuse_float(why, n, "modal_mass_kg", "> 0 kg", m->modal_mass_kg);
    for (k = 0; k < 4; k++)
        if (!finite(m->participation[k])) {
            char r[4][48];
            for (k = 0; k < 4; k++) pt_float_repr(m->participation[k], r[k], sizeof r[k]);
            snprintf(why, n, "participation must be 4 finite numbers (F_bx_p, F_by_p, F_bx_g, F_by_g), got (%s, %s, %s, %s)",
                     r[0], r[1], r[2], r[3]);
            return 1;
        }
    if (!finite(m->sensor_participation))
        return refuse_float(why, n, "sensor_participation", "finite", m->sensor_participation);
    return 0;
}

int hc_chain_check(const hc_chain *c, char *why, size_t n) {
    int r;
    char allowed[96], half[48];
    if (n) why[0] = '\0';
    if (c->n_modes < 1) {
        snprintf(why, n, "modes must be a non-empty tuple of HousingMode, got ()");
        return 1;
    }
    if (c->n_modes > HC_MAX_MODES) return refuse_int(why, n, "modes", "at most 8 modes (native build)", c->n_modes);
    for (r = 0; r < c->n_modes; r++)
        if (check_mode(&c->modes[r], why, n)) return 1;
    if (!(1e3 <= c->sensor_resonance_Hz && c->sensor_resonance_Hz <= 1e6))
        return refuse_float(why, n, "sensor_resonance_Hz", "in [1e3, 1e6] Hz", c->sensor_resonance_Hz);
    if (!(0 < c->sensor_damping_ratio && c->sensor_damping_ratio < 1))
        return refuse_float(why, n, "sensor_damping_ratio", "in (0, 1)", c->sensor_damping_ratio);
    if (!(c->sensitivity_V_per_m_s2 > 0))
        return refuse_float(why, n, "sensitivity_V_per_m_s2", "> 0 V/(m/s^2)", c->sensitivity_V_per_m_s2);
    if (c->aa_kind != HC_ELLIPTIC && c->aa_kind != HC_BUTTERWORTH)
        return refuse_int(why, n, "aa_kind", "'elliptic' or 'butterworth' (HC_ELLIPTIC, HC_BUTTERWORTH)", c->aa_kind);
    if (!(4 <= c->aa_order && c->aa_order <= HC_MAX_AA_ORDER))
        return refuse_int(why, n, "aa_order", "an integer in 4..8", c->aa_order);
    if (!(finite(c->sample_rate_Hz) && c->sample_rate_Hz > 0))
        return refuse_float(why, n, "sample_rate_Hz", "> 0 Hz", c->sample_rate_Hz);
    if (!(0 < c->aa_passband_Hz && c->aa_passband_Hz < c->sample_rate_Hz / 2)) {
        pt_format_g(c->sample_rate_Hz / 2, 6, half, sizeof half);
        snprintf(allowed, sizeof allowed, "in (0, %s) Hz (below the sampling Nyquist)", half);
        return refuse_float(why, n, "aa_passband_Hz", allowed, c->aa_passband_Hz);
    }
    if (!(0 < c->aa_ripple_dB && c->aa_ripple_dB <= 3))
        return refuse_float(why, n, "aa_ripple_dB", "in (0, 3] dB", c->aa_ripple_dB);
    if (!(20 <= c->aa_stopband_dB && c->aa_stopband_dB <= 120))
        return refuse_float(why, n, "aa_stopband_dB", "in [20, 120] dB", c->aa_stopband_dB);
    if (c->coupling != HC_TWO_WAY && c->coupling != HC_ONE_WAY)
        return refuse_int(why, n, "coupling", "'two-way' or 'one-way' (HC_TWO_WAY = 1, HC_ONE_WAY = 2)", c->coupling);
    if (c->aa_kind == HC_ELLIPTIC && !(c->aa_ripple_dB == AA_ELLIPTIC_RIPPLE_DB && c->aa_stopband_dB == AA_ELLIPTIC_STOPBAND_DB)) {
        char r1[48], r2[48], c1[48], c2[48];
        pt_float_repr(c->aa_ripple_dB, r1, sizeof r1);
        pt_float_repr(c->aa_stopband_dB, r2, sizeof r2);
        pt_float_repr(AA_ELLIPTIC_RIPPLE_DB, c1, sizeof c1);
        pt_float_repr(AA_ELLIPTIC_STOPBAND_DB, c2, sizeof c2);
        snprintf(why, n, "aa_ripple_dB, aa_stopband_dB must be %s, %s for an elliptic filter in the native build (another "
                 "one is designed with scipy.signal, not natively), got %s, %s", c1, c2, r1, r2);
        return 1;
    }
    return 0;
}

/* a filter section in the scaled form: k = 1 (real pole) or 2 */
typedef struct {
    int k;
    double A[2][2], B[2], C[2], D;
} section;

static double cabs2(const double *z) { return hypot(z[0], z[1]); }

/* numpy's complex product and quotient (Smith's method as numpy's loops) */
static void cmul(const double *a, const double *b, double *out) {
    double r = a[0] * b[0] - a[1] * b[1], i = a[0] * b[1] + a[1] * b[0];
    out[0] = r;
    out[1] = i;
}

static void cdiv(const double *a, const double *b, double *out) {
    double ar = a[0], ai = a[1], br = b[0], bi = b[1], rat, scl;
    if (fabs(br) >= fabs(bi)) {
        rat = bi / br;
        scl = 1.0 / (br + bi * rat);
        out[0] = (ar + ai * rat) * scl;
        out[1] = (ai - ar * rat) * scl;
    } else {
        rat = br / bi;
        scl = 1.0 / (bi + br * rat);
        out[0] = (ar * rat + ai) * scl;
        out[1] = (ai * rat - ar) * scl;
    }
}

/* stable sort of n complex values by |x| (Python's sorted(key=abs)) */
static void sort_by_abs(double (*v)[2], int n) {
    int i, j;
    for (i = 1; i < n; i++) {
        double t[2];
        t[0] = v[i][0];
        t[1] = v[i][1];
        for (j = i; j > 0 && cabs2(v[j - 1]) > cabs2(t); j--) {
            v[j][0] = v[j - 1][0];
            v[j][1] = v[j - 1][1];
        }
        v[j][0] = t[0];
        v[j][1] = t[1];
    }
}

/* HousingChain.filter_zpk + _filter_sections: the sections, their number */
static int filter_sections(const hc_chain *c, section *sec) {
    const aa_prototype *proto = c->aa_kind == HC_ELLIPTIC ? &AA_ELLIPTIC[c->aa_order - 4] : &AA_BUTTERWORTH[c->aa_order - 4];
    double wo = TWO_PI * c->aa_passband_Hz, z[8][2] = {{0.0}}, p[8][2] = {{0.0}}, pc[8][2] = {{0.0}},
           zc[8][2] = {{0.0}}, pr[8] = {0.0}, k, dcs = 1.0, dct[2], num[2], den[2];
    int nz = proto->n_zeros, np = proto->order, npc = 0, nzc = 0, npr = 0, i, ns = 0;
    for (i = 0; i < nz; i++) { /* wo * z: (wo + 0j) (zr + zi j) */
        z[i][0] = wo * proto->zeros[i][0] - 0.0 * proto->zeros[i][1];
        z[i][1] = wo * proto->zeros[i][1] + 0.0 * proto->zeros[i][0];
    }
    for (i = 0; i < np; i++) {
        p[i][0] = wo * proto->poles[i][0] - 0.0 * proto->poles[i][1];
        p[i][1] = wo * proto->poles[i][1] + 0.0 * proto->poles[i][0];
    }
    k = proto->gain * pow(wo, (double)(np - nz));
    for (i = 0; i < np; i++) {
        if (p[i][1] > 1e-9 * cabs2(p[i])) {
            pc[npc][0] = p[i][0];
            pc[npc++][1] = p[i][1];
        }
        if (fabs(p[i][1]) <= 1e-9 * cabs2(p[i])) pr[npr++] = p[i][0];
    }
    for (i = 0; i < nz; i++)
        if (z[i][1] > 1e-9 * cabs2(z[i])) {
            zc[nzc][0] = z[i][0];
            zc[nzc++][1] = z[i][1];
        }
    sort_by_abs(pc, npc);
    sort_by_abs(zc, nzc);
    for (i = 0; i < npc; i++) {
        section *s = &sec[ns++];
        double w = cabs2(pc[i]), zeta = -pc[i][0] / w, b2, b1, b0, a1, a0, x1, dc;
        s->k = 2;
        s->A[0][0] = 0.0;
        s->A[0][1] = w;
        s->A[1][0] = -w;
        s->A[1][1] = -2.0 * zeta * w;
        s->B[0] = 0.0;
        s->B[1] = w;
        if (i < nzc) {
            b2 = 1.0, b1 = 0.0, b0 = pow(cabs2(zc[i]), 2.0);
        } else {
            b2 = 0.0, b1 = 0.0, b0 = pow(w, 2.0);
        }
        a1 = 2.0 * zeta * w;
        a0 = pow(w, 2.0);
        s->C[0] = (b0 - b2 * a0) / pow(w, 2.0);
        s->C[1] = (b1 - b2 * a1) / w;
        s->D = b2;
        /* C @ solve(-A, B) + D: the solve is [w / w, 0] (LAPACK's pivoted LU on [[0, -w], [w, 2 zeta w]]) */
        x1 = w / w;
        dc = (s->C[0] * x1 + s->C[1] * 0.0) + s->D;
        dcs = ns == 1 ? dc : dcs * dc;
    }
    for (i = 0; i < npr; i++) {
        section *s = &sec[ns++];
        double w = -pr[i], dc;
        s->k = 1;
        s->A[0][0] = -w;
        s->B[0] = w;
        s->C[0] = 1.0;
        s->D = 0.0;
        dc = 1.0 * (w / w) + 0.0;
        dcs = ns == 1 ? dc : dcs * dc;
    }
    /* dc_target = real(k prod(-z) / prod(-p)) (numpy's products in order) */
    if (nz) {
        double acc[2], t[2], kk[2];
        acc[0] = -z[0][0];
        acc[1] = -z[0][1];
        for (i = 1; i < nz; i++) {
            t[0] = -z[i][0];
            t[1] = -z[i][1];
            cmul(acc, t, acc);
        }
        kk[0] = k;
        kk[1] = 0.0;
        cmul(kk, acc, num);
    } else {
        num[0] = k;
        num[1] = 0.0;
    }
    den[0] = -p[0][0];
    den[1] = -p[0][1];
    for (i = 1; i < np; i++) {
        double t[2];
        t[0] = -p[i][0];
        t[1] = -p[i][1];
        cmul(den, t, den);
    }
    cdiv(num, den, dct);
    {
        double g = dct[0] / dcs;
        sec[0].C[0] = sec[0].C[0] * g;
        if (sec[0].k == 2) sec[0].C[1] = sec[0].C[1] * g;
        sec[0].D = sec[0].D * g;
    }
    return ns;
}

#define AT(M, i, j) (M)[(size_t)(i) * (size_t)n + (size_t)(j)]

int hc_build(const hc_chain *c, hc_matrices *out, char *why, size_t why_n) {
    int M, n, r, i, j, q, s0, ns;
    double Ch[HC_MAX_STATES], Dh[4] = {0.0, 0.0, 0.0, 0.0}, col[HC_MAX_STATES], o[HC_MAX_STATES], ws, zs;
    section sec[HC_MAX_AA_ORDER];
    if (hc_chain_check(c, why, why_n)) return 1;
    M = c->n_modes;
    n = 2 * M + 2 + c->aa_order;
    memset(out, 0, sizeof *out);
    out->n = n;
    out->n_out = 1;
    out->two_way = c->coupling == HC_TWO_WAY;
    for (j = 0; j < n; j++) Ch[j] = 0.0;
    /* housing modes, and the housing acceleration at the sensor a_h = Ch x + Dh u */
    for (r = 0; r < M; r++) {
        const hc_mode *m = &c->modes[r];
        double w = TWO_PI * m->frequency_Hz, z = m->damping_ratio, phi[4], psi = m->sensor_participation;
        i = 2 * r;
        AT(out->A, i, i) = 0.0;
        AT(out->A, i, i + 1) = w;
        AT(out->A, i + 1, i) = -w;
        AT(out->A, i + 1, i + 1) = -2.0 * z * w;
        for (q = 0; q < 4; q++) {
            phi[q] = m->participation[q] / m->modal_mass_kg;
            out->B[(size_t)(i + 1) * 4 + (size_t)q] = phi[q];
        }
        Ch[i] = Ch[i] + psi * AT(out->A, i + 1, i); /* psi_r q_r'' (state part) */
        Ch[i + 1] = Ch[i + 1] + psi * AT(out->A, i + 1, i + 1);
        for (q = 0; q < 4; q++) Dh[q] = Dh[q] + psi * phi[q]; /* psi_r q_r'' (direct part) */
    }
    /* accelerometer: y_s'' + 2 zs ws y_s' + ws^2 y_s = ws^2 a_h, states [y_s, y_s'/ws] */
    s0 = 2 * M;
    ws = TWO_PI * c->sensor_resonance_Hz;
    zs = c->sensor_damping_ratio;
    AT(out->A, s0, s0) = 0.0;
    AT(out->A, s0, s0 + 1) = ws;
    AT(out->A, s0 + 1, s0) = -ws;
    AT(out->A, s0 + 1, s0 + 1) = -2.0 * zs * ws;
    for (j = 0; j < n; j++) AT(out->A, s0 + 1, j) = AT(out->A, s0 + 1, j) + ws * Ch[j];
    for (q = 0; q < 4; q++) out->B[(size_t)(s0 + 1) * 4 + (size_t)q] = ws * Dh[q];
    /* anti-aliasing filter sections, input y_s = x[s0] */
    ns = filter_sections(c, sec);
    for (j = 0; j < n; j++) col[j] = 0.0;
    col[s0] = 1.0;
    i = s0 + 2;
    for (r = 0; r < ns; r++) {
        const section *s = &sec[r];
        int a, b;
        for (a = 0; a < s->k; a++)
            for (b = 0; b < s->k; b++) AT(out->A, i + a, i + b) = s->A[a][b];
        for (a = 0; a < s->k; a++)
            for (j = 0; j < n; j++) AT(out->A, i + a, j) = AT(out->A, i + a, j) + s->B[a] * col[j];
        for (j = 0; j < n; j++) o[j] = 0.0;
        for (a = 0; a < s->k; a++) o[i + a] = s->C[a];
        for (j = 0; j < n; j++) col[j] = o[j] + s->D * col[j];
        i += s->k;
    }
    for (j = 0; j < n; j++) out->C[j] = col[j];
    /* the seats (two-way): s = S_d x, s' = S_v x; the energy forms */
    for (r = 0; r < M; r++) {
        const hc_mode *m = &c->modes[r];
        double w = TWO_PI * m->frequency_Hz;
        if (out->two_way)
            for (q = 0; q < 4; q++) {
                AT(out->S, q, 2 * r) = m->participation[q] / w;
                AT(out->S, 4 + q, 2 * r + 1) = m->participation[q];
            }
        AT(out->M_h, 2 * r, 2 * r) = AT(out->M_h, 2 * r + 1, 2 * r + 1) = m->modal_mass_kg;
        AT(out->D_h, 2 * r + 1, 2 * r + 1) = 2.0 * m->damping_ratio * w * m->modal_mass_kg;
    }
    return 0;
}

void hc_gm_observer(const hc_matrices *m, GmParams *p) {
    p->n_obs = m->n;
    p->n_obs_out = m->n_out;
    p->obs_A = m->A;
    p->obs_B = m->B;
    p->obs_C = m->C;
    p->obs_S = m->two_way ? m->S : NULL;
}

int hc_from_fmu_parameters(const char *housing_modes, int housing, double k_bearing, hc_chain *out, char *why,
                           size_t why_n) {
    hc_mode modes[HC_MAX_MODES];
    int n_modes;
    char inner[HC_MSG_SIZE], echo[HC_MSG_SIZE], kb[48];
    if (why_n) why[0] = '\0';
    if (hc_parse_modes(housing_modes, modes, &n_modes, inner, sizeof inner)) {
        hc_echo_text(housing_modes, echo, sizeof echo);
        snprintf(why, why_n, "parameter housing_modes=%s is invalid%s: %s", echo,
                 housing ? "" : " (housing = 0 does not use it)", inner);
        return 1;
    }
    if (hc_seat_stiffness_problem(modes, n_modes, k_bearing, k_bearing, "housing_modes", inner, sizeof inner)) {
        pt_format_g(k_bearing, 3, kb, sizeof kb);
        snprintf(why, why_n, "parameter %s (k_bearing = %s N/m)", inner, kb);
        return 1;
    }
    if (housing < 0 || housing > 2) {
        snprintf(why, why_n, "parameter housing must be in [0, 2], got %d", housing);
        return 1;
    }
    hc_chain_init(out, modes, n_modes, housing == 2 ? HC_ONE_WAY : HC_TWO_WAY);
    return 0;
}
