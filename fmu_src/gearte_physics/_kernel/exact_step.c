/* Matrix exponentials of the exact stepper's tables (see exact_step.h): gearte_physics/exact_step.py's
 * balance_pow2 and Tables._levels; expm_batch is the shared gearte_physics/_kernel/expm.c (ge_expm_batch). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "eigen.h"
#include "exact_step.h"

double ge_np_sum(const double *v, size_t n, size_t stride) {
    size_t i;
    if (n < 8) {
        double r = 0.0;
        for (i = 0; i < n; i++) r += v[i * stride];
        return r;
    }
    if (n <= 128) {
        double r[8], res;
        size_t j;
        for (j = 0; j < 8; j++) r[j] = v[j * stride];
        for (i = 8; i < n - (n % 8); i += 8)
            for (j = 0; j < 8; j++) r[j] += v[(i + j) * stride];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += v[i * stride];
        return res;
    } else {
        size_t n2 = n / 2;
        n2 -= n2 % 8;
        return ge_np_sum(v, n2, stride) + ge_np_sum(v + n2 * stride, n - n2, stride);
    }
}

void ge_balance_pow2(const double *m0, int n, int max_sweeps, double *d, double *m) {
    int sweep, i, j;
    for (i = 0; i < n; i++) {
        d[i] = 1.0;
        for (j = 0; j < n; j++) m[(size_t)i * n + j] = i == j ? 0.0 : fabs(m0[(size_t)i * n + j]);
    }
    for (sweep = 0; sweep < max_sweeps; sweep++) {
        int done = 1;
        for (i = 0; i < n; i++) {
            double c = ge_np_sum(m + i, (size_t)n, (size_t)n), r = ge_np_sum(m + (size_t)i * n, (size_t)n, 1);
            double f = 1.0, total;
            if (c == 0.0 || r == 0.0) continue;
            total = c + r;
            while (c < r / 2.0) {
                f *= 2.0;
                c *= 4.0;
            }
            while (c >= 2.0 * r) {
                f /= 2.0;
                c /= 4.0;
            }
            if ((c + r) / f < 0.95 * total) { /* (column scaled by f, row by 1/f) */
                done = 0;
                d[i] *= f;
                for (j = 0; j < n; j++) m[(size_t)j * n + i] *= f;
                for (j = 0; j < n; j++) m[(size_t)i * n + j] /= f;
            }
        }
        if (done) break;
    }
}

void ge_levels(const double *abal, size_t batch, int n, double tq, const double *unscale, double **levels,
               double *work) {
    size_t nn = (size_t)n * (size_t)n, total = batch * nn, q;
    double *x = work, *e = work + total, *t = work + 2 * total, *ework = work + 3 * total;
    int lv;
    /* ework needs 2 total + nn: x and e come first, t is ework's first part */
    ework = t;
    for (q = 0; q < total; q++) x[q] = abal[q] * tq;
    ge_expm_batch(x, batch, n, e, ework);
    for (lv = GE_N_LEVELS - 1; lv > 0; lv--) { /* level 0 (h itself) is never used */
        if (lv < GE_N_LEVELS - 1) {
            ge_matmul(e, e, x, batch, n);
            memcpy(e, x, total * sizeof *e);
        }
        for (q = 0; q < total; q += nn) {
            size_t r;
            for (r = 0; r < nn; r++) levels[lv][q + r] = e[q + r] * unscale[r];
        }
    }
}

void ge_system_matrix(const GmMatrices *mm, int n, double K, double Kf, double Kfp, double Kfg, double *out) {
    size_t q, nn = (size_t)n * (size_t)n;
    for (q = 0; q < nn; q++) /* numpy's order: (((A0 + K AK) + Kf Af) + Kfp Afp) + Kfg Afg */
        out[q] = mm->A0[q] + K * mm->AK[q] + Kf * mm->Af[q] + Kfp * mm->Afp[q] + Kfg * mm->Afg[q];
}

