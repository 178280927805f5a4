/* GearPairSimulator in C99 (simulator.h; gearte_physics/dynamics.py is the definition). */
#if !defined(_WIN32) && !defined(_DEFAULT_SOURCE)
#define _DEFAULT_SOURCE          /* mmap's MAP_ANONYMOUS under -std=c99 */
#endif
#include "simulator.h"

#ifdef _WIN32
#include <windows.h>
#else
#include <sys/mman.h>
#ifndef MAP_ANONYMOUS
#define MAP_ANONYMOUS MAP_ANON
#endif
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../../gearte_physics/_kernel/exact_step.h"
#include "../../gearte_physics/_kernel/linsolve.h"

#define TWO_PI 6.283185307179586
#define DISPLACEMENT_LIMIT_M 1.0   /* dynamics._DISPLACEMENT_LIMIT_M */

/* one exact_step.Tables: (h, configuration, direction), its blocks built on first use (ensure) */
struct GsTables {
    gk_tables desc;              /* what the kernel reads */
    double h;
    int config, direction;
    GeTablesInfo info;
    size_t N;
    int64_t n_seg;
    int64_t *canon, *owner_m;    /* per segment: the segment whose block it uses; its m */
    int64_t *built, *r_end, *r_start;
    double *seg_start, *seg_invdx, *seg_end;
    int64_t *seg_mmax, *seg_off;
    double *K, *Kf, *Kfp, *Kfg;  /* the blocks' coefficients, forward friction */
    double *Kfd;                 /* Kf with the direction applied (the kernel's) */
    double *A, *Phi[GE_N_LEVELS], *dPhi[5], *T_stack, *state_scale;
    double **R;                  /* per owner segment: R_start then R_end (2 nb n n) */
    size_t node_bytes, t_stack_bytes;   /* the size of A, each Phi and dPhi; of T_stack (big_zeroed) */
    size_t bytes;                /* resident estimate: the small arrays and the built blocks */
    uint64_t last_use;           /* GsSim.use_count when last fetched or its registry last left */
};

#define PAGE_BYTES 4096

/* n zero bytes in a mapping of their own, NULL if none: its pages are backed only once written (the
 * blocks a run never meets cost nothing, as exact_step._table_array), and go back to the system at
 * big_free whatever the allocator would keep (calloc's memory, reused after a free, is cleared
 * whole: every block resident) */
