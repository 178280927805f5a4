/* step_kernel.c: the fast path of gearte_physics.dynamics.GearPairSimulator.step in C99.
 *
 * The Python code is the definition; this file follows it operation by operation (same order of
 * floating-point operations, no contraction: build with -ffp-contract=off), so that the scalar
 * arithmetic is bit-identical and only the matrix-vector products (numpy's BLAS vs the loops below)
 * differ in their order of summation. What is ported (names of the Python originals):
 *
 *   gk_step       GearPairSimulator.step (_step_python, _substep): level selection (_near_gap's gap level
 *                 included), the excitation refresh per step and per substep (Stepper._refresh_excitation,
 *                 no energy booking, with MeshModel.slot_excitation, excitation_state,
 *                 pair_stiffness_slope, runout_terms, gap_terms / GapTable.local, CornerTable.at,
 *                 tip_relief.relief_terms; over a broken tooth's gap segment in every substep), the
 *                 CF4 substeps from the interpolated tables (a negative node index read from the
 *                 table's end, as numpy does), both contact checks (the linear one of _fast_contact
 *                 and contact.contact_ok), the lag bookkeeping, the divergence checks, and the careful
 *                 path (Stepper._substep_events in either direction of rotation: segment crossings,
 *                 contact events, segment_transition; the exact exponentials of Stepper._apply_taylor and
 *                 _boundary_step where a Taylor series is not accurate, expm.c's ge_expm_batch, and the
 *                 forward re-propagation of a backward Newton correction without taylor_ok). What it
 *                 leaves to the caller: tables with stiff modes (GK_CAREFUL), tables not built yet
 *                 (GK_TABLES), another h or direction (GK_SWITCH); see step_kernel.h.
 *   gk_outputs    GearPairSimulator.output_values (no stiff-mode projection: Python does that case).
 *
 * Safety: no double is cast to an integer unless it is finite and in range (index_of; C99 6.3.1.4
 * makes any other cast undefined), and both entries refuse a state the Python side could not have
 * made (GK_BADSTATE, the reason in S[GK_S_K]: bad_state) before they form any index from it. The
 * Python side validates restored states itself (GearPairSimulator.set_state); this is the kernel's
 * own guard, checked under -fsanitize=address,undefined by sanitize_check.sh.
 *
 * The Python side (gearte_physics/kernel.py) fills the two structs of step_kernel.h once per model and
 * per transition-table set; the per-simulator scalars travel in one double array S (layout GK_S_*).
 * Rebuild: build.sh here (README.md). The binary is stamped with the SHA-256 of step_kernel.h's bytes
 * followed by this file's, expm.h's and expm.c's.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "expm.h"
#include "step_kernel.h"

#ifndef GK_SOURCE_SHA256
#define GK_SOURCE_SHA256 "unstamped"
#endif

const char *gk_source_sha256(void) { return GK_SOURCE_SHA256; }

/* Counters of the event search, in a build with -DGK_COUNT_EVENTS only (a benchmark's instrumented
 * copy: global and not thread-safe; the shipped library has none): gk_event_counts() returns
 * [0] contact events located (a root bracketed), [1] trial advances of those searches, [2] Taylor
 * series of the interpolated matrix (taylor_series), [3] matrix-vector products (matvec_rows calls),
 * [4 + k] events located with k trial advances (k < 28; the last bin counts the rest). */
#ifdef GK_COUNT_EVENTS
#define GK_N_COUNTS 32
static int64_t gk_counts[GK_N_COUNTS];
int64_t *gk_event_counts(void) { return gk_counts; }
#define COUNT(k) (gk_counts[k]++)
#else
#define COUNT(k) ((void)0)
#endif

static volatile double py_two = 2.0;

/* Python's float % for a positive divisor */
static double py_mod(double x, double y)
{
    double m = fmod(x, y);
    if (m != 0.0) {
        if ((y < 0.0) != (m < 0.0))
            m += y;
    } else {
        m = copysign(0.0, y);
    }
    return m;
}

static int64_t py_imod(int64_t a, int64_t n)
{
    int64_t r = a % n;
    return r < 0 ? r + n : r;
}

/* (int64_t)x clamped to [lo, hi], lo for NaN: equal to the bare cast then clamped, for every finite
 * x, but never a cast of a non-finite or out-of-range double */
static int64_t index_of(double x, int64_t lo, int64_t hi)
{
    if (!(x > (double)lo))
        return lo;
    if (!(x < (double)hi))
        return hi;
    return (int64_t)x;
}

/* Stepper._cell */
static int64_t cell(const gk_tables *T, int64_t g, double base, double theta, double *w)
{
    double c = (theta - base - T->seg_start[g]) * T->seg_invdx[g];
    int64_t i = index_of(c, 0, T->seg_mmax[g] - 1);
    *w = c - (double)i;
    return T->seg_off[g] + i;
}

/* MeshModel.local_angle */
static double local_angle(const gk_model *M, int64_t g, double th)
{
    double a = M->seg_a[g];
    double pi = 3.141592653589793;
    return py_mod(th - (double)M->seg_n[g] * M->P - a + pi, 2.0 * pi) - pi + a;
}

/* MeshModel.pair_stiffness_slope: ks[2 j] = k, ks[2 j + 1] = dk/dphi */
static void pair_stiffness_slope(const gk_model *M, int64_t g, double phi, double *ks)
{
    int64_t o = M->node_off[g], m = M->node_off[g + 1] - o - 1;
    const double *x = M->node_phi + o;
    double c = (phi - x[0]) / (x[m] - x[0]) * (double)m;
    int64_t i = index_of(c, 0, m - 1);
    double w = c - (double)i;
    double dx = x[i + 1] - x[i];
    int64_t tot = M->node_off[M->n_seg];
    for (int j = 0; j < 4; j++) {
        if (!M->seg_slots[4 * g + j]) {
            ks[2 * j] = 0.0;
            ks[2 * j + 1] = 0.0;
            continue;
        }
        const double *k = M->slot_k + j * tot + o;
        ks[2 * j] = k[i] + w * (k[i + 1] - k[i]);
        ks[2 * j + 1] = (k[i + 1] - k[i]) / dx;
    }
}

/* CornerTable.at: side 0 leave, 1 enter */
static void corner_at(const gk_model *M, int side, double d, double *out)
{
    if (!(d > 0.0))        /* (NaN too) */
        d = 0.0;
    else if (d > M->corner_span)
        d = M->corner_span;
    int64_t i = index_of(d * M->corner_inv_dx + 0.5, 0, M->corner_n);
    int64_t nn = M->corner_n + 1;
    const double *G = M->corner + (3 * side) * nn, *G1 = G + nn, *G2 = G1 + nn;
    double t = d - (double)i * M->corner_dx;
    double g2 = G2[i];
    out[0] = G[i] + t * (G1[i] + 0.5 * t * g2);
    out[1] = G1[i] + t * g2;
    out[2] = g2;
}

/* GapTable.local (MeshModel.gap_terms): the broken tooth's gap on branch 1 (leave) or 2 (enter) at
 * stretch angle phi, (g, dg/dphi, d2g/dphi2) */
static void gap_local(const gk_model *M, int64_t branch, double phi, double *out)
{
    double d, s;
    if (branch == 1) {
        d = phi - M->gap_D;
        s = 1.0;
    } else {
        d = M->gap_P - phi;
        s = -1.0;
    }
    if (d <= 0.0)
        d = 0.0;
    else if (d > M->gap_W)
        d = M->gap_W;
    int64_t i = index_of(d * M->gap_inv_dx + 0.5, 0, M->gap_n);   /* (NaN: Python raises; bad_state) */
    int64_t nn = M->gap_n + 1;
    const double *G = M->gap + (branch == 1 ? 0 : 3) * nn, *G1 = G + nn, *G2 = G1 + nn;
    double t = d - (double)i * M->gap_dx;
    double g2 = G2[i];
    out[0] = G[i] + t * (G1[i] + 0.5 * t * g2);
    out[1] = s * (G1[i] + t * g2);
    out[2] = g2;
}

/* tip_relief.relief_terms: the relief's separation at pair age `age` (rad) and its two derivatives,
 * each relief's piece picked at `piece_age` (an age inside the segment evaluated) */
static void relief_terms(const gk_model *M, double age, double piece_age, double *out)
{
    double r = 0.0, dr = 0.0, d2r = 0.0;
    for (int64_t i = 0; i < M->n_relief; i++) {
        const double *t = M->relief + 4 * i;
        double a0 = t[0], q = t[1], c = t[2], par = t[3];
        double x = (age - a0) * q;
        double xp = (piece_age - a0) * q;
        if (xp <= 0.0)
            continue;
        if (xp >= 1.0) {
            r += c;
            continue;
        }
        if (par != 0.0) {
            r += c * x * x;
            dr += 2.0 * c * x * q;
            d2r += 2.0 * c * q * q;
        } else {
            r += c * x;
            dr += c * q;
        }
    }
    out[0] = r;
    out[1] = dr;
    out[2] = d2r;
}

/* MeshModel._relief_varies (seg_relief): a nominal drive pair of segment g inside a tip relief */
static int relief_varies(const gk_model *M, int64_t g)
{
    if (!M->n_relief)
        return 0;
    double mid = M->seg_a[g] + 0.5 * (M->seg_end[g] - M->seg_start[g]);
    for (int slot = 0; slot < 2; slot++) {
        if (!M->seg_slots[4 * g + slot] || (slot == 1 && M->seg_corner[g]))
            continue;
        for (int64_t i = 0; i < M->n_relief; i++) {
            const double *t = M->relief + 4 * i;
            double xp = (mid + (double)slot * M->P - t[0]) * t[1];
            if (0.0 < xp && xp < 1.0)
                return 1;
        }
    }
    return 0;
}