int ge_tables_init(const GmMatrices *mm, int n, const double *K, const double *Kf, const double *Kfp,
                   const double *Kfg, size_t N, int direction, double h, int free_config, GeTablesInfo *info,
                   double *work, char *msg, size_t msg_size) {
    size_t nn = (size_t)n * (size_t)n, step = N / 16 > 1 ? N / 16 : 1, g, q;
    double *A = work, *maxabs = work + nn, *first = work + 2 * nn, *ework = work + 3 * nn;
    double *wr = ework + nn + n, *wi = wr + n, *d = maxabs, sg = direction < 0 ? -1.0 : 1.0, cut = -5.0 / h;
    double *s = info->state_scale;
    const double *s0 = mm->scale;
    int i, j, same = 1;
    info->n = n;
    info->N = N;
    info->h = h;
    info->tq = h / (double)(1 << (GE_N_LEVELS - 1));
    info->omega_max = 0.0;
    info->stiff = 0;
    for (g = 0; g < N; g++)
        if (!(isfinite(K[g]) && isfinite(Kf[g]) && isfinite(Kfp[g]) && isfinite(Kfg[g]))) {
            if (msg && msg_size)
                snprintf(msg, msg_size, "the coefficients (K, Kf, Kfp, Kfg) of node %lu must be finite, got (%.17g, "
                         "%.17g, %.17g, %.17g)", (unsigned long)g, K[g], Kf[g], Kfp[g], Kfg[g]);
            return -1;
        }
    if (!(isfinite(h) && h > 0.0)) {
        if (msg && msg_size) snprintf(msg, msg_size, "h must be a finite number > 0 s, got %.17g", h);
        return -1;
    }
    for (q = 0; q < nn; q++) maxabs[q] = 0.0;
    for (g = 0; g < N; g += step) {
        /* (direction < 0: every pair's sliding, hence friction, reverses: the Python negates the arrays) */
        ge_system_matrix(mm, n, K[g], sg * Kf[g], sg * Kfp[g], sg * Kfg[g], A);
        for (q = 0; q < nn; q++) {
            double v = fabs(A[q]);
            if (v > maxabs[q] || isnan(v)) maxabs[q] = v;
        }
        if (g == 0) memcpy(first, A, nn * sizeof *A);
        else
            for (q = 0; q < nn && same; q++) same = A[q] == first[q];
        if (ge_eigvals(A, n, wr, wi, ework)) {
            if (msg && msg_size) snprintf(msg, msg_size, "the eigenvalues of node %lu's system matrix did not converge",
                                          (unsigned long)g);
            return -1;
        }
        for (i = 0; i < n; i++) {
            double mod = hypot(wr[i], wi[i]);
            if (mod > info->omega_max || isnan(mod)) info->omega_max = mod;
            if (wr[i] < cut && fabs(wi[i]) < 1e-6 * fabs(wr[i]) + 1e-9) info->stiff = 1;
        }
    }
    info->same = free_config && N > 1 && same;
    /* s = s0 balance_pow2(max|A_sample| (1/s0)[:, None] s0[None, :]) */
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) A[(size_t)i * n + j] = maxabs[(size_t)i * n + j] * (1.0 / s0[i]) * s0[j];
    ge_balance_pow2(A, n, 32, d, ework);
    for (i = 0; i < n; i++) s[i] = s0[i] * d[i];
    info->taylor_ok = info->tq * info->omega_max < 0.5;
    info->nt = 0;
    if (info->taylor_ok) { /* the stack's order: truncation below 1e-13 on the stiffest mode for |r| <= q */
        double x = info->tq * info->omega_max, term = x;
        int k = 1;
        while (term * x / (k + 1) > 1e-13 && k < 24) {
            k++;
            term *= x / k;
        }
        if ((double)(k + 1) * (double)N * (double)n * (double)n * 8.0 <= GE_T_STACK_MAX_BYTES) info->nt = k + 1;
    }
    if (info->stiff) {
        if (msg && msg_size)
            snprintf(msg, msg_size, "the system has real modes faster than 5/h = %.6g 1/s (e.g. overdamped "
                     "bearings): their slow-manifold projection is not native", 5.0 / h);
        return 1;
    }
    return 0;
}