static void *big_zeroed(size_t n)
{
    if (n == 0)
        n = 1;
#if defined(__SANITIZE_ADDRESS__)
    return calloc(1, n);   /* (sanitize_check.sh: the allocator's red zones around every array) */
#elif defined(_WIN32)
    return VirtualAlloc(NULL, n, MEM_RESERVE | MEM_COMMIT, PAGE_READWRITE);
#else
    void *p = mmap(NULL, n, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    return p == MAP_FAILED ? NULL : p;
#endif
}

static void big_free(void *p, size_t n)
{
    if (!p)
        return;
#if defined(__SANITIZE_ADDRESS__)
    (void)n;
    free(p);
#elif defined(_WIN32)
    (void)n;
    VirtualFree(p, 0, MEM_RELEASE);
#else
    munmap(p, n == 0 ? 1 : n);
#endif
}

static void set_msg(char *msg, size_t size, const char *fmt, ...)
{
    va_list ap;
    if (!msg || !size)
        return;
    va_start(ap, fmt);
    vsnprintf(msg, size, fmt, ap);
    va_end(ap);
}

static void tables_free(GsTables *t)
{
    if (!t)
        return;
    free(t->canon);
    free(t->owner_m);
    free(t->built);
    free(t->r_end);
    free(t->r_start);
    free(t->seg_start);
    free(t->seg_invdx);
    free(t->seg_end);
    free(t->seg_mmax);
    free(t->seg_off);
    free(t->K);
    free(t->Kf);
    free(t->Kfp);
    free(t->Kfg);
    free(t->Kfd);
    big_free(t->A, t->node_bytes);
    for (int lv = 0; lv < GE_N_LEVELS; lv++)
        big_free(t->Phi[lv], t->node_bytes);
    for (int lv = 0; lv < 5; lv++)
        big_free(t->dPhi[lv], t->node_bytes);
    big_free(t->T_stack, t->t_stack_bytes);
    free(t->state_scale);
    if (t->R)
        for (int64_t g = 0; g < t->n_seg; g++)
            free(t->R[g]);
    free(t->R);
    free(t);
}

/* Tables.__init__ (exact_step.py): blocks shared by segments with the same (a, b, m) and node
 * coefficients, the coefficients concatenated over the blocks, ge_tables_init's decisions; no block
 * built. NULL with a message. */
static GsTables *tables_new(const GpModelView *V, int n, double h, int config, int direction, char *msg,
                            size_t msg_size)
{
    const gk_model *M = V->M;
    int64_t n_seg = M->n_seg, g, g0;
    int ci = config == BACK ? 16 : config;
    const double *const *coef = V->coef[ci];
    size_t nn = (size_t)n * (size_t)n, off = 0;
    GsTables *t = calloc(1, sizeof *t);
    if (!t)
        goto oom;
    t->h = h;
    t->config = config;
    t->direction = direction;
    t->n_seg = n_seg;
    t->canon = calloc((size_t)n_seg, sizeof *t->canon);
    t->owner_m = calloc((size_t)n_seg, sizeof *t->owner_m);
    t->built = calloc((size_t)n_seg, sizeof *t->built);
    t->r_end = calloc((size_t)n_seg, sizeof *t->r_end);
    t->r_start = calloc((size_t)n_seg, sizeof *t->r_start);
    t->seg_start = calloc((size_t)n_seg, sizeof *t->seg_start);
    t->seg_invdx = calloc((size_t)n_seg, sizeof *t->seg_invdx);
    t->seg_end = calloc((size_t)n_seg, sizeof *t->seg_end);
    t->seg_mmax = calloc((size_t)n_seg, sizeof *t->seg_mmax);
    t->seg_off = calloc((size_t)n_seg, sizeof *t->seg_off);
    t->R = calloc((size_t)n_seg, sizeof *t->R);
    if (!(t->canon && t->owner_m && t->built && t->r_end && t->r_start && t->seg_start && t->seg_invdx &&
          t->seg_end && t->seg_mmax && t->seg_off && t->R))
        goto oom;
    for (g = 0; g < n_seg; g++) {
        int64_t o = M->node_off[g], m = M->node_off[g + 1] - o - 1;
        double a = M->seg_a[g], b = V->seg_b[g];
        for (g0 = 0; g0 < g; g0++) {   /* first: the block key (a, b, m, coefficient bytes) */
            int64_t o0 = M->node_off[g0];
            if (t->canon[g0] != g0 || M->seg_a[g0] != a || V->seg_b[g0] != b || t->owner_m[g0] != m)
                continue;
            int same = 1;
            for (int q = 0; q < 4 && same; q++)
                same = memcmp(coef[q] + o, coef[q] + o0, (size_t)(m + 1) * sizeof(double)) == 0;
            if (same)
                break;
        }
        t->owner_m[g] = m;
        if (g0 == g) {
            t->canon[g] = g;
            t->seg_off[g] = (int64_t)off;
            off += (size_t)(m + 1);
        } else {
            t->canon[g] = g0;
            t->seg_off[g] = t->seg_off[g0];
        }
        t->seg_mmax[g] = m;
        t->seg_invdx[g] = (double)m / (b - a);
        t->seg_start[g] = (double)M->seg_n[g] * M->P + a;
        t->seg_end[g] = M->seg_end[g];
    }
    size_t N = t->N = off;
    t->K = malloc(N * sizeof(double));
    t->Kf = malloc(N * sizeof(double));
    t->Kfp = malloc(N * sizeof(double));
    t->Kfg = malloc(N * sizeof(double));
    t->Kfd = malloc(N * sizeof(double));
    t->state_scale = malloc((size_t)n * sizeof(double));
    if (!(t->K && t->Kf && t->Kfp && t->Kfg && t->Kfd && t->state_scale))
        goto oom;
    for (g = 0; g < n_seg; g++) {
        if (t->canon[g] != g)
            continue;
        size_t o = (size_t)M->node_off[g], m1 = (size_t)t->owner_m[g] + 1, d = (size_t)t->seg_off[g];
        memcpy(t->K + d, coef[0] + o, m1 * sizeof(double));
        memcpy(t->Kf + d, coef[1] + o, m1 * sizeof(double));
        memcpy(t->Kfp + d, coef[2] + o, m1 * sizeof(double));
        memcpy(t->Kfg + d, coef[3] + o, m1 * sizeof(double));
    }
    for (size_t i = 0; i < N; i++)
        t->Kfd[i] = direction < 0 ? -t->Kf[i] : t->Kf[i];
    t->info.state_scale = t->state_scale;
    {
        double *work = malloc((4 * nn + 3 * (size_t)n) * sizeof(double));
        if (!work)
            goto oom;
        int rc = ge_tables_init(V->mat, n, t->K, t->Kf, t->Kfp, t->Kfg, N, direction, h, config == FREE, &t->info,
                                work, msg, msg_size);
        free(work);
        if (rc != 0) {
            tables_free(t);
            return NULL;
        }
    }
    /* the arrays of every block (big_zeroed: pages untouched until a block is built, as _table_array) */
    t->node_bytes = N * nn * sizeof(double);
    t->A = big_zeroed(t->node_bytes);
    if (!t->A)
        goto oom;
    for (int lv = 1; lv < GE_N_LEVELS; lv++)
        if (!(t->Phi[lv] = big_zeroed(t->node_bytes)))
            goto oom;
    for (int lv = 1; lv < 5; lv++)
        if (!(t->dPhi[lv] = big_zeroed(t->node_bytes)))
            goto oom;
    if (t->info.nt > 0) {
        t->t_stack_bytes = N * (size_t)t->info.nt * nn * sizeof(double);
        if (!(t->T_stack = big_zeroed(t->t_stack_bytes)))
            goto oom;
    }
    /* the small arrays (the big ones count per built block: tables_ensure) */
    t->bytes = sizeof *t + (size_t)n_seg * (5 * sizeof(int64_t) + 5 * sizeof(double) + sizeof(double *)) +
               5 * N * sizeof(double) + (size_t)n * sizeof(double);
    gk_tables *d = &t->desc;
    d->n_nodes = (int64_t)N;
    d->direction = direction;
    d->has_stiff = 0;
    d->taylor_ok = t->info.taylor_ok;
    d->nt = t->info.nt;
    d->nb = GE_BOUNDARY_ORDER + 1;
    d->h = h;
    d->quantum = t->info.tq;
    d->omega_max = t->info.omega_max;
    for (int lv = 1; lv < GE_N_LEVELS; lv++)
        d->phi[lv] = t->Phi[lv];
    for (int lv = 1; lv < 5; lv++)
        d->dphi[lv] = t->dPhi[lv];
    d->t_stack = t->T_stack;
    d->built = t->built;
    d->r_end = t->r_end;
    d->r_start = t->r_start;
    d->A = t->A;
    d->K = t->K;
    d->Kf = t->Kfd;
    d->seg_start = t->seg_start;
    d->seg_invdx = t->seg_invdx;
    d->seg_end = t->seg_end;
    d->seg_mmax = t->seg_mmax;
    d->seg_off = t->seg_off;
    return t;
oom:
    tables_free(t);
    set_msg(msg, msg_size, "out of memory building the transition tables (h = %g s, configuration %d)", h, config);
    return NULL;
}

/* Tables.ensure(g); the bytes of a new block counted in t->bytes and s->table_bytes */
static int tables_ensure(GsSim *s, GsTables *t, int64_t g)
{
    const GpModelView *V = &s->V;
    if (t->built[g])
        return GS_OK;
    int64_t g0 = t->canon[g];
    int n = t->info.n;
    size_t nn = (size_t)n * (size_t)n, nb = GE_BOUNDARY_ORDER + 1;
    if (g0 != g) {
        if (tables_ensure(s, t, g0))
            return GS_ERROR;
        t->r_start[g] = t->r_start[g0];
        t->r_end[g] = t->r_end[g0];
        t->built[g] = 1;
        return GS_OK;
    }
    size_t a = (size_t)t->seg_off[g], b = a + (size_t)t->owner_m[g] + 1;
    double *R = malloc(2 * nb * nn * sizeof(double));
    double *work = malloc((6 * (b - a) * nn + 3 * nn) * sizeof(double));
    if (!R || !work) {
        free(R);
        free(work);
        set_msg(s->msg, GS_MSG, "out of memory building the transition tables of segment %ld", (long)g);
        return GS_ERROR;
    }
    ge_tables_block(V->mat, &t->info, t->K, t->Kf, t->Kfp, t->Kfg, t->direction, a, b, t->A, R, R + nb * nn,
                    t->T_stack, t->Phi, work);
    free(work);
    for (int lv = 1; lv < 5; lv++) {   /* Tables._fill_dphi */
        const double *P = t->Phi[lv];
        double *d = t->dPhi[lv];
        for (size_t i = a; i + 1 < b; i++)
            for (size_t q = 0; q < nn; q++)
                d[i * nn + q] = P[(i + 1) * nn + q] - P[i * nn + q];
        memset(d + (b - 1) * nn, 0, nn * sizeof(double));
    }
    t->R[g] = R;
    t->r_start[g] = (int64_t)(intptr_t)R;
    t->r_end[g] = (int64_t)(intptr_t)(R + nb * nn);
    t->built[g] = 1;
    /* the block's rows of A, 6 levels, 4 differences and the Taylor stack (each array's partial pages at
     * both ends counted whole), and its boundary remainders */
    size_t rows = (b - a) * nn * sizeof(double), blk = 11 * (rows + 2 * PAGE_BYTES) + 2 * nb * nn * sizeof(double);
    if (t->T_stack)
        blk += (size_t)t->info.nt * rows + 2 * PAGE_BYTES;
    t->bytes += blk;
    s->table_bytes += blk;
    return GS_OK;
}

/* the Tables whose descriptor is d (its first member) */
static GsTables *tables_of(const gk_tables *d) { return (GsTables *)(void *)(uintptr_t)d; }

/* the kernel's registry of (h, direction): found, or made in the slot of the least recently used other
 * registry, whose tables are then no longer in use (evictable, stamped with its last use); made current
 * in the use order */
static GsRegistry *registry(GsSim *s, double h, int direction)
{
    GsRegistry *r = NULL;
    for (int i = 0; i < GS_N_REGS && !r; i++)
        if (s->regs[i].used && s->regs[i].h == h && s->regs[i].direction == direction)
            r = &s->regs[i];
    if (!r) {
        for (int i = 0; i < GS_N_REGS; i++)
            if (!r || !s->regs[i].used || (r->used && s->regs[i].last_use < r->last_use))
                r = &s->regs[i];
        if (r->used)
            for (int c = 0; c < GS_N_CONFIGS; c++)
                if (r->reg[c] && tables_of(r->reg[c])->last_use < r->last_use)
                    tables_of(r->reg[c])->last_use = r->last_use;
        memset(r, 0, sizeof *r);
        r->used = 1;
        r->h = h;
        r->direction = direction;
    }
    r->last_use = ++s->use_count;
    return r;
}

/* whether Tables t is in one of the kept registries (in use: never evicted) */
static int in_use(const GsSim *s, const GsTables *t)
{
    int ci = t->config == BACK ? 16 : t->config;
    for (int i = 0; i < GS_N_REGS; i++)
        if (s->regs[i].used && s->regs[i].reg[ci] == &t->desc)
            return 1;
    return 0;
}

/* the bound: while every Tables together hold more than it, the least recently used one not in use goes */
static void trim_tables(GsSim *s)
{
    while ((double)s->table_bytes > s->table_bound_bytes) {
        size_t victim = s->n_tabs;
        for (size_t i = 0; i < s->n_tabs; i++)
            if (!in_use(s, s->tabs[i]) && (victim == s->n_tabs || s->tabs[i]->last_use < s->tabs[victim]->last_use))
                victim = i;
        if (victim == s->n_tabs)
            return;
        GsTables *t = s->tabs[victim];
        s->table_bytes -= t->bytes;
        s->tabs[victim] = s->tabs[--s->n_tabs];
        tables_free(t);
        s->evictions++;
    }
}

/* GearPairSimulator._get_tables(h, config, direction): found or built, segment S[G] built, registered */
static GsTables *get_tables(GsSim *s, double h, int config, int direction)
{
    GsTables *t = NULL;
    for (size_t i = 0; i < s->n_tabs; i++) {
        GsTables *c = s->tabs[i];
        if (c->h == h && c->config == config && c->direction == direction) {
            t = c;
            break;
        }
    }
    if (!t) {
        if (s->n_tabs == s->cap_tabs) {
            size_t cap = s->cap_tabs ? 2 * s->cap_tabs : 8;
            GsTables **a = realloc(s->tabs, cap * sizeof *a);
            if (!a) {
                set_msg(s->msg, GS_MSG, "out of memory");
                return NULL;
            }
            s->tabs = a;
            s->cap_tabs = cap;
        }
        t = tables_new(&s->V, s->n, h, config, direction, s->msg, GS_MSG);
        if (!t)
            return NULL;
        s->tabs[s->n_tabs++] = t;
        s->table_bytes += t->bytes;
        s->builds++;
    }
    t->last_use = ++s->use_count;
    if (tables_ensure(s, t, (int64_t)s->S[GK_S_G]))
        return NULL;
    GsRegistry *r = registry(s, h, direction);
    r->reg[config == BACK ? 16 : config] = &t->desc;
    trim_tables(s);
    return t;
}

static GsTables *find_tables(const GsSim *s, double h, int config, int direction)
{
    for (size_t i = 0; i < s->n_tabs; i++) {
        GsTables *c = s->tabs[i];
        if (c->h == h && c->config == config && c->direction == direction)
            return c;
    }
    return NULL;
}

/* the kernel's registry of the current (h, direction) into sim */
static int use_registry(GsSim *s)
{
    s->sim.reg = registry(s, s->h_cur, s->dir_cur)->reg;
    return GS_OK;
}

GsSim *gs_new(const GpModelView *V, double step_s, double max_substep_angle_rad, char *msg, size_t msg_size)
{
    if (!(isfinite(step_s) && step_s > 0.0 && step_s <= GS_MAX_STEP_S)) {
        set_msg(msg, msg_size, "step_s must be in (0, %g] s, got %.17g", GS_MAX_STEP_S, step_s);
        return NULL;
    }
    if (!(isfinite(max_substep_angle_rad) && max_substep_angle_rad > 0.0)) {
        set_msg(msg, msg_size, "max_substep_angle_rad must be > 0 rad, got %.17g", max_substep_angle_rad);
        return NULL;
    }
    if (V->M->n > NMAX) {
        set_msg(msg, msg_size, "the model has %ld states, the step kernel takes at most %d: not native",
                (long)V->M->n, NMAX);
        return NULL;
    }
    GsSim *s = calloc(1, sizeof *s);
    if (!s) {
        set_msg(msg, msg_size, "out of memory");
        return NULL;
    }
    s->V = *V;
    s->table_bound_bytes = GS_TABLE_BOUND_BYTES;
    s->n = (int)V->M->n;
    s->step_s = step_s;
    s->max_angle = max_substep_angle_rad;
    s->z = calloc((size_t)s->n, sizeof(double));
    if (!s->z) {
        free(s);
        set_msg(msg, msg_size, "out of memory");
        return NULL;
    }
    s->S[GK_S_CONFIG] = FULL;
    s->S[GK_S_MAX_ANGLE] = max_substep_angle_rad;
    s->S[GK_S_USE_CAREFUL] = 1.0;
    s->S[GK_S_H] = step_s;
    s->h_cur = step_s;
    s->dir_cur = 1;
    s->sim.M = V->M;
    s->sim.z = s->z;
    s->sim.S = s->S;
    s->sim.out = s->out;
    if (!get_tables(s, step_s, FULL, 1)) {
        set_msg(msg, msg_size, "%s", s->msg);
        gs_free(s);
        return NULL;
    }
    return s;
}

void gs_free(GsSim *s)
{
    if (!s)
        return;
    for (size_t i = 0; i < s->n_tabs; i++)
        tables_free(s->tabs[i]);
    free(s->tabs);
    free(s->z);
    free(s);
}

int gs_set_table_bound(GsSim *s, double bytes)
{
    if (!(bytes >= 0.0)) {
        set_msg(s->msg, GS_MSG, "the table bound must be a number of bytes >= 0 (or inf), got %.17g", bytes);
        return GS_ERROR;
    }
    s->table_bound_bytes = bytes;
    trim_tables(s);
    return GS_OK;
}

void gs_table_stats(const GsSim *s, double *stats)
{
    stats[0] = (double)s->table_bytes;
    stats[1] = s->table_bound_bytes;
    stats[2] = (double)s->n_tabs;
    stats[3] = (double)s->builds;
    stats[4] = (double)s->evictions;
    size_t used = 0;
    for (size_t i = 0; i < s->n_tabs; i++)
        if (in_use(s, s->tabs[i]))
            used += s->tabs[i]->bytes;
    stats[5] = (double)used;
}

const char *gs_message(const GsSim *s) { return s->msg; }
double gs_time(const GsSim *s) { return s->time; }
int gs_config(const GsSim *s) { return (int)s->S[GK_S_CONFIG]; }

/* MeshModel.segment_of */
static int64_t segment_of(const GpModelView *V, double theta)
{
    const gk_model *M = V->M;
    double t = fmod(theta, TWO_PI);
    if (t < 0.0)
        t += TWO_PI;
    double q = floor(t / M->P);
    int64_t n = q < (double)(M->z1 - 1) ? (int64_t)q : M->z1 - 1;
    int64_t g = n * V->seg_per_period;
    while (g + 1 < M->n_seg && M->seg_start[g + 1] <= t)
        g++;
    return g;
}

/* numpy.interp(x, xp, fp) for increasing xp (m1 points) */
static double np_interp(double x, const double *xp, const double *fp, int64_t m1)
{
    if (!(x >= xp[0]))
        return fp[0];
    if (x >= xp[m1 - 1])
        return fp[m1 - 1];
    int64_t lo = 0, hi = m1 - 1;
    while (hi - lo > 1) {
        int64_t mid = (lo + hi) / 2;
        if (xp[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    if (xp[lo] == x)
        return fp[lo];
    double slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo]);
    return slope * (x - xp[lo]) + fp[lo];
}

/* mesh_model.equilibrium_state(params, omega, tau_in, tau_load, theta_in = 0, config) into z */
static int equilibrium_state(GsSim *s, double omega, double tau_in, double tau_load, int config, double *z)
{
    const GpModelView *V = &s->V;
    const gk_model *M = V->M;
    const GmLayout *L = V->lay;
    int n = s->n, ci = config == BACK ? 16 : config;
    int64_t g = segment_of(V, 0.0), o = M->node_off[g], m1 = M->node_off[g + 1] - o;
    double phi = 0.0 - (double)M->seg_n[g] * M->P;
    double c[4];
    for (int q = 0; q < 4; q++)
        c[q] = np_interp(phi, M->node_phi + o, V->coef[ci][q] + o, m1);
    if (omega < 0.0) {   /* friction follows the sliding direction */
        c[1] = -c[1];
        c[2] = -c[2];
        c[3] = -c[3];
    }
    size_t nn = (size_t)n * (size_t)n;
    double *A = malloc(nn * sizeof(double) + 2 * (size_t)n * (size_t)n * sizeof(double) + 2 * (size_t)n * sizeof(double));
    if (!A) {
        set_msg(s->msg, GS_MSG, "out of memory");
        return GS_ERROR;
    }
    double *Msub = A + nn, *rhs = Msub + nn;
    ge_system_matrix(V->mat, n, c[0], c[1], c[2], c[3], A);
    for (int a = 0; a < n; a++)
        z[a] = 0.0;
    z[TH] = 0.0;
    z[OM] = omega;
    z[TIN] = tau_in;
    z[TLOAD] = tau_load;
    if (M->has_sources || (config == BACK && M->backlash != 0.0)) {
        double E[3];
        double om_g = omega * M->Rb1 / M->Rb2;
        gk_excitation_state(M, g, 0, config, 0.0, omega, 0.0, 0.0 * M->Rb1 / M->Rb2, om_g, E);
        z[E0] = E[0];
        z[E1] = E[1];
        z[E2] = E[2];
    }
    int el[NMAX], acc[NMAX], ne = 0;
    const int el0[5] = {XP, YP, XG, YG, U}, acc0[5] = {VXP, VYP, VXG, VYG, VU};
    for (int q = 0; q < 5; q++) {
        el[ne] = el0[q];
        acc[ne++] = acc0[q];
    }
    if (L->a_in >= 0) {
        el[ne] = L->a_in;
        acc[ne++] = L->va_in;
    }
    if (L->a_out >= 0) {
        el[ne] = L->a_out;
        acc[ne++] = L->va_out;
    }
    if (L->two_way)
        for (int q = 0; q < L->n_obs; q++) {
            el[ne] = L->w0 + q;
            acc[ne++] = L->w0 + q;
        }
    ge_rows_times(A, acc, ne, n, z, rhs);
    for (int i = 0; i < ne; i++) {
        rhs[i] = -rhs[i];
        for (int j = 0; j < ne; j++)
            Msub[i * ne + j] = A[(size_t)acc[i] * n + el[j]];
    }
    if (c[0] == 0.0) {
        /* no loaded pair (K = 0): numpy's lstsq, minimum norm. The mesh's rows and columns are then
         * exactly zero (TE's acceleration feels no mesh force, no force depends on TE): the zero columns'
         * unknowns are 0 (minimum norm), the zero rows' residual is the same for every solution, and the
         * rest is square and regular; any other rank deficiency is refused. */
        int keep_r[NMAX], keep_c[NMAX], nr = 0, nc = 0;
        for (int i = 0; i < ne; i++) {
            int zero = 1;
            for (int j = 0; j < ne && zero; j++)
                zero = Msub[i * ne + j] == 0.0;
            if (!zero)
                keep_r[nr++] = i;
        }
        for (int j = 0; j < ne; j++) {
            int zero = 1;
            for (int i = 0; i < ne && zero; i++)
                zero = Msub[i * ne + j] == 0.0;
            if (!zero)
                keep_c[nc++] = j;
        }
        double *R = malloc(((size_t)nr * (size_t)nr + (size_t)nr) * sizeof(double));
        if (nr != nc || !R) {
            free(R);
            free(A);
            set_msg(s->msg, GS_MSG, "the start in contact configuration %d has no loaded pair (K = 0) and a "
                    "rank-deficient equilibrium: its least-squares solution is not native", config);
            return GS_ERROR;
        }
        double *rb = R + (size_t)nr * nr;
        for (int i = 0; i < nr; i++) {
            rb[i] = rhs[keep_r[i]];
            for (int j = 0; j < nr; j++)
                R[i * nr + j] = Msub[keep_r[i] * ne + keep_c[j]];
        }
        int bad = ge_solve(R, rb, nr);
        for (int j = 0; j < ne; j++)
            rhs[j] = 0.0;
        for (int j = 0; j < nr && !bad; j++)
            rhs[keep_c[j]] = rb[j];
        free(R);
        if (bad) {
            free(A);
            set_msg(s->msg, GS_MSG, "the static equilibrium of contact configuration %d is singular", config);
            return GS_ERROR;
        }
    } else if (ge_solve(Msub, rhs, ne)) {
        free(A);
        set_msg(s->msg, GS_MSG, "the static equilibrium of contact configuration %d is singular", config);
        return GS_ERROR;
    }
    for (int i = 0; i < ne; i++)
        z[el[i]] = rhs[i];
    z[TH] = 0.0;
    if (L->n_obs && !L->two_way && V->obs_A && V->obs_B) {   /* the one-way chain's steady state */
        int no = L->n_obs;
        double u[4];
        ge_rows_times(V->mat->C_bearing, NULL, 4, n, z, u);
        double *Ah = malloc((size_t)no * no * sizeof(double)), *w = malloc((size_t)no * sizeof(double));
        if (!Ah || !w) {
            free(Ah);
            free(w);
            free(A);
            set_msg(s->msg, GS_MSG, "out of memory");
            return GS_ERROR;
        }
        memcpy(Ah, V->obs_A, (size_t)no * no * sizeof(double));
        ge_rows_times(V->obs_B, NULL, no, 4, u, w);
        if (ge_solve(Ah, w, no) == 0)   /* (Python: a singular A_h leaves the chain at 0) */
            for (int i = 0; i < no; i++)
                z[L->w0 + i] = -w[i];
        free(Ah);
        free(w);
    }
    free(A);
    return GS_OK;
}

/* a kernel entry that asked for tables (GK_TABLES): build them (Python: _get_tables + ensure) */
static int build_needed(GsSim *s)
{
    int cfg = (int)s->S[GK_S_NEED_CFG];
    int64_t g = (int64_t)s->S[GK_S_NEED_G];
    GsTables *t = get_tables(s, s->h_cur, cfg, s->dir_cur);
    if (!t)
        return GS_ERROR;
    if (tables_ensure(s, t, g))
        return GS_ERROR;
    trim_tables(s);
    return use_registry(s);
}

static int refresh_fresh(GsSim *s)
{
    for (int tries = 0; tries < 4; tries++) {
        int64_t rc = gk_refresh_excitation(&s->sim, 1);
        if (rc == 0)
            return GS_OK;
        if (rc != GK_TABLES) {
            set_msg(s->msg, GS_MSG, "the excitation at the start is over a broken tooth's gap segment: not native yet");
            return GS_ERROR;
        }
        if (build_needed(s))
            return GS_ERROR;
    }
    set_msg(s->msg, GS_MSG, "internal error: tables not found after building them");
    return GS_ERROR;
}

static int switch_config(GsSim *s, int64_t cfg)
{
    for (int tries = 0; tries < 4; tries++) {
        double keepS[GK_S_SIZE];
        memcpy(keepS, s->S, sizeof keepS);
        int64_t rc = gk_switch_config(&s->sim, cfg);
        if (rc == 0)
            return GS_OK;
        memcpy(s->S, keepS, sizeof keepS);
        if (rc != GK_TABLES) {
            set_msg(s->msg, GS_MSG, "contact configuration %ld at the start has tables the kernel cannot step "
                    "(stiff modes or no Taylor tables): not native", (long)cfg);
            return GS_ERROR;
        }
        if (build_needed(s))
            return GS_ERROR;
    }
    set_msg(s->msg, GS_MSG, "internal error: tables not found after building them");
    return GS_ERROR;
}

/* K of the current tables at the current angle (GearPairSimulator._coeffs_now()[0]) */
static double coeff_now(const GsSim *s)
{
    const gk_tables *T = s->sim.reg[(int)s->S[GK_S_CONFIG] == BACK ? 16 : (int)s->S[GK_S_CONFIG]];
    int64_t g = (int64_t)s->S[GK_S_G];
    double c = (s->z[TH] - s->S[GK_S_BASE] - T->seg_start[g]) * T->seg_invdx[g];
    int64_t i = c < 0.0 ? 0 : (c >= (double)T->seg_mmax[g] ? T->seg_mmax[g] - 1 : (int64_t)c);
    if (i >= T->seg_mmax[g])
        i = T->seg_mmax[g] - 1;
    double w = c - (double)i;
    i += T->seg_off[g];
    return T->K[i] + w * (T->K[i + 1] - T->K[i]);
}

int gs_initialise(GsSim *s, double omega, double tau_in, double tau_load)
{
    if (!(isfinite(omega) && isfinite(tau_in) && isfinite(tau_load))) {
        set_msg(s->msg, GS_MSG, "%s must be finite, got %.17g", !isfinite(omega) ? "omega_in_rad_s" :
                !isfinite(tau_in) ? "tau_in_Nm" : "tau_load_Nm",
                !isfinite(omega) ? omega : !isfinite(tau_in) ? tau_in : tau_load);
        return GS_ERROR;
    }
    int n = s->n;
    double *z = malloc((size_t)n * sizeof(double));
    double keepS[GK_S_SIZE];
    if (!z) {
        set_msg(s->msg, GS_MSG, "out of memory");
        return GS_ERROR;
    }
    memcpy(keepS, s->S, sizeof keepS);
    double h0 = s->h_cur;
    int d0 = s->dir_cur;
    /* a fresh start, as a new GearPairSimulator's: the tables of step_s, forward (an instance reused
     * after fmi2Reset starts as the pythonfmu slave's new simulator does) */
    s->h_cur = s->step_s;
    s->dir_cur = 1;
    s->initialised = 0;
    s->S[GK_S_G] = (double)segment_of(&s->V, 0.0);
    s->S[GK_S_BASE] = 0.0;
    s->time = 0.0;
    int cfg = FULL, tried[GS_N_CONFIGS] = {0};
    for (int it = 0; it < 6; it++) {
        tried[cfg == BACK ? 16 : cfg] = 1;
        if (equilibrium_state(s, omega, tau_in, tau_load, cfg, z))
            goto fail;
        s->S[GK_S_CONFIG] = cfg;
        if (!get_tables(s, s->h_cur, cfg, 1))
            goto fail;
        s->dir_cur = 1;
        memcpy(s->z, z, (size_t)n * sizeof(double));
        if (use_registry(s) || refresh_fresh(s))
            goto fail;
        int64_t key = gk_first_negative_margin(&s->sim, 0.0);
        if (key < 0)
            break;
        int64_t next = gk_config_after(cfg, key);
        if (tried[next == BACK ? 16 : next])
            break;
        cfg = (int)next;
    }
    for (int it = 0; it < 4; it++) {   /* _settle_config */
        int64_t key = gk_first_negative_margin(&s->sim, 0.0);
        if (key < 0)
            break;
        if (switch_config(s, gk_config_after((int64_t)s->S[GK_S_CONFIG], key)))
            goto fail;
    }
    s->S[GK_S_RING] = 0.0;
    s->S[GK_S_FAST_CONTACT] = (s->S[GK_S_EXC_ON] == 0.0 && (int)s->S[GK_S_CONFIG] == FULL) ? 1.0 : 0.0;
    s->S[GK_S_LAG_TAU] = 0.0;
    for (int q = 0; q < GS_N_ENERGY; q++)
        s->energy[q] = 0.0;
    s->K_last = coeff_now(s);
    s->initialised = 1;
    free(z);
    return GS_OK;
fail:
    memcpy(s->S, keepS, sizeof keepS);
    s->h_cur = h0;
    s->dir_cur = d0;
    free(z);
    return GS_ERROR;
}

/* GearPairSimulator._check_finite (after a step) */
static int check_finite(GsSim *s)
{
    const double *z = s->z;
    if (!(isfinite(z[TH]) && isfinite(z[OM]) && isfinite(z[U]) && isfinite(z[VU]))) {
        set_msg(s->msg, GS_MSG, "state became non-finite at t = %.6g s", s->time);
        return GS_ERROR;
    }
    if (!(-GS_OMEGA_LIMIT < z[OM] && z[OM] < GS_OMEGA_LIMIT)) {
        set_msg(s->msg, GS_MSG, "omega_in must stay within +-%g rad/s (model range), got %.6g rad/s at t = %.6g s",
                GS_OMEGA_LIMIT, z[OM], s->time);
        return GS_ERROR;
    }
    if (!(-GS_THETA_LIMIT < z[TH] && z[TH] < GS_THETA_LIMIT)) {
        set_msg(s->msg, GS_MSG, "theta_p must stay within +-%g rad (model range), got %.6g rad at t = %.6g s",
                GS_THETA_LIMIT, z[TH], s->time);
        return GS_ERROR;
    }
    return GS_OK;
}

static const char *bad_state_reason(int64_t k)
{
    static const char *const why[] = {"unknown reason", "segment index not an integer in [0, n_seg)",
                                      "contact configuration not one of 0..15 or 16 (back flank)",
                                      "state vector not finite", "theta_p out of the model range",
                                      "segment base out of the model range",
                                      "scalars (clock, lag, ring, excitation, step size) not finite or out of range",
                                      "resume point of the step (mode, level, substep) out of range"};
    return k >= 1 && k <= 7 ? why[k] : why[0];
}

static int not_native(GsSim *s, int64_t rc)
{
    const char *what = rc == GK_PYTHON || rc == GK_PYREST ? "a broken tooth's gap segment" :
                       rc == GK_CAREFUL ? "a careful substep the kernel hands back (reverse rotation, or tables "
                                          "without Taylor remainders)" :
                       rc == GK_RETRY ? "a substep the kernel hands back whole" : "an unknown return code";
    set_msg(s->msg, GS_MSG, "the step at t = %.6g s meets %s (kernel code %ld): not native yet", s->time, what,
            (long)rc);
    return GS_ERROR;
}

int gs_step(GsSim *s, double tau_in, double tau_load, double h)
{
    if (!s->initialised) {
        set_msg(s->msg, GS_MSG, "call initialise() before stepping or reading outputs");
        return GS_ERROR;
    }
    double *S = s->S;
    if (use_registry(s))
        return GS_ERROR;
    S[GK_S_TAU_IN] = tau_in;
    S[GK_S_TAU_LOAD] = tau_load;
    S[GK_S_H] = h;
    S[GK_S_MODE] = 0.0;
    int64_t rc = gk_step(&s->sim);
    if (rc == GK_SWITCH) {   /* the general path: inputs, direction, h */
        if (!(isfinite(tau_in) && isfinite(tau_load))) {
            set_msg(s->msg, GS_MSG, "inputs must be finite, got tau_in=%.17g, tau_load=%.17g", tau_in, tau_load);
            return GS_ERROR;
        }
        int direction = (s->z[OM] < 0.0 && s->V.M->mu > 0.0) ? -1 : 1;
        if (h != s->h_cur || direction != s->dir_cur) {
            if (!(isfinite(h) && h > 0.0 && h <= GS_MAX_STEP_S)) {
                set_msg(s->msg, GS_MSG, "h_s must be in (0, 1e-2] s, got %.17g", h);
                return GS_ERROR;
            }
            double h0 = s->h_cur;
            int d0 = s->dir_cur;
            if (!get_tables(s, h, (int)S[GK_S_CONFIG], direction))
                return GS_ERROR;
            s->h_cur = h;
            s->dir_cur = direction;
            if (use_registry(s)) {
                s->h_cur = h0;
                s->dir_cur = d0;
                return GS_ERROR;
            }
        }
        S[GK_S_TAU_IN] = tau_in;
        S[GK_S_TAU_LOAD] = tau_load;
        S[GK_S_H] = h;
        S[GK_S_MODE] = 0.0;
        rc = gk_step(&s->sim);
    }
    /* KernelDriver._kernel_after */
    while (rc == GK_TABLES) {
        int64_t k = (int64_t)S[GK_S_K], lv = (int64_t)S[GK_S_LV];
        if (build_needed(s))
            return GS_ERROR;
        S[GK_S_K0] = (double)k;
        S[GK_S_LV_IN] = (double)lv;
        S[GK_S_MODE] = 2.0;
        rc = gk_step(&s->sim);
    }
    if (rc == GK_BADSTATE) {
        set_msg(s->msg, GS_MSG, "the step kernel refused the simulator state at t = %.6g s: %s", s->time,
                bad_state_reason((int64_t)S[GK_S_K]));
        return GS_ERROR;
    }
    if (rc != GK_DONE && rc != GK_NONFINITE && rc != GK_OMEGA)
        return not_native(s, rc);
    s->time += h;
    if (rc != GK_DONE)
        return check_finite(s);
    return GS_OK;
}

int gs_outputs(GsSim *s, double *out)
{
    if (!s->initialised) {
        set_msg(s->msg, GS_MSG, "call initialise() before stepping or reading outputs");
        return GS_ERROR;
    }
    if (use_registry(s))
        return GS_ERROR;
    if (gk_outputs(&s->sim)) {
        set_msg(s->msg, GS_MSG, "the step kernel refused the simulator state at output_values: %s",
                bad_state_reason((int64_t)s->S[GK_S_K]));
        return GS_ERROR;
    }
    memcpy(out, s->out, GK_N_OUT * sizeof(double));
    return GS_OK;
}

size_t gs_state_size(const GsSim *s) { return (size_t)s->n + GS_HEAD + 15 + GS_N_ENERGY; }

int gs_get_state(const GsSim *s, double *st)
{
    if (!s->initialised)
        return GS_ERROR;
    int n = s->n;
    const double *S = s->S;
    memcpy(st, s->z, (size_t)n * sizeof(double));
    double *h = st + n;
    h[0] = S[GK_S_G];
    h[1] = S[GK_S_BASE];
    h[2] = s->K_last;
    h[3] = s->time;
    h[4] = S[GK_S_LAG_TAU];
    h[5] = S[GK_S_CONFIG];
    h[6] = S[GK_S_CLOCK];
    h[7] = S[GK_S_EXC_ON] != 0.0 ? 1.0 : 0.0;
    h[8] = (double)s->dir_cur;
    h[9] = S[GK_S_RING];
    double *e = h + GS_HEAD;
    for (int q = 0; q < 15; q++)
        e[q] = 0.0;
    if (S[GK_S_EXC_ON] != 0.0) {
        for (int j = 0; j < 4; j++)
            if (S[GK_S_EXC_PRES + j] != 0.0)
                for (int q = 0; q < 3; q++)
                    e[3 * j + q] = S[GK_S_EXC + 3 * j + q];
        for (int q = 0; q < 3; q++)
            e[12 + q] = S[GK_S_EXC + 12 + q];
    }
    memcpy(e + 15, s->energy, GS_N_ENERGY * sizeof(double));
    return GS_OK;
}

static const char *const STATE_NAMES[17] = {"x_p", "y_p", "x_g", "y_g", "TE (u)", "theta_p", "vx_p", "vy_p", "vx_g",
                                            "vy_g", "TE rate", "omega_p", "tau_in", "tau_load", "E0", "E1", "E2"};
static const char *const HEAD_NAMES[GS_HEAD] = {"segment", "segment base", "K_last", "time", "lag_tau",
                                                "configuration", "clock", "excitation flag", "direction", "ring"};

/* the name of value j of the state's layout (GearPairSimulator._state_name) */
static void state_name(const GsSim *s, size_t j, char *buf, size_t size)
{
    size_t n = (size_t)s->n;
    if (j < 17)
        snprintf(buf, size, "%s", STATE_NAMES[j]);
    else if (j < n)
        snprintf(buf, size, "z[%lu] (shaft or observer state)", (unsigned long)j);
    else if (j < n + GS_HEAD)
        snprintf(buf, size, "%s", HEAD_NAMES[j - n]);
    else if (j < n + GS_HEAD + 15)
        snprintf(buf, size, "excitation polynomial [%lu]", (unsigned long)(j - n - GS_HEAD));
    else
        snprintf(buf, size, "energy [%lu]", (unsigned long)(j - n - GS_HEAD - 15));
}

static int whole(double x, double lo, double hi) { return x >= lo && x <= hi && x == floor(x); }

/* the bound of |value j| a state may hold (beyond the Python's own checks: huge finite values are
 * refused, so that nothing overflows at the next step) and its unit */
static double slot_bound(const GsSim *s, size_t j, const char **unit)
{
    const GmLayout *L = s->V.lay;
    size_t n = (size_t)s->n;
    *unit = "";
    if (j < n) {
        int a = (int)j;
        if (a == XP || a == YP || a == XG || a == YG || a == U || a == E0) {
            *unit = " m";
            return DISPLACEMENT_LIMIT_M;
        }
        if (a == VXP || a == VYP || a == VXG || a == VYG || a == VU || a == E1) {
            *unit = " m/s";
            return GS_OMEGA_LIMIT;
        }
        if (a == E2) {
            *unit = " m/s2";
            return 1e12;
        }
        if (a == TIN || a == TLOAD) {
            *unit = " N.m";
            return 1e12;
        }
        if (a == L->a_in || a == L->a_out) {
            *unit = " rad";
            return 1e3;
        }
        if (a == L->va_in || a == L->va_out) {
            *unit = " rad/s";
            return GS_OMEGA_LIMIT;
        }
        return 1e12;   /* the observer chain's states */
    }
    return 1e12;       /* energies (J), excitation polynomials (m, m/s, m/s2) */
}

int gs_check_state(GsSim *s, const double *st, size_t size)
{
    size_t n = (size_t)s->n, need = gs_state_size(s), j;
    char name[64];
    const gk_model *M = s->V.M;
    if (size != need) {
        set_msg(s->msg, GS_MSG, "state must be a flat array of %lu values (no stiff-mode lags natively), got %lu",
                (unsigned long)need, (unsigned long)size);
        return GS_ERROR;
    }
    for (j = 0; j < size; j++)
        if (!isfinite(st[j])) {
            state_name(s, j, name, sizeof name);
            set_msg(s->msg, GS_MSG, "state value %s must be finite, got %.17g", name, st[j]);
            return GS_ERROR;
        }
    const double *h = st + n;
    double g = h[0], base = h[1], K_last = h[2], time = h[3], lag_tau = h[4], cfg = h[5], clock = h[6];
    double exc_on = h[7], direction = h[8], ring = h[9];
    if (!whole(g, 0.0, (double)(M->n_seg - 1))) {
        set_msg(s->msg, GS_MSG, "state segment index must be an integer in [0, %ld], got %.17g", (long)(M->n_seg - 1), g);
        return GS_ERROR;
    }
    if (!(whole(cfg, 0.0, 15.0) || cfg == BACK)) {
        set_msg(s->msg, GS_MSG, "state contact configuration must be one of 0..15 or %d, got %.17g", BACK, cfg);
        return GS_ERROR;
    }
    if (!(direction == -1.0 || direction == 1.0)) {
        set_msg(s->msg, GS_MSG, "state direction must be -1 or 1, got %.17g", direction);
        return GS_ERROR;
    }
    if (!(exc_on == 0.0 || exc_on == 1.0)) {
        set_msg(s->msg, GS_MSG, "state excitation flag must be 0 or 1, got %.17g", exc_on);
        return GS_ERROR;
    }
    if (!whole(ring, 0.0, GS_RING_STEPS)) {
        set_msg(s->msg, GS_MSG, "state ring count must be an integer in [0, %d], got %.17g", GS_RING_STEPS, ring);
        return GS_ERROR;
    }
    double th = st[TH], om = st[OM];
    if (!(fabs(th) < GS_THETA_LIMIT)) {
        set_msg(s->msg, GS_MSG, "state theta_p must be within +-%g rad, got %.17g", GS_THETA_LIMIT, th);
        return GS_ERROR;
    }
    if (!(fabs(om) < GS_OMEGA_LIMIT)) {
        set_msg(s->msg, GS_MSG, "state omega_p must be within +-%g rad/s, got %.17g", GS_OMEGA_LIMIT, om);
        return GS_ERROR;
    }
    for (j = 0; j < size; j++) {
        if (j == TH || j == OM || (j >= n && j < n + GS_HEAD))
            continue;
        const char *unit;
        double bound = slot_bound(s, j, &unit);
        if (!(fabs(st[j]) <= bound)) {
            state_name(s, j, name, sizeof name);
            set_msg(s->msg, GS_MSG, "state value %s must be within +-%g%s, got %.17g", name, bound, unit, st[j]);
            return GS_ERROR;
        }
    }
    double revs = base / TWO_PI;
    if (!(fabs(base) < GS_THETA_LIMIT + 2 * TWO_PI &&
          fabs(revs - nearbyint(revs)) <= 1e-9 * (fabs(revs) > 1.0 ? fabs(revs) : 1.0))) {
        set_msg(s->msg, GS_MSG, "state segment base must be a whole number of revolutions (2 pi k rad) within "
                "+-%g rad, got %.17g", GS_THETA_LIMIT, base);
        return GS_ERROR;
    }
    int64_t gi = (int64_t)g;
    double rel = th - base, tol = 1e-6 * (fabs(th) * 1e-9 > 1.0 ? fabs(th) * 1e-9 : 1.0);
    if (!(M->seg_start[gi] - tol <= rel && rel <= M->seg_end[gi] + tol)) {
        set_msg(s->msg, GS_MSG, "state theta_p - segment base = %.17g rad is outside segment %ld [%.17g, %.17g] rad",
                rel, (long)gi, M->seg_start[gi], M->seg_end[gi]);
        return GS_ERROR;
    }
    const char *names[4] = {"time", "clock", "K_last", "lag_tau"};
    double vals[4] = {time, clock, K_last, lag_tau}, his[4] = {1e12, 1e12, 1e12, GS_MAX_STEP_S};
    for (int q = 0; q < 4; q++)
        if (!(vals[q] >= 0.0 && vals[q] <= his[q])) {
            set_msg(s->msg, GS_MSG, "state %s must be in [0, %g], got %.17g", names[q], his[q], vals[q]);
            return GS_ERROR;
        }
    return GS_OK;
}

int gs_set_state(GsSim *s, const double *st, size_t size)
{
    if (gs_check_state(s, st, size))
        return GS_ERROR;
    int n = s->n;
    const double *h = st + n;
    double keepS[GK_S_SIZE];
    memcpy(keepS, s->S, sizeof keepS);
    int cfg = (int)h[5], direction = (int)h[8];
    int64_t g = (int64_t)h[0];
    /* the tables first (they may be refused: then nothing has changed) */
    s->S[GK_S_G] = (double)g;
    GsTables *t = find_tables(s, s->h_cur, cfg, direction);
    if (!t || !t->built[g]) {
        if (!get_tables(s, s->h_cur, cfg, direction)) {
            memcpy(s->S, keepS, sizeof keepS);
            return GS_ERROR;
        }
    } else {
        t->last_use = ++s->use_count;
        registry(s, s->h_cur, direction)->reg[cfg == BACK ? 16 : cfg] = &t->desc;
    }
    memcpy(s->z, st, (size_t)n * sizeof(double));
    double *S = s->S;
    S[GK_S_BASE] = h[1];
    s->K_last = h[2];
    s->time = h[3];
    S[GK_S_LAG_TAU] = h[4];
    S[GK_S_CONFIG] = (double)cfg;
    S[GK_S_CLOCK] = h[6];
    s->dir_cur = direction;
    S[GK_S_RING] = h[9];
    const double *e = h + GS_HEAD;
    S[GK_S_EXC_ON] = h[7];
    for (int j = 0; j < 4; j++) {
        int pres = h[7] != 0.0 && s->V.M->seg_slots[4 * g + j] != 0;
        S[GK_S_EXC_PRES + j] = pres ? 1.0 : 0.0;
        for (int q = 0; q < 3; q++)
            S[GK_S_EXC + 3 * j + q] = pres ? e[3 * j + q] : 0.0;
    }
    for (int q = 0; q < 3; q++)
        S[GK_S_EXC + 12 + q] = h[7] != 0.0 ? e[12 + q] : 0.0;
    memcpy(s->energy, e + 15, GS_N_ENERGY * sizeof(double));
    S[GK_S_FAST_CONTACT] = (h[7] == 0.0 && cfg == FULL) ? 1.0 : 0.0;
    s->initialised = 1;
    return GS_OK;
}