/* MeshModel.slot_excitation: drive[3 j..], back[3 j..], presence flags */
static void slot_excitation(const gk_model *M, int64_t g, int64_t cycle, double th, double om,
                            double alpha, double thg, double omg, double *drive, int *dpres,
                            double *back, int *bpres)
{
    double r0 = 0.0, r1 = 0.0, r2 = 0.0;
    if (M->has_runout) {   /* runout_terms */
        double ap = th + M->runout_ph_p, ag = thg + M->runout_ph_g;
        double ep = M->runout_p, eg = M->runout_g;
        double sp = sin(ap), cp = cos(ap), sg = sin(ag), cg = cos(ag);
        r0 = ep * sp + eg * sg;
        r1 = ep * cp * om + eg * cg * omg;
        /* Python's x ** 2 is libm's pow (a volatile exponent keeps gcc from folding it to x * x) */
        double two = py_two;
        r2 = -ep * sp * pow(om, two) - eg * sg * pow(omg, two);
    }
    double phi = local_angle(M, g, th);
    int corner = (int)M->seg_corner[g];
    double P = M->P;
    for (int slot = 0; slot < 4; slot++) {
        if (!M->seg_slots[4 * g + slot]) {
            dpres[slot] = 0;
            bpres[slot] = 0;
            continue;
        }
        double e0 = r0, e1 = r1, e2 = r2;
        if (M->n_err) {
            const double *a;
            double u;
            if (slot == 2) {
                a = M->err_coef + 8 * py_imod(cycle + 1, M->n_err);
                u = phi - P;
            } else if (slot == 3) {
                a = M->err_coef + 8 * py_imod(cycle - 1, M->n_err) + 4;
                u = phi + P;
            } else {
                a = M->err_coef + 8 * py_imod(cycle, M->n_err) + 4 * slot;
                u = phi;
            }
            double a0 = a[0], a1 = a[1], a2 = a[2], a3 = a[3];
            e0 += a0 + u * (a1 + u * (a2 + u * a3));
            double de = a1 + u * (2.0 * a2 + 3.0 * a3 * u);
            e1 += de * om;
            e2 += (2.0 * a2 + 6.0 * a3 * u) * om * om + de * alpha;
        }
        int nominal = slot == 0 || (slot == 1 && !corner);
        bpres[slot] = nominal;
        if (nominal) {
            back[3 * slot] = e0;
            back[3 * slot + 1] = e1;
            back[3 * slot + 2] = e2;
        }
        if (M->n_relief && !(slot == 0 && M->seg_gap[g])) {
            double q[3];
            double off = slot == 0 ? 0.0 : slot == 1 ? P : slot == 2 ? -P : P + P;
            /* the piece of the segment's interior (its middle), as MeshModel.slot_excitation */
            double mid = M->seg_a[g] + 0.5 * (M->seg_end[g] - M->seg_start[g]);
            relief_terms(M, phi + off, mid + off, q);
            e0 -= q[0];
            e1 -= q[1] * om;
            e2 -= q[2] * om * om + q[1] * alpha;
        }
        int have = 0;
        double gt[3];
        if (slot == 0 && M->seg_gap[g]) {   /* gap_terms: the same local angle as phi */
            gap_local(M, M->seg_gap[g], phi, gt);
            have = 1;
        } else if (slot == 2) {
            double c[3];
            corner_at(M, 1, M->P - phi, c);
            gt[0] = c[0]; gt[1] = -c[1]; gt[2] = c[2];
            have = 1;
        } else if (!nominal) {
            corner_at(M, 0, phi - M->D + (slot == 3 ? M->P : 0.0), gt);
            have = 1;
        }
        if (have) {
            e0 -= gt[0];
            e1 -= gt[1] * om;
            e2 -= gt[2] * om * om + gt[1] * alpha;
        }
        dpres[slot] = 1;
        drive[3 * slot] = e0;
        drive[3 * slot + 1] = e1;
        drive[3 * slot + 2] = e2;
    }
}

/* MeshModel.excitation_state */
static void excitation_state(const gk_model *M, int64_t config, double om, const double *drive,
                             const int *dpres, const double *back, const int *bpres,
                             const double *ks, double *E)
{
    E[0] = E[1] = E[2] = 0.0;
    if (config == FREE)
        return;
    double X = 0.0, X1 = 0.0, X2 = 0.0, K = 0.0, K1 = 0.0;
    double beta = M->beta, b = M->backlash;
    for (int slot = 0; slot < 4; slot++) {
        double ex0, ex1, ex2;
        if (config == BACK) {
            if (!bpres[slot])
                continue;
            ex0 = back[3 * slot] + b;
            ex1 = back[3 * slot + 1];
            ex2 = back[3 * slot + 2];
        } else {
            if (!(config & (1 << slot)) || !dpres[slot])
                continue;
            ex0 = drive[3 * slot];
            ex1 = drive[3 * slot + 1];
            ex2 = drive[3 * slot + 2];
        }
        double k = ks[2 * slot], dk = ks[2 * slot + 1];
        dk *= om;
        X += k * (ex0 + beta * ex1);
        X1 += dk * (ex0 + beta * ex1) + k * (ex1 + beta * ex2);
        X2 += 2.0 * dk * (ex1 + beta * ex2) + k * ex2;
        K += k;
        K1 += dk;
    }
    if (K <= 0.0)
        return;
    double q0 = X / K;
    double q1 = (X1 - q0 * K1) / K;
    double q2 = (X2 - 2.0 * q1 * K1) / K;
    double e1 = q1 - beta * q2;
    E[0] = q0 - beta * e1;
    E[1] = e1;
    E[2] = q2;
}

static double dot(const double *a, const double *z, int64_t n)
{
    double s = 0.0;
    for (int64_t j = 0; j < n; j++)
        s += a[j] * z[j];
    return s;
}

/* The matrix-vector products (matvec_rows, interp_apply, pair_matvec) sum each row in the order of
 * dot(): s = 0, then s += m[b] z[b] for b = 0, 1, ..., every product rounded before its addition (no
 * fused multiply-add: -ffp-contract=off, and pair_matvec's SSE2 form multiplies and adds separately).
 * Several rows' sums run side by side for the overlap; each is the scalar sum of its row, bit for bit.
 *
 * The tables' matrices (37 x 37 with the housing chain: 11 kB each; at grade 7 several configurations'
 * tables, far more than the cache holds) mostly come from memory, so matvec_rows asks for the rows a
 * block ahead (prefetch_rows), and matvec_rows and interp_apply keep their blocks narrow (8 and 4 rows:
 * few streams for the hardware prefetcher; wider SIMD blocks read more rows at once and are slower
 * there). The Taylor series' A is the kernel's own (interpolated once, multiplied up to 16 times, in
 * the cache): it is laid out in row pairs so that two rows' sums share one SSE2 register with no
 * shuffle (pair_layout_interp, pair_matvec; plain C where SSE2 is not there). */
#if defined(__GNUC__) && defined(__SSE2__)
#define GK_SSE2 1
#include <emmintrin.h>
#else
#define GK_SSE2 0
#endif

#define PREFETCH_AHEAD 8   /* rows a block ahead asked for in matvec_rows */

/* ask the cache for rows [from, to) of a matrix of `rows` rows and n columns (clipped to its rows) */
static void prefetch_rows(const double *M, int64_t from, int64_t to, int64_t rows, int64_t n)
{
#if defined(__GNUC__)
    if (to > rows)
        to = rows;
    if (from >= to)
        return;
    const char *c = (const char *)(M + from * n), *e = (const char *)(M + to * n);
    for (; c < e; c += 64)   /* (one per 64-byte cache line) */
        __builtin_prefetch(c, 0, 3);
#else
    (void)M;
    (void)from;
    (void)to;
    (void)rows;
    (void)n;
#endif
}

/* y[a] = sum_b P[a][b] z[b] for a < rows, each sum in the order of dot() (b = 0, 1, ...); eight rows
 * at a time so that their independent sums overlap (the values are those of dot) */