/* [(q A_b)^k / k!], k = 0 .. nb - 1 (Tables._taylor_stack) of one matrix Ab = q A_b into out (nb n n) */
static void taylor_stack(const double *Ab, int n, int nb, double *out) {
    size_t nn = (size_t)n * (size_t)n, q;
    int k, i;
    for (q = 0; q < nn; q++) out[q] = 0.0;
    for (i = 0; i < n; i++) out[(size_t)i * n + i] = 1.0;
    for (k = 1; k < nb; k++) {
        double *mk = out + (size_t)k * nn;
        ge_matmul(Ab, mk - nn, mk, 1, n);
        for (q = 0; q < nn; q++) mk[q] /= (double)k;
    }
}

void ge_tables_block(const GmMatrices *mm, const GeTablesInfo *info, const double *K, const double *Kf,
                     const double *Kfp, const double *Kfg, int direction, size_t a, size_t b, double *A,
                     double *R_start, double *R_end, double *T_stack, double **Phi, double *work) {
    int n = info->n, i, j, lv, nb = GE_BOUNDARY_ORDER + 1;
    size_t nn = (size_t)n * (size_t)n, B = b - a, g, q;
    double sg = direction < 0 ? -1.0 : 1.0, tq = info->tq;
    double *abal = work, *unscale = work + B * nn, *lwork = unscale + nn, *aq = lwork + 4 * B * nn + nn;
    double *lev[GE_N_LEVELS];
    const double *s = info->state_scale;
    for (g = a; g < b; g++) ge_system_matrix(mm, n, K[g], sg * Kf[g], sg * Kfp[g], sg * Kfg[g], A + g * nn);
    for (q = 0; q < nn; q++) aq[q] = A[a * nn + q] * tq;
    taylor_stack(aq, n, nb, R_start);
    for (q = 0; q < nn; q++) aq[q] = A[(b - 1) * nn + q] * tq;
    taylor_stack(aq, n, nb, R_end);
    if (T_stack && info->nt > 0) /* per node: one product per term with (q A) of that node */
        for (g = a; g < b; g++) {
            for (q = 0; q < nn; q++) aq[q] = A[g * nn + q] * tq;
            taylor_stack(aq, n, info->nt, T_stack + g * (size_t)info->nt * nn);
        }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) unscale[(size_t)i * n + j] = s[i] * (1.0 / s[j]);
    if (info->same) { /* free flight: the exponential of node 0's matrix for every node */
        double *one[GE_N_LEVELS];
        ge_system_matrix(mm, n, K[0], sg * Kf[0], sg * Kfp[0], sg * Kfg[0], aq);
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) abal[(size_t)i * n + j] = aq[(size_t)i * n + j] * (1.0 / s[i]) * s[j];
        for (lv = 1; lv < GE_N_LEVELS; lv++) one[lv] = Phi[lv] + a * nn;
        one[0] = NULL;
        ge_levels(abal, 1, n, tq, unscale, one, lwork);
        for (lv = 1; lv < GE_N_LEVELS; lv++)
            for (g = a + 1; g < b; g++) memcpy(Phi[lv] + g * nn, Phi[lv] + a * nn, nn * sizeof *A);
        return;
    }
    for (g = 0; g < B; g++)
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                abal[g * nn + (size_t)i * n + j] = A[(a + g) * nn + (size_t)i * n + j] * (1.0 / s[i]) * s[j];
    lev[0] = NULL;
    for (lv = 1; lv < GE_N_LEVELS; lv++) lev[lv] = Phi[lv] + a * nn;
    ge_levels(abal, B, n, tq, unscale, lev, lwork);
}
