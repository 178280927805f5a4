/* The co-simulation master's step loop in C (binaries/linux64/libgearte_rigloop.so, loaded with ctypes by
 * cosim/rig_loop.py; no Python in here).
 *
 * The Python master (cosim/master.py) plans a topology once: for each component, in stepping order,
 * its runs of inputs (each run: consecutive columns of the record array, from row k or row k + 1),
 * its Real output block and its Integer output block. This loop executes that plan for steps
 * k0 .. k1 - 1 exactly as the master's generated Python loop does: per component, fmi2SetReal of
 * each run, fmi2DoStep(t_k, h, fmi2True), fmi2GetReal of the block into row k + 1, fmi2GetInteger
 * of the Integer block into row k + 1; the statuses of one component's calls are OR-ed (every call
 * is made) and the loop stops after the first component whose OR is above fmi2Warning. t_k is
 * t0 + k h, computed as the Python master does (one double product and one sum).
 *
 * The FMI functions are called through the pointers handed in (the entry points of each FMU's own
 * binary, whichever build), with that FMU's instance handle; this file calls nothing else, so it
 * needs no FMI header and no library. */
#include <stddef.h>

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

typedef int (*rl_set_real_fn)(void *c, const unsigned int *vr, size_t n, const double *values);
typedef int (*rl_get_real_fn)(void *c, const unsigned int *vr, size_t n, double *values);
typedef int (*rl_get_integer_fn)(void *c, const unsigned int *vr, size_t n, int *values);
typedef int (*rl_do_step_fn)(void *c, double t, double h, int no_set_prior_state);

/* One component of the plan (the layout of cosim/rig_loop.py's RlComponent: keep them equal). */
typedef struct {
    void *component;                  /* fmi2Component */
    rl_set_real_fn set_real;
    rl_get_real_fn get_real;
    rl_get_integer_fn get_integer;
    rl_do_step_fn do_step;
    long n_runs;                      /* runs of inputs set before the step */
    const long *run_row;              /* per run: 0 = row k, 1 = row k + 1 */
    const long *run_col;              /* per run: first column in the Real record */
    const long *run_len;              /* per run: number of values */
    const unsigned int *run_vr;       /* the runs' value references, concatenated */
    long n_out;                       /* Real outputs fetched after the step (0: no call) */
    long out_col;                     /* their first column */
    const unsigned int *out_vr;
    long n_iout;                      /* Integer outputs fetched after the step (0: no call) */
    long iout_col;
    const unsigned int *iout_vr;
} rl_component;

EXPORT const char *gearte_native_source_sha256(void);
EXPORT long gearte_rig_loop_abi(void);
EXPORT long gearte_rig_loop(const rl_component *comps, long n_comps, double *rec, long rec_stride,
                            int *irec, long irec_stride, long k0, long k1, double t0, double h,
                            long *fail_comp, int *fail_status);

const char *gearte_native_source_sha256(void) { return GEARTE_SOURCE_SHA256; }

/* The layout version of rl_component and of gearte_rig_loop's arguments (cosim/rig_loop.py checks it). */
long gearte_rig_loop_abi(void) { return 1; }

/* Run steps k0 .. k1 - 1. rec: the Real record, rec_stride doubles per row, row k holding the
 * outputs at t_k; irec likewise for Integers (irec_stride ints per row). Returns the step reached:
 * k1 when every step went through (*fail_comp = -1, *fail_status = 0), else the step k in which
 * component *fail_comp returned *fail_status (the OR of its calls' statuses, > fmi2Warning).
 * Returns -1 (nothing run) for arguments that cannot be a plan. */
long gearte_rig_loop(const rl_component *comps, long n_comps, double *rec, long rec_stride,
                     int *irec, long irec_stride, long k0, long k1, double t0, double h,
                     long *fail_comp, int *fail_status) {
    long k, ci, r;
    if (fail_comp) *fail_comp = -1;
    if (fail_status) *fail_status = 0;
    if (!comps || n_comps < 1 || !rec || rec_stride < 1 || irec_stride < 1 || !irec || k0 < 0 || k1 < k0 ||
        !fail_comp || !fail_status)
        return -1;
    for (k = k0; k < k1; k++) {
        const double t = t0 + (double)k * h;
        double *const r0 = rec + (size_t)k * (size_t)rec_stride;
        double *const r1 = r0 + rec_stride;
        int *const i1 = irec + (size_t)(k + 1) * (size_t)irec_stride;
        for (ci = 0; ci < n_comps; ci++) {
            const rl_component *c = &comps[ci];
            const unsigned int *vr = c->run_vr;
            int s = 0;
            for (r = 0; r < c->n_runs; r++) {
                const double *src = (c->run_row[r] ? r1 : r0) + c->run_col[r];
                s |= c->set_real(c->component, vr, (size_t)c->run_len[r], src);
                vr += c->run_len[r];
            }
            s |= c->do_step(c->component, t, h, 1);
            if (c->n_out > 0) s |= c->get_real(c->component, c->out_vr, (size_t)c->n_out, r1 + c->out_col);
            if (c->n_iout > 0)
                s |= c->get_integer(c->component, c->iout_vr, (size_t)c->n_iout, i1 + c->iout_col);
            if (s > 1) {
                *fail_comp = ci;
                *fail_status = s;
                return k;
            }
        }
    }
    return k1;
}