static void matvec_rows(const double *P, const double *z, double *y, int64_t rows, int64_t n)
{
    COUNT(3);
    int64_t a = 0;
    prefetch_rows(P, 0, PREFETCH_AHEAD, rows, n);
    for (; a + 8 <= rows; a += 8) {
        prefetch_rows(P, a + PREFETCH_AHEAD, a + PREFETCH_AHEAD + 8, rows, n);
        const double *p = P + a * n;
        double s[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        for (int64_t b = 0; b < n; b++) {
            double zb = z[b];
            s[0] += p[b] * zb;
            s[1] += p[n + b] * zb;
            s[2] += p[2 * n + b] * zb;
            s[3] += p[3 * n + b] * zb;
            s[4] += p[4 * n + b] * zb;
            s[5] += p[5 * n + b] * zb;
            s[6] += p[6 * n + b] * zb;
            s[7] += p[7 * n + b] * zb;
        }
        for (int q = 0; q < 8; q++)
            y[a + q] = s[q];
    }
    for (; a + 4 <= rows; a += 4) {
        const double *p0 = P + a * n, *p1 = p0 + n, *p2 = p1 + n, *p3 = p2 + n;
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
        for (int64_t b = 0; b < n; b++) {
            double zb = z[b];
            s0 += p0[b] * zb;
            s1 += p1[b] * zb;
            s2 += p2[b] * zb;
            s3 += p3[b] * zb;
        }
        y[a] = s0;
        y[a + 1] = s1;
        y[a + 2] = s2;
        y[a + 3] = s3;
    }
    for (; a < rows; a++)
        y[a] = dot(P + a * n, z, n);
}

/* A = A0 + w (A1 - A0) elementwise (n x n), written in row pairs: rows 2q, 2q + 1 at column b are
 * A2[2 q n + 2 b] and A2[2 q n + 2 b + 1]; an odd last row follows the pairs as a plain row */
static void pair_layout_interp(const double *A0, const double *A1, double w, double *A2, int64_t n)
{
    int64_t np = n / 2;
    for (int64_t q = 0; q < np; q++) {
        const double *a0 = A0 + 2 * q * n, *a1 = A1 + 2 * q * n;
        double *t = A2 + 2 * q * n;
        for (int64_t b = 0; b < n; b++) {
            t[2 * b] = a0[b] + w * (a1[b] - a0[b]);
            t[2 * b + 1] = a0[n + b] + w * (a1[n + b] - a0[n + b]);
        }
    }
    for (int64_t b = 2 * np * n; b < n * n; b++)
        A2[b] = A0[b] + w * (A1[b] - A0[b]);
}

#if GK_SSE2
/* y = A z for the row pairs q0 .. q0 + np - 1 (two rows' sums per register), and for the odd last row
 * as well if `odd` (a scalar sum in the same pass) */
__attribute__((always_inline)) static inline void pairs_sse2(const double *A2, const double *z, double *y, int64_t q0,
                                                              int64_t n, const int np, const int odd)
{
    __m128d acc[8];
    double s = 0.0;
    const double *t = A2 + 2 * q0 * n, *last = A2 + 2 * (n / 2) * n;
    for (int q = 0; q < np; q++)
        acc[q] = _mm_setzero_pd();
    for (int64_t b = 0; b < n; b++) {
        __m128d zb = _mm_set1_pd(z[b]);
        for (int q = 0; q < np; q++)
            acc[q] = _mm_add_pd(acc[q], _mm_mul_pd(_mm_loadu_pd(t + 2 * (q * n + b)), zb));
        if (odd)
            s += last[b] * z[b];
    }
    for (int q = 0; q < np; q++)
        _mm_storeu_pd(y + 2 * (q0 + q), acc[q]);
    if (odd)
        y[n - 1] = s;
}

/* pairs_sse2 for np = 0 .. 8 pairs (a compile-time count each: the sums stay in registers) */
static void pairs_block(const double *A2, const double *z, double *y, int64_t q0, int64_t n, int64_t np, int odd)
{
#define GK_PAIRS(k) (odd ? pairs_sse2(A2, z, y, q0, n, k, 1) : pairs_sse2(A2, z, y, q0, n, k, 0))
    switch (np) {
    case 0: if (odd) pairs_sse2(A2, z, y, q0, n, 0, 1); break;
    case 1: GK_PAIRS(1); break;
    case 2: GK_PAIRS(2); break;
    case 3: GK_PAIRS(3); break;
    case 4: GK_PAIRS(4); break;
    case 5: GK_PAIRS(5); break;
    case 6: GK_PAIRS(6); break;
    case 7: GK_PAIRS(7); break;
    default: GK_PAIRS(8); break;
    }
#undef GK_PAIRS
}
#endif

/* y = A z, A in pair_layout_interp's layout, each sum in the order of dot() */
static void pair_matvec(const double *A2, const double *z, double *y, int64_t n)
{
    int64_t np = n / 2, q = 0;
    int odd = (int)(n & 1);
#if GK_SSE2
    /* blocks of 8 pairs while more than 12 are left, the rest in two passes (9-12) or one (<= 8; with
     * the odd row): n = 37 is 8 + 5 + 5 pairs and the last row */
    for (; np - q > 12; q += 8)
        pairs_block(A2, z, y, q, n, 8, 0);
    if (np - q > 8) {
        int64_t h = (np - q) / 2;
        pairs_block(A2, z, y, q, n, h, 0);
        q += h;
    }
    pairs_block(A2, z, y, q, n, np - q, odd);
#else
    for (; q < np; q++) {
        const double *t = A2 + 2 * q * n;
        double s0 = 0.0, s1 = 0.0;
        for (int64_t b = 0; b < n; b++) {
            s0 += t[2 * b] * z[b];
            s1 += t[2 * b + 1] * z[b];
        }
        y[2 * q] = s0;
        y[2 * q + 1] = s1;
    }
    if (odd)
        y[n - 1] = dot(A2 + 2 * np * n, z, n);
#endif
}

/* out[a] = sum_k p[k] y[k n + a] for a < n, each sum in the order k = 0, 1, ... */
static void combine_powers(const double *p, const double *y, int64_t nk, int64_t n, double *out)
{
    int64_t a = 0;
    for (; a + 4 <= n; a += 4) {
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
        for (int64_t k = 0; k < nk; k++) {
            const double *yk = y + k * n + a;
            double pk = p[k];
            s0 += pk * yk[0];
            s1 += pk * yk[1];
            s2 += pk * yk[2];
            s3 += pk * yk[3];
        }
        out[a] = s0;
        out[a + 1] = s1;
        out[a + 2] = s2;
        out[a + 3] = s3;
    }
    for (; a < n; a++) {
        double s = 0.0;
        for (int64_t k = 0; k < nk; k++)
            s += p[k] * y[k * n + a];
        out[a] = s;
    }
}

/* Stepper._cycle, round(base / 2 pi) z1 + seg_n[g], reduced modulo n_err (all slot_excitation
 * uses it for: py_imod(cycle +- 1, n_err) is the same), so that no product can overflow */
static int64_t mesh_cycle(const gk_model *M, int64_t g, double base)
{
    if (!M->n_err)
        return 0;
    double r = base / M->two_pi;
    int64_t rev = fabs(r) < 4.0e15 ? (int64_t)llround(r) : 0;   /* (|base| <= theta_limit: bad_state) */
    return py_imod(py_imod(rev, M->n_err) * py_imod(M->z1, M->n_err) + M->seg_n[g], M->n_err);
}

/* Stepper._refresh_excitation(z, tab, book, fresh) without energy tracking. */
static void refresh_excitation(const gk_model *M, const gk_tables *T, double *z, double *S, int fresh)
{
    int64_t g = (int64_t)S[GK_S_G], n = M->n;
    double base = S[GK_S_BASE];
    int64_t cfg = (int64_t)S[GK_S_CONFIG];
    if (!M->has_sources) {
        S[GK_S_CLOCK] = 0.0;
        z[E0] = cfg == BACK ? M->backlash : 0.0;
        z[E1] = 0.0;
        z[E2] = 0.0;
        S[GK_S_EXC_ON] = 0.0;
        return;
    }
    S[GK_S_CLOCK] = 0.0;
    double th = z[TH], om = z[OM];
    double thg = (M->Rb1 * th - z[U]) / M->Rb2;
    double omg = (M->Rb1 * om - z[VU]) / M->Rb2;
    int64_t cyc = mesh_cycle(M, g, base);
    double ks[8];
    pair_stiffness_slope(M, g, local_angle(M, g, th), ks);
    double drive[12], back[12], E[3];
    int dpres[4], bpres[4];
    if (fresh) {
        slot_excitation(M, g, cyc, th, om, 0.0, thg, omg, drive, dpres, back, bpres);
        excitation_state(M, cfg, om, drive, dpres, back, bpres, ks, E);
        z[E0] = E[0];
        z[E1] = E[1];
        z[E2] = E[2];
    }
    double w;
    int64_t i = cell(T, g, base, th, &w);
    const double *Ar = T->A + (i * n + OM) * n;
    double a0 = dot(Ar, z, n), a1 = dot(Ar + n * n, z, n);
    double alpha = a0 + w * (a1 - a0);
    slot_excitation(M, g, cyc, th, om, alpha, thg, omg, drive, dpres, back, bpres);
    excitation_state(M, cfg, om, drive, dpres, back, bpres, ks, E);
    z[E0] = E[0];
    z[E1] = E[1];
    z[E2] = E[2];
    int b0 = bpres[0], b1 = bpres[1];
    double w0 = b0 ? ks[0] : 0.0, w1 = b1 ? ks[2] : 0.0;
    if (w0 + w1 <= 0.0) {
        w0 = 1.0;
        w1 = b1 ? 1.0 : 0.0;
    }
    double sw = w0 + w1, *bk = S + GK_S_EXC + 12;
    for (int q = 0; q < 3; q++) {
        if (!b0 && !b1)
            bk[q] = 0.0;
        else if (!b1)
            bk[q] = (w0 * back[q] + 0.0) / sw;
        else if (!b0)
            bk[q] = (w1 * back[3 + q] + 0.0) / sw;
        else
            bk[q] = (w0 * back[q] + w1 * back[3 + q]) / sw;
    }
    for (int j = 0; j < 4; j++) {
        S[GK_S_EXC_PRES + j] = dpres[j];
        for (int q = 0; q < 3; q++)
            S[GK_S_EXC + 3 * j + q] = dpres[j] ? drive[3 * j + q] : 0.0;
    }
    S[GK_S_EXC_ON] = 1.0;
}

/* contact.contact_ok */
static int contact_ok(const gk_model *M, const double *S, int64_t g, int64_t config, double dte,
                      double dted, double clock)
{
    double beta = M->beta, b0, b1, t = clock;
    int exc = S[GK_S_EXC_ON] != 0.0;
    if (!exc) {
        if (config == FULL)
            return dte + beta * dted >= 0.0;
        b0 = b1 = 0.0;
    } else {
        const double *eb = S + GK_S_EXC + 12;
        b0 = eb[0] + t * (eb[1] + 0.5 * t * eb[2]);
        b1 = eb[1] + t * eb[2];
    }
    double db = -(dte + b0) - M->backlash;
    double dbd = -(dted + b1);
    if (config == BACK)
        return db + beta * dbd >= 0.0;
    const int64_t *hk = M->seg_has_k + 4 * g, *pres = M->seg_slots + 4 * g;
    int loaded = 0;
    for (int j = 0; j < 4; j++) {
        double d, f;
        if (!exc) {
            if (!pres[j] || !hk[j])
                continue;
            d = dte;
            f = d + beta * dted;
        } else {
            if (S[GK_S_EXC_PRES + j] == 0.0 || !hk[j])
                continue;
            const double *ex = S + GK_S_EXC + 3 * j;
            d = dte + (ex[0] + t * (ex[1] + 0.5 * t * ex[2]));
            f = d + beta * (dted + (ex[1] + t * ex[2]));
        }
        if (config >> j & 1) {
            loaded = 1;
            if (f < 0.0)
                return 0;
        } else if (d > 0.0 && f > 0.0) {
            return 0;
        }
    }
    if (!loaded && db > 0.0 && db + beta * dbd > 0.0)
        return 0;
    return 1;
}

/* y = (P + w D) z (numpy: the matrix P + w D first, then its product with z), each sum in the order
 * of dot() (no prefetch here: measured no faster at grade 7, slower at grade 0) */
static void interp_apply(const double *P, const double *D, double w, const double *z, double *y, int64_t n)
{
    int64_t a = 0;
    for (; a + 4 <= n; a += 4) {
        const double *p0 = P + a * n, *p1 = p0 + n, *p2 = p1 + n, *p3 = p2 + n;
        const double *d0 = D + a * n, *d1 = d0 + n, *d2 = d1 + n, *d3 = d2 + n;
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
        for (int64_t b = 0; b < n; b++) {
            double zb = z[b];
            s0 += (p0[b] + w * d0[b]) * zb;
            s1 += (p1[b] + w * d1[b]) * zb;
            s2 += (p2[b] + w * d2[b]) * zb;
            s3 += (p3[b] + w * d3[b]) * zb;
        }
        y[a] = s0;
        y[a + 1] = s1;
        y[a + 2] = s2;
        y[a + 3] = s3;
    }
    for (; a < n; a++) {
        const double *p = P + a * n, *d = D + a * n;
        double s = 0.0;
        for (int64_t b = 0; b < n; b++)
            s += (p[b] + w * d[b]) * z[b];
        y[a] = s;
    }
}

/* Stepper._near_gap */
static int near_gap(const gk_model *M, int64_t g, double base, double th, double om, double h)
{
    if (M->seg_gap[g])
        return 1;
    int64_t n = M->n_seg;
    if (om > 0.0)
        return M->seg_gap[(g + 1) % n] && th + 1.05 * om * h + 2e-4 >= base + M->seg_end[g];
    if (om < 0.0)
        return M->seg_gap[g == 0 ? n - 1 : g - 1] && th + 1.05 * om * h - 2e-4 <= base + M->seg_start[g];
    return 0;
}

/* ================================================================================================
 * The careful path (stepping.Stepper._substep_events and what it calls), either direction, no stiff
 * modes, Taylor tables present. It runs on copies of the state and the scalars: where it meets what it
 * does not cover (tables of a configuration not yet built, tables with stiff modes or too stiff for a
 * Taylor series) it sets bail and the caller discards the copies, so that the substep is taken again
 * (after the tables are built) or by Python from the same state.
 * ================================================================================================ */

enum { SIDE_NONE, SIDE_END, SIDE_START, SIDE_FROM_START, SIDE_FROM_END };
#define N_LEVELS 7
#define RING_STEPS 20.0
#define NEWTON_TOL_S 1e-13
#define EVENT_TOL_S 1e-13
#define EVENT_PROBE_S (0.5 * EVENT_TOL_S)   /* stepping._EVENT_PROBE_S */
#define N_LEVELS 7

/* Memo of advance_generic from one start state: the trial advances of an event location (locate)
 * all start from the same state. The state after the binary pieces depends only on which levels were
 * taken (their durations add up in level order), so it is kept per set of levels (a 7-bit mask); the
 * node-stack products of the Taylor remainder per (set of levels, node), a few of them. Reusing them
 * is exact: the same inputs give the same values. */
#define MEMO_T 3
typedef struct {
    int valid;
    const gk_tables *T;
    int64_t g, lv0, n;
    double base;
    double z0[NMAX];
    uint8_t have[1 << N_LEVELS];
    double *pz;                     /* (1 << N_LEVELS) x n */
    int tvalid[MEMO_T], tnext;
    int64_t tmask[MEMO_T], ti[MEMO_T];
    double *ty;                     /* MEMO_T x 2 x (TSMAX n) */
} gen_memo;

typedef struct {
    const gk_model *M;
    const gk_tables *const *reg;   /* per configuration (0..15, 16 = BACK) the tables, or NULL */
    const gk_tables *T;            /* the current configuration's */
    double *S;
    int bail;                      /* 1: not covered (Python runs the substep), 2: tables needed */
    int64_t need_cfg, need_g;
    gen_memo *memo;
} careful;

static void vcopy(double *dst, const double *src, int64_t n)
{
    for (int64_t a = 0; a < n; a++)
        dst[a] = src[a];
}

/* y = P z for one n x n matrix */
static void matvec(const double *P, const double *z, double *y, int64_t n)
{
    matvec_rows(P, z, y, n, n);
}

/* out = y0 + w (y1 - y0), y_k = P[i + k] z (Python: y = P[i:i+2] @ z) */
static void interp2(const double *P, int64_t i, double w, const double *z, double *out, int64_t n)
{
    double y0[NMAX], y1[NMAX];
    matvec(P + i * n * n, z, y0, n);
    matvec(P + (i + 1) * n * n, z, y1, n);
    for (int64_t a = 0; a < n; a++)
        out[a] = y0[a] + w * (y1[a] - y0[a]);
}

static const gk_tables *tables_for(careful *c, int64_t config)
{
    const gk_tables *T = c->reg[config == BACK ? 16 : config];
    int64_t g = (int64_t)c->S[GK_S_G];
    if (T == NULL || !T->built[g]) {
        c->bail = 2;
        c->need_cfg = config;
        c->need_g = g;
        return c->T;
    }
    if (T->has_stiff) {
        c->bail = 1;
        return c->T;
    }
    return T;
}

static int64_t clip_cell(const gk_tables *T, int64_t g, double cc, int64_t *ii)
{
    int64_t i = index_of(cc, 0, T->seg_mmax[g] - 1);
    *ii = i;
    return T->seg_off[g] + i;
}

/* Stepper._apply_level */
static void apply_level(careful *c, const double *z, int64_t lv, double theta0, double om, double *out)
{
    const gk_tables *T = c->T;
    int64_t n = c->M->n, g = (int64_t)c->S[GK_S_G], i;
    double d = T->h / (double)(1 << lv);
    double invdx = T->seg_invdx[g];
    double c0 = (theta0 - c->S[GK_S_BASE] - T->seg_start[g]) * invdx;
    if (lv <= 1) {
        const double *Ph = T->phi[lv + 1];
        double cur[NMAX];
        vcopy(cur, z, n);
        const double fr[2] = {0.16666666666666666, 0.8333333333333334};
        for (int q = 0; q < 2; q++) {
            double cc = c0 + om * d * fr[q] * invdx;
            int64_t k = clip_cell(T, g, cc, &i);
            interp2(Ph, k, cc - (double)i, cur, out, n);
            vcopy(cur, out, n);
        }
        return;
    }
    double cc = c0 + 0.5 * om * d * invdx;
    int64_t k = clip_cell(T, g, cc, &i);
    interp2(T->phi[lv], k, cc - (double)i, z, out, n);
}

/* the node stacks' products yy0 = T[i] z, yy1 = T[i + 1] z (nt n rows each) */
static void taylor_products(const gk_tables *T, int64_t i, const double *z, int64_t n, double *yy0, double *yy1)
{
    int64_t rows = T->nt * n;
    const double *A0 = T->t_stack + i * rows * n, *A1 = A0 + rows * n;
    matvec_rows(A0, z, yy0, rows, n);
    matvec_rows(A1, z, yy1, rows, n);
}

/* sum_k (r/q)^k (yy0 + w (yy1 - yy0))_k */
static void taylor_finish(const gk_tables *T, const double *yy0, const double *yy1, double w, double r,
                          int64_t n, double *out)
{
    int64_t nt = T->nt, rows = nt * n;
    double y[TSMAX * NMAX];
    for (int64_t a = 0; a < rows; a++)
        y[a] = yy0[a] + w * (yy1[a] - yy0[a]);
    double x = r / T->quantum, p[TSMAX];
    for (int64_t k = 0; k < nt; k++)
        p[k] = pow(x, (double)k);
    combine_powers(p, y, nt, n, out);
}

#define TAYLOR_TOL 1e-13

/* out = exp(r A) z by the exact exponential in the model's state scaling (Stepper._apply_taylor's
 * "too stiff for a short series" branch, _boundary_step without taylor_ok):
 * E = expm_batch((A (1/s)[:, None] s[None, :]) r), out = (E s[:, None] (1/s)[None, :]) @ z */
static void expm_apply(careful *c, const double *A, double r, const double *z, double *out)
{
    const double *s = c->M->scale;
    int64_t n = c->M->n;
    if (s == NULL || n < 1) {   /* (a caller that gave no scaling: the careful substep goes back to it) */
        c->bail = 1;
        return;
    }
    double X[n * n], E[n * n], work[2 * n * n + n];   /* (C99 variable length: n <= NMAX) */
    for (int64_t i = 0; i < n; i++)
        for (int64_t j = 0; j < n; j++)
            X[i * n + j] = A[i * n + j] * (1.0 / s[i]) * s[j] * r;
    ge_expm_batch(X, 1, (int)n, E, work);
    for (int64_t i = 0; i < n; i++)
        for (int64_t j = 0; j < n; j++)
            X[i * n + j] = E[i * n + j] * s[i] * (1.0 / s[j]);
    matvec(X, z, out, n);
}

/* Stepper._apply_taylor without node stacks: exp(r A) z by its Taylor series, A interpolated at
 * theta_mid, the order from x = |r| omega_max; for x > 1 (too stiff for a short series) the exact
 * exponential */
static void taylor_series(careful *c, const double *z, double theta_mid, double r, double *out)
{
    const gk_tables *T = c->T;
    int64_t n = c->M->n, g = (int64_t)c->S[GK_S_G];
    COUNT(2);
    double w;
    int64_t i = cell(T, g, c->S[GK_S_BASE], theta_mid, &w);
    const double *A0 = T->A + i * n * n, *A1 = A0 + n * n;
    double A[n * n], t[NMAX], u[NMAX];   /* (C99 variable length: n <= NMAX) */
    double x = fabs(r) * T->omega_max;
    if (x > 1.0) {
        for (int64_t q = 0; q < n * n; q++)
            A[q] = A0[q] + w * (A1[q] - A0[q]);
        expm_apply(c, A, r, z, out);
        return;
    }
    pair_layout_interp(A0, A1, w, A, n);   /* (A in row pairs for pair_matvec) */
    int order = 1;
    double err = x * x / 2.0;
    while (err > TAYLOR_TOL && order < 16) {
        order += 1;
        err *= x / (order + 1);
    }
    vcopy(t, z, n);
    vcopy(out, z, n);
    for (int k = 1; k <= order; k++) {
        pair_matvec(A, t, u, n);
        double f = r / k;
        for (int64_t a = 0; a < n; a++) {
            t[a] = u[a] * f;
            out[a] = out[a] + t[a];
        }
    }
}

/* Stepper._apply_taylor with the node Taylor stacks: sum_k (r/q)^k M_k z, interpolated */
static void apply_taylor(careful *c, const double *z, double theta_mid, double r, double *out)
{
    const gk_tables *T = c->T;
    int64_t n = c->M->n, g = (int64_t)c->S[GK_S_G];
    if (T->t_stack == NULL) {
        taylor_series(c, z, theta_mid, r, out);
        return;
    }
    if (T->nt > TSMAX) {
        c->bail = 1;
        return;
    }
    double w;
    int64_t i = cell(T, g, c->S[GK_S_BASE], theta_mid, &w);
    double yy0[TSMAX * NMAX], yy1[TSMAX * NMAX];
    taylor_products(T, i, z, n, yy0, yy1);
    taylor_finish(T, yy0, yy1, w, r, n, out);
}

/* Stepper._boundary_step (no stiff modes: the lag update leaves lag_tau = 0): the boundary node's
 * Taylor table, or without taylor_ok the exact exponential of the boundary node's A */
static void boundary_step(careful *c, const double *z, int side_end, double r, double *out)
{
    const gk_tables *T = c->T;
    int64_t n = c->M->n, g = (int64_t)c->S[GK_S_G], nb = T->nb;
    c->S[GK_S_LAG_TAU] = 0.0;
    if (!T->taylor_ok) {
        int64_t i = side_end ? T->seg_off[g] + T->seg_mmax[g] : T->seg_off[g];
        expm_apply(c, T->A + i * n * n, r, z, out);
        return;
    }
    if (nb > TSMAX) {
        c->bail = 1;
        return;
    }
    const double *R = (const double *)(intptr_t)(side_end ? T->r_end[g] : T->r_start[g]);
    double y[TSMAX * NMAX];
    matvec_rows(R, z, y, nb * n, n);
    double x = r / T->quantum, p[TSMAX];
    for (int64_t k = 0; k < nb; k++)
        p[k] = pow(x, (double)k);
    combine_powers(p, y, nb, n, out);
}

/* Stepper._advance_generic (binary pieces from the tables, then a Taylor remainder), memoised */
static void advance_generic(careful *c, const double *z, double dt, int64_t lv0, double th0, double om0,
                            double *out)
{
    const gk_tables *T = c->T;
    int64_t n = c->M->n, g = (int64_t)c->S[GK_S_G];
    double base = c->S[GK_S_BASE];
    gen_memo *m = c->memo;
    int same = m->valid && m->T == T && m->g == g && m->base == base && m->lv0 == lv0;
    for (int64_t a = 0; same && a < n; a++)
        same = m->z0[a] == z[a];
    if (!same) {
        m->valid = 1;
        m->T = T;
        m->g = g;
        m->base = base;
        m->lv0 = lv0;
        vcopy(m->z0, z, n);
        for (int q = 0; q < (1 << N_LEVELS); q++)
            m->have[q] = 0;
        for (int q = 0; q < MEMO_T; q++)
            m->tvalid[q] = 0;
    }
    double t = 0.0, h = T->h;
    const double *cur = z;
    int64_t mask = 0;
    for (int64_t lv = lv0; lv < N_LEVELS; lv++) {
        double d = h / (double)(1 << lv);
        if (dt - t >= d * (1.0 - 1e-12)) {
            mask |= (int64_t)1 << lv;
            double *slot = m->pz + mask * n;
            if (!m->have[mask]) {
                apply_level(c, cur, lv, th0 + om0 * t, om0, slot);
                m->have[mask] = 1;
            }
            cur = slot;
            t += d;
        }
    }
    double r = dt - t;
    if (r > 1e-15) {
        if (T->t_stack == NULL) {
            taylor_series(c, cur, th0 + om0 * (t + 0.5 * r), r, out);
            return;
        }
        if (T->nt > TSMAX) {
            c->bail = 1;
            return;
        }
        double w;
        int64_t i = cell(T, g, base, th0 + om0 * (t + 0.5 * r), &w);
        int64_t rows = TSMAX * n;
        int e = -1;
        for (int q = 0; q < MEMO_T; q++)
            if (m->tvalid[q] && m->tmask[q] == mask && m->ti[q] == i)
                e = q;
        if (e < 0) {
            e = m->tnext;
            m->tnext = (m->tnext + 1) % MEMO_T;
            taylor_products(T, i, cur, n, m->ty + 2 * e * rows, m->ty + (2 * e + 1) * rows);
            m->tvalid[e] = 1;
            m->tmask[e] = mask;
            m->ti[e] = i;
        }
        taylor_finish(T, m->ty + 2 * e * rows, m->ty + (2 * e + 1) * rows, w, r, n, out);
        return;
    }
    vcopy(out, cur, n);
}

/* Stepper._advance */
static void advance(careful *c, const double *z, double dt, int64_t lv0, int side, double *out)
{
    const gk_tables *T = c->T;
    int64_t n = c->M->n, g = (int64_t)c->S[GK_S_G], i;
    double th0 = z[TH], om0 = z[OM], h = T->h, q = T->quantum;
    int64_t nq = index_of(dt / q, -((int64_t)1 << 52), (int64_t)1 << 52);
    double r = dt - (double)nq * q;
    if (side == SIDE_NONE || r > q) {
        advance_generic(c, z, dt, lv0, th0, om0, out);
        return;
    }
    double t = 0.0, cur[NMAX], tmp[NMAX];
    vcopy(cur, z, n);
    if ((side == SIDE_FROM_START || side == SIDE_FROM_END) && r > 1e-15) {
        boundary_step(c, cur, side == SIDE_FROM_END, r, tmp);
        vcopy(cur, tmp, n);
        t = r;
    }
    double invdx = T->seg_invdx[g];
    double c0 = (th0 - c->S[GK_S_BASE] - T->seg_start[g]) * invdx;
    double dci = om0 * invdx;
    for (int64_t lv = lv0; lv < N_LEVELS; lv++) {
        double d = h / (double)(1 << lv);
        if (dt - t >= d * (1.0 - 1e-12)) {
            if (lv <= 1) {
                const double fr[2] = {0.16666666666666666, 0.8333333333333334};
                for (int k = 0; k < 2; k++) {
                    double cc = c0 + dci * (t + d * fr[k]);
                    int64_t node = clip_cell(T, g, cc, &i);
                    interp2(T->phi[lv + 1], node, cc - (double)i, cur, tmp, n);
                    vcopy(cur, tmp, n);
                }
            } else {
                double cc = c0 + dci * (t + 0.5 * d);
                int64_t node = clip_cell(T, g, cc, &i);
                interp2(T->phi[lv], node, cc - (double)i, cur, tmp, n);
                vcopy(cur, tmp, n);
            }
            c->S[GK_S_LAG_TAU] = 0.0;    /* _lag_after without stiff modes */
            t += d;
        }
    }
    r = dt - t;
    if (r > 1e-15) {
        if (side == SIDE_END || side == SIDE_START)
            boundary_step(c, cur, side == SIDE_END, r, out);
        else
            apply_taylor(c, cur, th0 + om0 * (t + 0.5 * r), r, out);
        return;
    }
    vcopy(out, cur, n);
}

/* contact keys: 0..3 ("r", j), 4..7 ("e", j), 8 ("rb",), 9 ("eb",) */
static double neg_min(double a, double b) { return -(b < a ? b : a); }

/* Stepper._margins + contact.contact_margins: keys and values, returns the count */
static int margins(careful *c, const double *z, double clock, int *keys, double *vals)
{
    const gk_model *M = c->M;
    const double *S = c->S;
    int64_t g = (int64_t)S[GK_S_G], config = (int64_t)S[GK_S_CONFIG];
    double beta = M->beta, t = clock;
    double dte = z[U] + z[YP] - z[YG], dted = z[VU] + z[VYP] - z[VYG];
    double dr[4][2], bk[2];
    int have[4];
    int exc = S[GK_S_EXC_ON] != 0.0;
    for (int j = 0; j < 4; j++) {
        if (!exc) {
            have[j] = (int)M->seg_slots[4 * g + j];
            dr[j][0] = dr[j][1] = 0.0;
        } else {
            have[j] = S[GK_S_EXC_PRES + j] != 0.0;
            const double *ex = S + GK_S_EXC + 3 * j;
            dr[j][0] = ex[0] + t * (ex[1] + 0.5 * t * ex[2]);
            dr[j][1] = ex[1] + t * ex[2];
        }
    }
    if (!exc) {
        bk[0] = bk[1] = 0.0;
    } else {
        const double *eb = S + GK_S_EXC + 12;
        bk[0] = eb[0] + t * (eb[1] + 0.5 * t * eb[2]);
        bk[1] = eb[1] + t * eb[2];
    }
    double db = -(dte + bk[0]) - M->backlash;
    double dbd = -(dted + bk[1]);
    if (config == BACK) {
        keys[0] = 8;
        vals[0] = db + beta * dbd;
        return 1;
    }
    int m = 0, loaded = 0;
    for (int j = 0; j < 4; j++) {
        if (!have[j] || !M->seg_has_k[4 * g + j])
            continue;
        double d = dte + dr[j][0];
        double f = d + beta * (dted + dr[j][1]);
        if (config >> j & 1) {
            loaded = 1;
            keys[m] = j;
            vals[m++] = f;
        } else {
            keys[m] = 4 + j;
            vals[m++] = neg_min(d, f);
        }
    }
    if (!loaded) {
        keys[m] = 9;
        vals[m++] = neg_min(db, db + beta * dbd);
    }
    return m;
}

/* contact.contact_margin */
static double margin_of(careful *c, const double *z, double clock, int key)
{
    const gk_model *M = c->M;
    const double *S = c->S;
    int64_t g = (int64_t)S[GK_S_G], config = (int64_t)S[GK_S_CONFIG];
    double beta = M->beta, t = clock;
    double dte = z[U] + z[YP] - z[YG], dted = z[VU] + z[VYP] - z[VYG];
    int exc = S[GK_S_EXC_ON] != 0.0;
    if (key < 8) {
        if (config == BACK)
            return 0.0;
        int j = key & 3, rel = key < 4;
        if (rel != (int)(config >> j & 1) || !M->seg_has_k[4 * g + j])
            return 0.0;
        double d, f;
        if (!exc) {
            if (!M->seg_slots[4 * g + j])
                return 0.0;
            d = dte;
            f = d + beta * dted;
        } else {
            if (S[GK_S_EXC_PRES + j] == 0.0)
                return 0.0;
            const double *ex = S + GK_S_EXC + 3 * j;
            d = dte + (ex[0] + t * (ex[1] + 0.5 * t * ex[2]));
            f = d + beta * (dted + (ex[1] + t * ex[2]));
        }
        return rel ? f : neg_min(d, f);
    }
    double b0, b1;
    if (!exc) {
        b0 = b1 = 0.0;
    } else {
        const double *eb = S + GK_S_EXC + 12;
        b0 = eb[0] + t * (eb[1] + 0.5 * t * eb[2]);
        b1 = eb[1] + t * eb[2];
    }
    double db = -(dte + b0) - M->backlash;
    double dbd = -(dted + b1);
    if (key == 8)
        return config == BACK ? db + beta * dbd : 0.0;
    if (config == BACK)
        return 0.0;
    for (int j = 0; j < 4; j++)
        if ((config >> j & 1) && M->seg_has_k[4 * g + j] &&
            (!exc ? M->seg_slots[4 * g + j] != 0 : S[GK_S_EXC_PRES + j] != 0.0))
            return 0.0;
    return neg_min(db, db + beta * dbd);
}

static int64_t config_after(int64_t config, int key)
{
    if (key < 4)
        return config & ~(1 << key);
    if (key < 8)
        return (config | (1 << (key - 4))) & 15;
    return key == 8 ? FREE : BACK;
}

/* Stepper._margin_rate + contact.contact_margin_rate: the time derivative of contact function key at z
 * along dz/dt = A z (A interpolated at z's angle), the branch of a -min(d, f) the one margin_of takes */
static double margin_rate(careful *c, const double *z, double clock, int key)
{
    const gk_model *M = c->M;
    const gk_tables *T = c->T;
    const double *S = c->S;
    int64_t n = M->n, g = (int64_t)S[GK_S_G], config = (int64_t)S[GK_S_CONFIG];
    static const int rows[6] = {U, YP, YG, VU, VYP, VYG};
    double w, r[6];
    int64_t i = cell(T, g, S[GK_S_BASE], z[TH], &w);
    for (int q = 0; q < 6; q++) {
        double y0 = dot(T->A + (i * n + rows[q]) * n, z, n);
        double y1 = dot(T->A + ((i + 1) * n + rows[q]) * n, z, n);
        r[q] = y0 + w * (y1 - y0);
    }
    double dte_rate = r[0] + r[1] - r[2], dted_rate = r[3] + r[4] - r[5];
    double beta = M->beta, t = clock;
    double dte = z[U] + z[YP] - z[YG], dted = z[VU] + z[VYP] - z[VYG];
    int exc = S[GK_S_EXC_ON] != 0.0;
    if (key < 8) {
        if (config == BACK)
            return 0.0;
        int j = key & 3, rel = key < 4;
        if (rel != (int)(config >> j & 1) || !M->seg_has_k[4 * g + j])
            return 0.0;
        double d, f, dr, fr;
        if (!exc) {
            if (!M->seg_slots[4 * g + j])
                return 0.0;
            d = dte;
            f = d + beta * dted;
            dr = dte_rate;
            fr = dr + beta * dted_rate;
        } else {
            if (S[GK_S_EXC_PRES + j] == 0.0)
                return 0.0;
            const double *ex = S + GK_S_EXC + 3 * j;
            d = dte + (ex[0] + t * (ex[1] + 0.5 * t * ex[2]));
            f = d + beta * (dted + (ex[1] + t * ex[2]));
            dr = dte_rate + (ex[1] + t * ex[2]);
            fr = dr + beta * (dted_rate + ex[2]);
        }
        return rel ? fr : -(f < d ? fr : dr);
    }
    double b0, b1, b2;
    if (!exc) {
        b0 = b1 = b2 = 0.0;
    } else {
        const double *eb = S + GK_S_EXC + 12;
        b0 = eb[0] + t * (eb[1] + 0.5 * t * eb[2]);
        b1 = eb[1] + t * eb[2];
        b2 = eb[2];
    }
    double db = -(dte + b0) - M->backlash;
    double dbd = -(dted + b1);
    double dbr = -(dte_rate + b1);
    double dbdr = -(dted_rate + b2);
    if (key == 8)
        return config == BACK ? dbr + beta * dbdr : 0.0;
    if (config == BACK)
        return 0.0;
    for (int j = 0; j < 4; j++)
        if ((config >> j & 1) && M->seg_has_k[4 * g + j] &&
            (!exc ? M->seg_slots[4 * g + j] != 0 : S[GK_S_EXC_PRES + j] != 0.0))
            return 0.0;
    return -(db + beta * dbd < db ? dbr + beta * dbdr : dbr);
}

/* stepping.hermite_root: a root in [a, b] of the cubic with values fa >= 0 > fb and slopes ra, rb */
static double hermite_root(double a, double fa, double ra, double b, double fb, double rb)
{
    double h = b - a, da = h * ra, db = h * rb, lo = 0.0, hi = 1.0, x = fa / (fa - fb);
    for (int it = 0; it < 30; it++) {
        double x2 = x * x, x3 = x2 * x;
        double p = (2.0 * x3 - 3.0 * x2 + 1.0) * fa + (x3 - 2.0 * x2 + x) * da + (3.0 * x2 - 2.0 * x3) * fb +
                   (x3 - x2) * db;
        if (p >= 0.0)
            lo = x;
        else
            hi = x;
        double dp = (6.0 * x2 - 6.0 * x) * (fa - fb) + (3.0 * x2 - 4.0 * x + 1.0) * da + (3.0 * x2 - 2.0 * x) * db;
        if (dp != 0.0 && fabs(p) <= 1e-15 * fabs(dp))   /* converged: the Newton step is at most 1e-15 */
            break;
        double xn = dp != 0.0 ? x - p / dp : -1.0;
        if (!(lo < xn && xn < hi))
            xn = 0.5 * (lo + hi);
        if (fabs(xn - x) <= 1e-15) {
            x = xn;
            break;
        }
        x = xn;
    }
    return a + x * h;
}

/* Stepper._locate: Newton on the contact function with its rate (margin_rate), from the root of the
 * ends' cubic (hermite_root), in the bracket and at least EVENT_PROBE_S inside it, while each step at
 * least halves the last (else bisection). zout: the state at the time returned (the trial advance's
 * own, equal to advance(z0, that time), which the caller would otherwise compute again). */
static double locate(careful *c, const double *z0, double dt, int64_t lv, double c0, int key, double t_max,
                     const double *zb_in, double *zout)
{
    (void)dt;
    int64_t n = c->M->n;
    double zt[NMAX];
    double a = 0.0, fa = margin_of(c, z0, c0, key);
    if (fa < 0.0) {
        vcopy(zout, z0, n);
        return 0.0;
    }
    double b = t_max;
    int trials = 0;
    if (zb_in == NULL) {
        advance(c, z0, b, lv, SIDE_NONE, zout);
        trials++;
    } else {
        vcopy(zout, zb_in, n);
    }
    double fb = margin_of(c, zout, c0 + b, key);
    if (fb >= 0.0)
        return t_max;
    double t = hermite_root(a, fa, margin_rate(c, z0, c0, key), b, fb, margin_rate(c, zout, c0 + b, key));
    double last = b - a;
    for (int it = 0; it < 60; it++) {
        if (b - a < EVENT_TOL_S)
            break;
        if (!(t >= a + EVENT_PROBE_S))
            t = a + EVENT_PROBE_S;
        if (!(t <= b - EVENT_PROBE_S))
            t = b - EVENT_PROBE_S;
        advance(c, z0, t, lv, SIDE_NONE, zt);
        trials++;
        double ft = margin_of(c, zt, c0 + t, key);
        if (ft >= 0.0) {
            a = t;
            fa = ft;
        } else {
            b = t;
            fb = ft;
            vcopy(zout, zt, n);
        }
        if (b - a < EVENT_TOL_S)
            break;
        double rt = margin_rate(c, zt, c0 + t, key);
        double step = rt < 0.0 ? -ft / rt : INFINITY;
        double tn = t + step;
        if (a <= tn && tn <= b && fabs(step) <= 0.5 * last) {
            t = tn;
            last = fabs(step);
        } else {
            t = a + 0.5 * (b - a);
            last = b - a;
        }
    }
#ifdef GK_COUNT_EVENTS
    gk_counts[0]++;
    gk_counts[1] += trials;
    gk_counts[4 + (trials < 27 ? trials : 27)]++;
#else
    (void)trials;
#endif
    return b;
}

static void set_fast_contact(careful *c)
{
    c->S[GK_S_FAST_CONTACT] = (c->S[GK_S_EXC_ON] == 0.0 && (int64_t)c->S[GK_S_CONFIG] == FULL) ? 1.0 : 0.0;
}

static void refresh(careful *c, double *z, int fresh)
{
    refresh_excitation(c->M, c->T, z, c->S, fresh);
}

/* Stepper._switch_config (book_as "contact") */
static void switch_config(careful *c, double *z, int64_t new_cfg)
{
    int64_t cfg = (int64_t)c->S[GK_S_CONFIG];
    if (new_cfg == cfg)
        return;
    if (new_cfg == FREE || new_cfg == BACK || cfg == FREE || cfg == BACK)
        c->S[GK_S_RING] = RING_STEPS;
    c->S[GK_S_CONFIG] = (double)new_cfg;
    c->T = tables_for(c, new_cfg);
    if (c->bail)
        return;
    refresh(c, z, 1);
    set_fast_contact(c);
}

/* Stepper._advance_c */
static void advance_c(careful *c, const double *zin, double dt, int64_t lv, int side, double *out)
{
    int64_t n = c->M->n;
    double *S = c->S;
    double z[NMAX], z1[NMAX], ze[NMAX];
    vcopy(z, zin, n);
    for (int guard = 0; guard < 32; guard++) {
        double c0 = S[GK_S_CLOCK];
        double saved_lag_tau = S[GK_S_LAG_TAU];
        advance(c, z, dt, lv, side, z1);
        if (c->bail)
            return;
        int64_t g = (int64_t)S[GK_S_G], cfg = (int64_t)S[GK_S_CONFIG];
        if (contact_ok(c->M, S, g, cfg, z1[U] + z1[YP] - z1[YG], z1[VU] + z1[VYP] - z1[VYG], c0 + dt)) {
            S[GK_S_CLOCK] = c0 + dt;
            vcopy(out, z1, n);
            return;
        }
        int keys[8], bad[8], nbad = 0;
        double vals[8];
        int m = margins(c, z1, c0 + dt, keys, vals);
        for (int q = 0; q < m; q++)
            if (vals[q] < 0.0)
                bad[nbad++] = keys[q];
        if (!nbad) {
            S[GK_S_CLOCK] = c0 + dt;
            vcopy(out, z1, n);
            return;
        }
        /* ze: the state at best_t, from the search that found it (Python advances to best_t again:
         * the same call on the same inputs, so the same values) */
        double best_t = dt, zl[NMAX];
        int best_key = bad[0], have_ze = 0;
        for (int q = 0; q < nbad; q++) {
            const double *zb = (side == SIDE_NONE && best_t == dt) ? z1 : have_ze ? ze : NULL;
            double t = locate(c, z, dt, lv, c0, bad[q], best_t, zb, zl);
            if (c->bail)
                return;
            if (t < best_t || q == 0) {
                if (t <= best_t) {
                    best_t = t;
                    best_key = bad[q];
                    vcopy(ze, zl, n);
                    have_ze = 1;
                }
            }
        }
        S[GK_S_LAG_TAU] = saved_lag_tau;
        if (!have_ze) {   /* (no key's time at or before dt: Python's advance to best_t = dt) */
            if (best_t > 0.0)
                advance(c, z, best_t, lv, SIDE_NONE, ze);
            else
                vcopy(ze, z, n);
        }
        if (c->bail)
            return;
        S[GK_S_CLOCK] = c0 + best_t;
        if (S[GK_S_EXC_ON] != 0.0) {
            refresh(c, ze, 0);
            if (c->bail)
                return;
            if (best_t > 1e-12 && margin_of(c, ze, 0.0, best_key) >= 0.0) {
                vcopy(z, ze, n);
                dt -= best_t;
                if (side == SIDE_FROM_START || side == SIDE_FROM_END)
                    side = SIDE_NONE;
                if (dt <= 1e-15) {
                    vcopy(out, z, n);
                    return;
                }
                continue;
            }
        }
        switch_config(c, ze, config_after((int64_t)S[GK_S_CONFIG], best_key));
        if (c->bail)
            return;
        vcopy(z, ze, n);
        dt -= best_t;
        if (side == SIDE_FROM_START || side == SIDE_FROM_END)
            side = SIDE_NONE;
        if (dt <= 1e-15) {
            vcopy(out, z, n);
            return;
        }
    }
    advance(c, z, dt, lv, side, out);
}

/* contact.segment_transition: new configuration, slots to test */
static int64_t segment_transition(careful *c, int64_t gp, int64_t gn, int forward, int64_t config, int *test,
                                  int *ntest)
{
    const gk_model *M = c->M;
    *ntest = 0;
    if (config == BACK)
        return BACK;
    const int64_t *sp = M->seg_slots + 4 * gp, *sn = M->seg_slots + 4 * gn;
    const int64_t *kp = M->seg_has_k + 4 * gp, *kn = M->seg_has_k + 4 * gn;
    /* MeshModel.seg_is_entry: the segment starts where a pair enters */
    int entry_fwd = forward && M->seg_a[gn] == 0.0, entry_back = !forward && M->seg_a[gp] == 0.0;
    int64_t nw;
    if (!M->extended) {
        int prev_k[2];
        if (entry_fwd) {
            nw = ((config & 1) << 1) | 1;
            test[(*ntest)++] = 0;
            prev_k[0] = 0;
            prev_k[1] = kp[0] != 0;
        } else if (entry_back) {
            nw = (config >> 1) & 1;
            prev_k[0] = sp[1] && kp[1];
            prev_k[1] = 0;
        } else {
            nw = config & 3;
            prev_k[0] = kp[0] != 0;
            prev_k[1] = sp[1] && kp[1];
        }
        for (int j = 0; j < 2; j++) {
            int in_test = 0;
            for (int q = 0; q < *ntest; q++)
                in_test |= test[q] == j;
            if (sn[j] && kn[j] && !prev_k[j] && !in_test) {
                nw |= 1 << j;
                test[(*ntest)++] = j;
            }
        }
        return nw;
    }
    int carry[4];
    if (entry_fwd) {
        nw = ((config & 1) << 1) | (((config >> 1) & 1) << 3);
        carry[0] = 0;
        carry[1] = kp[0] != 0;
        carry[2] = 0;
        carry[3] = sp[1] && kp[1];
        if (sp[2]) {
            nw |= (config >> 2) & 1;
            carry[0] = kp[2] != 0;
        } else {
            nw |= 1;
            test[(*ntest)++] = 0;
        }
    } else if (entry_back) {   /* the reverse: 1 -> 0, 3 -> 1, 0 -> 2 */
        nw = ((config >> 1) & 1) | (((config >> 3) & 1) << 1) | ((config & 1) << 2);
        carry[0] = sp[1] && kp[1];
        carry[1] = sp[3] && kp[3];
        carry[2] = kp[0] != 0;
        carry[3] = 0;
    } else {
        nw = config & 15;
        for (int j = 0; j < 4; j++)
            carry[j] = sp[j] && kp[j];
    }
    for (int j = 0; j < 4; j++) {
        int in_test = 0;
        for (int q = 0; q < *ntest; q++)
            in_test |= test[q] == j;
        if (!sn[j]) {
            nw &= ~(1 << j);
        } else if (kn[j] && !carry[j] && !in_test) {
            nw |= 1 << j;
            test[(*ntest)++] = j;
        }
    }
    return nw;
}

/* Stepper._next_segment(forward) and _on_segment_change(z, forward) */
static void next_segment(careful *c, double *z, int forward)
{
    const gk_model *M = c->M;
    double *S = c->S;
    int64_t g = (int64_t)S[GK_S_G];
    if (forward) {
        g += 1;
        if (g >= M->n_seg) {
            g = 0;
            S[GK_S_BASE] += M->two_pi;
        }
    } else {
        g -= 1;
        if (g < 0) {
            g = M->n_seg - 1;
            S[GK_S_BASE] -= M->two_pi;
        }
    }
    S[GK_S_G] = (double)g;
    if (!c->T->built[g]) {
        c->bail = 2;
        c->need_cfg = (int64_t)S[GK_S_CONFIG];
        c->need_g = g;
        return;
    }
    int64_t gp = forward ? (g == 0 ? M->n_seg - 1 : g - 1) : (g + 1 == M->n_seg ? 0 : g + 1);
    int64_t cfg = (int64_t)S[GK_S_CONFIG];
    int test[4], ntest;
    int64_t nw = segment_transition(c, gp, g, forward, cfg, test, &ntest);
    if (nw != cfg) {
        S[GK_S_CONFIG] = (double)nw;
        c->T = tables_for(c, nw);
        if (c->bail)
            return;
    }
    if (M->has_sources || nw != cfg) {
        refresh(c, z, nw != cfg);
        if (c->bail)
            return;
    }
    if (ntest) {
        double d0 = z[U] + z[YP] - z[YG], dd0 = z[VU] + z[VYP] - z[VYG];
        int64_t drop = 0;
        for (int q = 0; q < ntest; q++) {
            int j = test[q];
            double d = d0, dd = dd0;
            if (S[GK_S_EXC_ON] != 0.0) {
                if (S[GK_S_EXC_PRES + j] == 0.0) {   /* (Python would fail here) */
                    c->bail = 1;
                    return;
                }
                d += S[GK_S_EXC + 3 * j];
                dd += S[GK_S_EXC + 3 * j + 1];
            }
            if (!(d > 0.0 && d + M->beta * dd >= 0.0))
                drop |= (int64_t)1 << j;
        }
        if (drop) {
            int64_t c2 = (int64_t)S[GK_S_CONFIG] & ~drop;
            S[GK_S_CONFIG] = (double)c2;
            c->T = tables_for(c, c2);
            if (c->bail)
                return;
            refresh(c, z, 1);
            if (c->bail)
                return;
        }
    }
    set_fast_contact(c);
}

/* Stepper._substep_events (either direction of rotation) */
static void substep_events(careful *c, const double *zin, double tau, int64_t lv, double *out)
{
    const gk_model *M = c->M;
    int64_t n = M->n;
    double *S = c->S;
    double z[NMAX], zr[NMAX];
    vcopy(z, zin, n);
    double t = 0.0;
    int after = SIDE_NONE;
    for (int guard = 0; guard < 64; guard++) {
        double rem = tau - t;
        if (rem <= 0.0)
            break;
        double th = z[TH], om = z[OM];
        int64_t g = (int64_t)S[GK_S_G];
        double b = 0.0;
        int near = 0, side = SIDE_NONE, fwd = 1;
        if (om > 0.0) {
            b = S[GK_S_BASE] + M->seg_end[g];
            near = th + om * rem * 1.05 + 2e-4 >= b;
            side = SIDE_END;
            fwd = 1;
        } else if (om < 0.0) {
            b = S[GK_S_BASE] + M->seg_start[g];
            near = th + om * rem * 1.05 - 2e-4 <= b;
            side = SIDE_START;
            fwd = 0;
        }
        if (!near) {
            advance_c(c, z, rem, lv, after, zr);
            vcopy(z, zr, n);
            break;
        }
        double t1 = (b - th) / om;
        if (t1 < 0.0)
            t1 = 0.0;
        /* the piece's start, for re-propagating forward instead of stepping back in time (a backward
         * exponential amplifies stiff modes by exp(|lambda| |r|)) */
        double zp0[NMAX], clock0 = S[GK_S_CLOCK], lag_tau0 = S[GK_S_LAG_TAU], cfg0 = S[GK_S_CONFIG];
        vcopy(zp0, z, n);
        if (t1 >= rem) {
            advance_c(c, z, rem, lv, after, zr);
            if (c->bail)
                return;
            if (fwd ? zr[TH] < b : zr[TH] > b) {
                vcopy(z, zr, n);
                break;
            }
            vcopy(z, zr, n);
            t1 = rem;
        } else {
            advance_c(c, z, t1, lv, after == SIDE_NONE ? side : SIDE_NONE, zr);
            if (c->bail)
                return;
            vcopy(z, zr, n);
        }
        int crossed = 1;
        for (int it = 0; it < 6; it++) {
            double r = (b - z[TH]) / z[OM];
            if (fabs(r) < NEWTON_TOL_S)
                break;
            if (t1 + r > rem) {
                if (rem - t1 > 0) {
                    advance(c, z, rem - t1, lv, side, zr);
                    vcopy(z, zr, n);
                    S[GK_S_CLOCK] += rem - t1;
                }
                t1 = rem;
                crossed = fwd ? z[TH] >= b : z[TH] <= b;
                if (crossed)
                    continue;
                break;
            }
            if (r < 0.0 && t1 + r < 0.0)
                r = -t1;
            if (r < 0.0 && !c->T->taylor_ok && S[GK_S_CONFIG] == cfg0) {
                S[GK_S_LAG_TAU] = lag_tau0;
                advance(c, zp0, t1 + r, lv, SIDE_NONE, zr);
                vcopy(z, zr, n);
                t1 += r;
                S[GK_S_CLOCK] = clock0 + t1;
                continue;
            }
            if (fabs(r) > c->T->quantum)
                apply_taylor(c, z, z[TH] + 0.5 * z[OM] * r, r, zr);
            else
                boundary_step(c, z, fwd, r, zr);
            vcopy(z, zr, n);
            t1 += r;
            S[GK_S_CLOCK] += r;
        }
        if (c->bail)
            return;
        t += t1;
        if (!crossed)
            break;
        next_segment(c, z, fwd);
        if (c->bail)
            return;
        after = fwd ? SIDE_FROM_START : SIDE_FROM_END;
    }
    vcopy(out, z, n);
}

/* GearPairSimulator.step. mode 0: the whole step (inputs, refresh, level; k0 = 0); mode 1: resume
 * at substep k0 of level lv_in after Python's careful substep k0 - 1; mode 2: retry substep k0 (its
 * refresh already done) after Python built the tables GK_TABLES asked for. reg: per configuration
 * the tables of the step's h and direction (the current configuration's is set). */
static int64_t step(const gk_model *M, const gk_tables *const *reg, double *z, double *S, double tau_in,
                   double tau_load, double h, int64_t k0, int64_t lv_in, int64_t mode)
{
    int64_t n = M->n;
    S[GK_S_CHANGED] = 0.0;
    if (n > NMAX)
        return GK_PYTHON;
    int64_t g = (int64_t)S[GK_S_G];
    int64_t config = (int64_t)S[GK_S_CONFIG];
    const gk_tables *T = reg[config == BACK ? 16 : config];
    if (T == NULL)
        return GK_PYTHON;
    int64_t lv;
    if (mode == 0) {
        double om = z[OM];
        int64_t direction = (om < 0.0 && M->mu > 0.0) ? -1 : 1;
        if (!(isfinite(tau_in) && isfinite(tau_load)) || h != T->h || direction != T->direction)
            return GK_SWITCH;
        z[TIN] = tau_in;
        z[TLOAD] = tau_load;
        if (M->has_sources && !(M->has_gap && M->seg_gap[g]))   /* (a gap segment: per substep below) */
            refresh_excitation(M, T, z, S, 0);
        lv = 0;
        double adv = om > 0 ? om * h : -om * h;
        while (adv > S[GK_S_MAX_ANGLE] && lv < 3) {
            adv *= 0.5;
            lv += 1;
        }
        if (M->has_gap && lv < 3 && near_gap(M, g, S[GK_S_BASE], z[TH], om, h))
            lv = 3;
        int64_t nom = M->nominal[g];
        if (lv < 2 && (config & nom) != nom)
            lv = 2;
        if (S[GK_S_RING] != 0.0) {
            S[GK_S_RING] -= 1.0;
            if (lv < 2)
                lv = 2;
        }
    } else {
        lv = lv_in;
    }
    double tau = h / (double)(1 << lv);
    double beta = M->beta;
    double zm[NMAX], zn[NMAX];
    int can_careful = !T->has_stiff;
    int64_t n_nodes = T->n_nodes;
    for (int64_t k = k0; k < (1 << lv); k++) {
        /* _substep's refresh: over a gap segment in every substep (the first too: the step's entry
         * skipped it); in the later ones where a tip-corner contact carries or a pair is inside its
         * tip relief. (mode 2: substep k0's refresh is done.) */
        int gap_refresh = M->has_gap && M->seg_gap[g];
        int corner_refresh = M->extended && ((config & 12) || ((config & 2) && M->seg_corner[g]));
        if (!corner_refresh && relief_varies(M, g))
            corner_refresh = 1;   /* a pair inside its tip relief: the excitation refreshed per substep */
        if ((gap_refresh || (corner_refresh && k)) && !(mode == 2 && k == k0))
            refresh_excitation(M, T, z, S, 0);
        double th = z[TH], om = z[OM];
        double start = T->seg_start[g], invdx = T->seg_invdx[g], end = T->seg_end[g];
        int64_t mmax = T->seg_mmax[g], off = T->seg_off[g];
        double base = S[GK_S_BASE];
        const double *Phh = T->phi[lv + 1], *Dhh = T->dphi[lv + 1];
        if (om > 0.0 && th + 1.02 * om * tau + 2e-4 < base + end) {
            double c0 = (th - base - start) * invdx;
            double dc = om * tau * invdx;
            /* Python: i = int(c), clipped above only; a negative node index off + i reads from the
             * end of the arrays (node n_nodes + off + i), one before -n_nodes raises IndexError */
            double c = c0 + dc * 0.16666666666666666;
            int64_t i = index_of(c, -off - n_nodes - 1, mmax - 1);
            int64_t node = off + i < 0 ? off + i + n_nodes : off + i;
            if (node < 0) {
                S[GK_S_K] = (double)k;
                S[GK_S_LV] = (double)lv;
                return GK_RETRY;
            }
            interp_apply(Phh + node * n * n, Dhh + node * n * n, c - (double)i, z, zm, n);
            c = c0 + dc * 0.8333333333333334;
            i = index_of(c, -off - n_nodes - 1, mmax - 1);
            node = off + i < 0 ? off + i + n_nodes : off + i;
            if (node < 0) {
                S[GK_S_K] = (double)k;
                S[GK_S_LV] = (double)lv;
                return GK_RETRY;
            }
            interp_apply(Phh + node * n * n, Dhh + node * n * n, c - (double)i, zm, zn, n);
            int ok = 0;
            if (zn[TH] < base + end) {
                double clock = S[GK_S_CLOCK];
                if (S[GK_S_FAST_CONTACT] != 0.0)
                    ok = zn[U] + zn[YP] - zn[YG] + beta * (zn[VU] + zn[VYP] - zn[VYG]) >= 0.0 &&
                         zm[U] + zm[YP] - zm[YG] + beta * (zm[VU] + zm[VYP] - zm[VYG]) >= 0.0;
                else
                    ok = contact_ok(M, S, g, config, zn[U] + zn[YP] - zn[YG], zn[VU] + zn[VYP] - zn[VYG],
                                    clock + tau) &&
                         contact_ok(M, S, g, config, zm[U] + zm[YP] - zm[YG], zm[VU] + zm[VYP] - zm[VYG],
                                    clock + 0.5 * tau);
            }
            if (ok) {
                for (int64_t a = 0; a < n; a++)
                    z[a] = zn[a];
                S[GK_S_CLOCK] += tau;
                S[GK_S_LAG_TAU] = tau;
                continue;
            }
        }
        if (can_careful && S[GK_S_USE_CAREFUL] != 0.0) {
            double Sc[GK_S_SIZE], zc[NMAX];
            for (int q = 0; q < GK_S_SIZE; q++)
                Sc[q] = S[q];
            gen_memo memo;
            double memo_pz[(1 << N_LEVELS) * n], memo_ty[MEMO_T * 2 * TSMAX * n];   /* (C99 VLAs) */
            memo.valid = 0;
            memo.tnext = 0;
            memo.pz = memo_pz;
            memo.ty = memo_ty;
            careful cc = {M, reg, T, Sc, 0, 0, 0, &memo};
            substep_events(&cc, z, tau, lv, zc);
            if (!cc.bail) {
                for (int q = 0; q < GK_S_SIZE; q++)
                    S[q] = Sc[q];
                vcopy(z, zc, n);
                S[GK_S_CHANGED] = 1.0;
                T = cc.T;
                g = (int64_t)S[GK_S_G];
                config = (int64_t)S[GK_S_CONFIG];
                can_careful = !T->has_stiff;
                n_nodes = T->n_nodes;
                continue;
            }
            if (cc.bail == 2) {
                S[GK_S_K] = (double)k;
                S[GK_S_LV] = (double)lv;
                S[GK_S_NEED_CFG] = (double)cc.need_cfg;
                S[GK_S_NEED_G] = (double)cc.need_g;
                return GK_TABLES;
            }
        }
        S[GK_S_K] = (double)k;
        S[GK_S_LV] = (double)lv;
        return GK_CAREFUL;
    }
    if (!(isfinite(z[TH]) && isfinite(z[OM]) && isfinite(z[U]) && isfinite(z[VU])))
        return GK_NONFINITE;
    if (!(-M->omega_limit < z[OM] && z[OM] < M->omega_limit && -M->theta_limit < z[TH] &&
          z[TH] < M->theta_limit))
        return GK_OMEGA;
    return GK_DONE;
}

static int is_int_in(double x, double lo, double hi)
{
    return x >= lo && x <= hi && x == floor(x);
}

/* 0 if the step may start from (z, S), else the reason: a segment index in [0, n_seg), a contact
 * configuration 0..15 or BACK, a finite state with |theta| < theta_limit, a bounded segment base,
 * finite scalars (ring a small count), for a resumed step (mode 1, 2) a substep of level 0..3.
 * outputs_only: what gk_outputs needs (the indices). */
static int64_t bad_state(const gk_model *M, const double *z, const double *S, int outputs_only)
{
    if (!is_int_in(S[GK_S_G], 0.0, (double)(M->n_seg - 1)))
        return BAD_SEGMENT;
    double cfg = S[GK_S_CONFIG];
    if (!(is_int_in(cfg, 0.0, 15.0) || cfg == BACK))
        return BAD_CONFIG;
    if (outputs_only)
        return 0;
    for (int64_t a = 0; a < M->n; a++)
        if (!isfinite(z[a]))
            return BAD_NONFINITE;
    if (!(fabs(z[TH]) < M->theta_limit))
        return BAD_THETA;
    if (!(fabs(S[GK_S_BASE]) < M->theta_limit + 2.0 * M->two_pi))
        return BAD_BASE;
    for (int q = GK_S_CLOCK; q < GK_S_EXC; q++)
        if (!isfinite(S[q]))
            return BAD_SCALARS;
    if (S[GK_S_EXC_ON] != 0.0)   /* the excitation polynomials are read only when they are on */
        for (int q = GK_S_EXC; q < GK_S_EXC_PRES + 4; q++)
            if (!isfinite(S[q]))
                return BAD_SCALARS;
    if (!(is_int_in(S[GK_S_RING], 0.0, 1e6) && S[GK_S_MAX_ANGLE] > 0.0 && isfinite(S[GK_S_MAX_ANGLE]) &&
          isfinite(S[GK_S_H]) && S[GK_S_H] > 0.0))
        return BAD_SCALARS;
    double mode = S[GK_S_MODE];
    if (!is_int_in(mode, 0.0, 2.0))
        return BAD_RESUME;
    if (mode != 0.0 && !(is_int_in(S[GK_S_LV_IN], 0.0, 3.0) &&
                         is_int_in(S[GK_S_K0], 0.0, (double)((1 << (int)S[GK_S_LV_IN]) - 1))))
        return BAD_RESUME;
    return 0;
}

/* One ctypes argument: the simulator's pointers; the inputs in S (GK_S_TAU_IN ... GK_S_MODE). */
int64_t gk_step(const gk_sim *sim)
{
    double *S = sim->S;
    int64_t why = bad_state(sim->M, sim->z, S, 0);
    if (why) {
        S[GK_S_CHANGED] = 0.0;
        S[GK_S_K] = (double)why;
        return GK_BADSTATE;
    }
    int64_t mode = (int64_t)S[GK_S_MODE];
    return step(sim->M, sim->reg, sim->z, S, S[GK_S_TAU_IN], S[GK_S_TAU_LOAD], S[GK_S_H],
                mode == 0 ? 0 : (int64_t)S[GK_S_K0], mode == 0 ? 0 : (int64_t)S[GK_S_LV_IN], mode);
}

/* ================================================================================================
 * Entries for a caller in C that initialises a simulator itself (the native GearPair FMU): the pieces
 * of GearPairSimulator.initialise and equilibrium_state that the step uses too.
 * ================================================================================================ */

/* slot_excitation + excitation_state (ks from pair_stiffness_slope at the local angle of th) */
void gk_excitation_state(const gk_model *M, int64_t g, int64_t cycle, int64_t config, double th, double om,
                         double alpha, double thg, double omg, double *E3)
{
    E3[0] = E3[1] = E3[2] = NAN;
    if (!(g >= 0 && g < M->n_seg && ((config >= 0 && config <= 15) || config == BACK)))
        return;
    if (M->n_err)   /* (slot_excitation takes cycle +- 1 modulo n_err: the same, and no overflow) */
        cycle = py_imod(cycle, M->n_err);
    double ks[8], drive[12], back[12];
    int dpres[4], bpres[4];
    pair_stiffness_slope(M, g, local_angle(M, g, th), ks);
    slot_excitation(M, g, cycle, th, om, alpha, thg, omg, drive, dpres, back, bpres);
    excitation_state(M, config, om, drive, dpres, back, bpres, ks, E3);
}

/* the tables of the simulator's current configuration if they are there and built for its segment,
 * else NULL with S[GK_S_NEED_CFG], S[GK_S_NEED_G] saying which */
static const gk_tables *built_tables(const gk_sim *sim, int64_t config)
{
    int64_t g = (int64_t)sim->S[GK_S_G];
    const gk_tables *T = sim->reg[config == BACK ? 16 : config];
    if (T == NULL || !T->built[g]) {
        sim->S[GK_S_NEED_CFG] = (double)config;
        sim->S[GK_S_NEED_G] = (double)g;
        return NULL;
    }
    return T;
}

int64_t gk_refresh_excitation(const gk_sim *sim, int64_t fresh)
{
    int64_t why = bad_state(sim->M, sim->z, sim->S, 1);
    if (why) {
        sim->S[GK_S_K] = (double)why;
        return GK_BADSTATE;
    }
    const gk_tables *T = built_tables(sim, (int64_t)sim->S[GK_S_CONFIG]);
    if (T == NULL)
        return GK_TABLES;
    refresh_excitation(sim->M, T, sim->z, sim->S, fresh != 0);
    return GK_DONE;
}

int64_t gk_first_negative_margin(const gk_sim *sim, double clock)
{
    if (bad_state(sim->M, sim->z, sim->S, 1))
        return -1;
    careful c = {sim->M, sim->reg, NULL, sim->S, 0, 0, 0, NULL};
    int keys[8];
    double vals[8];
    int m = margins(&c, sim->z, clock, keys, vals);
    for (int q = 0; q < m; q++)
        if (vals[q] < 0.0)
            return keys[q];
    return -1;
}

int64_t gk_config_after(int64_t config, int64_t key)
{
    if (!(key >= 0 && key <= 9))
        return config;
    return config_after(config, (int)key);
}

int64_t gk_switch_config(const gk_sim *sim, int64_t new_config)
{
    double *S = sim->S;
    int64_t why = bad_state(sim->M, sim->z, S, 1);
    if (!why && !((new_config >= 0 && new_config <= 15) || new_config == BACK))
        why = BAD_CONFIG;
    if (why) {
        S[GK_S_K] = (double)why;
        return GK_BADSTATE;
    }
    int64_t cfg = (int64_t)S[GK_S_CONFIG];
    if (new_config == cfg)
        return GK_DONE;
    const gk_tables *T = built_tables(sim, new_config);
    if (T == NULL)
        return GK_TABLES;       /* (nothing changed: the caller builds them and calls again) */
    if (new_config == FREE || new_config == BACK || cfg == FREE || cfg == BACK)
        S[GK_S_RING] = RING_STEPS;
    S[GK_S_CONFIG] = (double)new_config;
    refresh_excitation(sim->M, T, sim->z, S, 1);
    S[GK_S_FAST_CONTACT] = (S[GK_S_EXC_ON] == 0.0 && new_config == FULL) ? 1.0 : 0.0;
    return GK_DONE;
}

/* GearPairSimulator.output_values without the stiff-mode projection (T->has_stiff: Python) */
static void outputs(const gk_model *M, const gk_tables *T, const double *z, const double *S, double *out)
{
    int64_t g = (int64_t)S[GK_S_G];
    int64_t cfg = (int64_t)S[GK_S_CONFIG];
    double xp = z[XP], yp = z[YP], xg = z[XG], yg = z[YG], u = z[U], th = z[TH];
    double vyp = z[VYP], vyg = z[VYG], vu = z[VU], om = z[OM];
    double w;
    int64_t i = cell(T, g, S[GK_S_BASE], th, &w);
    double kf = T->Kf[i] + w * (T->Kf[i + 1] - T->Kf[i]);
    double K = T->K[i] + w * (T->K[i + 1] - T->K[i]);
    double Kf = (om < 0.0 && T->direction > 0) ? -kf : kf;
    double Rb1 = M->Rb1, Rb2 = M->Rb2;
    double wz = u + yp - yg + z[E0] + M->beta * (vu + vyp - vyg + z[E1]);
    int contact = 0;   /* contact.contact_sign */
    if (cfg == BACK) {
        contact = -1;
    } else {
        for (int j = 0; j < 4; j++)
            if ((cfg >> j & 1) && M->seg_slots[4 * g + j] && M->seg_has_k[4 * g + j]) {
                contact = 1;
                break;
            }
    }
    double F, Ff;
    if (contact == 0) {
        F = Ff = 0.0;
        K = 0.0;
    } else {
        F = K * wz;
        Ff = Kf * wz;
        if (contact > 0 && F < 0.0)
            F = 0.0;
        else if (contact < 0 && F > 0.0)
            F = 0.0;
    }
    double om_g = (Rb1 * om - vu) / Rb2;
    double th_g = (Rb1 * th - u) / Rb2;
    double th_in = th, om_in = om, th_out = th_g, om_out = om_g;
    if (M->flex_in) {
        th_in += z[M->a_in];
        om_in += z[M->va_in];
    }
    if (M->flex_out) {
        th_out -= z[M->a_out];
        om_out -= z[M->va_out];
    }
    double fbxp = dot(M->c_bear, z, M->n), fbyp = dot(M->c_bear + M->n, z, M->n);
    double fbxg = dot(M->c_bear + 2 * M->n, z, M->n), fbyg = dot(M->c_bear + 3 * M->n, z, M->n);
    out[0] = om_in; out[1] = om_out; out[2] = th_in; out[3] = th_out;
    out[4] = u; out[5] = u + yp - yg; out[6] = u / Rb2;
    out[7] = xp; out[8] = yp; out[9] = xg; out[10] = yg;
    out[11] = (Ff - fbxp) / M->mp + 0.0;
    out[12] = (-F - fbyp) / M->mp + 0.0;
    out[13] = (-Ff - fbxg) / M->mg + 0.0;
    out[14] = (F - fbyg) / M->mg + 0.0;
    out[15] = K; out[16] = F;
    out[17] = (double)contact; out[18] = th; out[19] = th_g; out[20] = om; out[21] = om_g;
    out[22] = fbxp; out[23] = fbyp; out[24] = fbxg; out[25] = fbyg;
    out[26] = M->has_obs ? dot(M->c_obs, z, M->n) : 0.0;
}

/* output_values into sim->out, from the current configuration's tables: 0, or GK_BADSTATE (the
 * outputs NaN, the reason in S[GK_S_K]) for a segment or configuration the model cannot have */
int64_t gk_outputs(const gk_sim *sim)
{
    int64_t why = bad_state(sim->M, sim->z, sim->S, 1);
    const gk_tables *T = why ? NULL : sim->reg[(int64_t)sim->S[GK_S_CONFIG] == BACK ? 16 : (int64_t)sim->S[GK_S_CONFIG]];
    if (T == NULL) {
        for (int a = 0; a < GK_N_OUT; a++)
            sim->out[a] = NAN;
        sim->S[GK_S_K] = (double)(why ? why : BAD_CONFIG);
        return GK_BADSTATE;
    }
    outputs(sim->M, T, sim->z, sim->S, sim->out);
    return 0;
}

/* the struct sizes, checked by kernel.py against its ctypes layouts */
int64_t gk_abi(void) { return (int64_t)(sizeof(gk_model) * 1000000 + sizeof(gk_tables) * 1000 + sizeof(gk_sim)); }
