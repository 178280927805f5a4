/* The shared FMI 2.0 co-simulation layer of the gearte native FMUs (see fmu.h). */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the variable table (variables.h) is defined here, once per binary */
#define GEARTE_DEFINE_VARIABLES
#include "fmu.h"
#include "wander.h"

/* ------------------------------------------------------------------ live pointers */
/* The instances and FMU states this library made and has not freed. A call with any other pointer (an
 * instance freed before, freed twice, or never one; an FMU state freed before) is refused (fmi2Error,
 * nothing logged: there is no instance to log through), never undefined behaviour. Every entry point
 * checks its component here before reading it. One lock for the library's instances (a spin lock on
 * GCC's __sync builtins: no thread library on either platform; held for a scan of a few pointers). */
typedef enum { LIVE_INSTANCE = 1, LIVE_STATE = 2 } LiveKind;
typedef struct { const void *p; LiveKind kind; } LivePointer;
static LivePointer *live_list;
static size_t live_n, live_cap;
static volatile int live_lock_word;

static void live_lock(void) {
    while (__sync_lock_test_and_set(&live_lock_word, 1))
        while (live_lock_word) {
        }
}
static void live_unlock(void) { __sync_lock_release(&live_lock_word); }

/* 0 if registered, 1 if out of memory */
static int live_add(const void *p, LiveKind kind) {
    int rc = 0;
    live_lock();
    if (live_n == live_cap) {
        size_t cap = live_cap ? 2 * live_cap : 16;
        LivePointer *a = (LivePointer *)realloc(live_list, cap * sizeof *a);
        if (!a) rc = 1;
        else {
            live_list = a;
            live_cap = cap;
        }
    }
    if (!rc) {
        live_list[live_n].p = p;
        live_list[live_n].kind = kind;
        live_n++;
    }
    live_unlock();
    return rc;
}

static int live_has(const void *p, LiveKind kind) {
    size_t i;
    int found = 0;
    if (!p) return 0;
    live_lock();
    for (i = 0; i < live_n && !found; i++) found = live_list[i].p == p && live_list[i].kind == kind;
    live_unlock();
    return found;
}

/* 1 if p was registered (and is no longer), 0 if it was not */
static int live_remove(const void *p, LiveKind kind) {
    size_t i;
    int found = 0;
    live_lock();
    for (i = 0; i < live_n; i++)
        if (live_list[i].p == p && live_list[i].kind == kind) {
            live_list[i] = live_list[--live_n];
            found = 1;
            break;
        }
    live_unlock();
    return found;
}

#ifndef MODEL_GUID
#error MODEL_GUID must be defined by the build (gearte_native/build.sh)
#endif
#ifndef GEARTE_SOURCE_SHA256
#error GEARTE_SOURCE_SHA256 must be defined by the build (gearte_native/build.sh)
#endif

/* the largest communication step accepted (s): gearte_fmi.Fmi2Slave.max_communication_step_s */
#define MAX_COMMUNICATION_STEP_S 10.0
/* refused doSteps logged before further ones are not: gearte_fmi.Fmi2Slave.max_repeated_messages */
#define MAX_REPEATED_MESSAGES 20u

/* the sources this binary was built from (gearte_native.source_sha256; checked by the tests) */
FMI2_EXPORT const char *gearte_native_source_sha256(void);
const char *gearte_native_source_sha256(void) { return GEARTE_SOURCE_SHA256; }

static const char *const LOG_CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                             "logStatusFatal", "logAll"};
#define N_LOG_CATEGORIES (sizeof LOG_CATEGORIES / sizeof LOG_CATEGORIES[0])

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};
static const char *const CAUSALITY_NAMES[] = {"parameter", "input", "output", "local"};
static const char *const PHASE_NAMES[] = {"instantiated", "initialization", "stepping", "terminated"};

/* doStep's currentCommunicationPoint must be the communication point reached (inst->t_s: the start time
 * plus the sum of the steps, in double precision) within TIME_REL_TOL |t| + TIME_ABS_TOL_S: a master's
 * own t_k (its sum of the same steps, or t0 + k h) differs from that sum by rounding only, at most
 * k eps |t| after k steps (1e-9 relative: 4.5e6 steps in the worst case, typically sqrt(k) eps |t|); a
 * skipped or repeated step is a whole step away (the pythonfmu build: gearte_fmi.slave.TIME_REL_TOL) */
#define TIME_REL_TOL 1e-9
#define TIME_ABS_TOL_S 1e-12
/* the largest |start time| and communication time (s): beyond, a 1e-4 s step is no longer a sum of
 * doubles exact to 0.1 % (eps(1e9 s) = 1.2e-7 s); the wander's time base has the same bound */
#define TIME_BOUND_S 1e9

/* ------------------------------------------------------------------ messages */

/* the message as a printf format with no conversion left, as the pythonfmu slaves pass it: each '%' of
 * the text doubled (the logger's printf then shows it once; a host that prints the raw text shows %%) */
static void log_status(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                       fmi2Status status, const char *msg) {
    char out[2 * MESSAGE_SIZE + 1];
    size_t i = 0;
    for (; *msg && i + 2 < sizeof out; msg++) {
        out[i++] = *msg;
        if (*msg == '%') out[i++] = '%';
    }
    out[i] = '\0';
    logger(env, name ? name : "", status, status == fmi2Discard ? "logStatusDiscard" : "logStatusError", out);
}

static void log_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, const char *msg) {
    log_status(logger, env, name, fmi2Error, msg);
}

void fmu_log_error(Instance *inst, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(inst->msg, sizeof inst->msg, fmt, ap);
    va_end(ap);
    log_to(inst->logger, inst->env, inst->name, inst->msg);
}

/* a double as Python's repr writes it (shortest text that reads back the same; 7000.0, 0.001, nan) */
void fmu_repr_double(double x, char *out, size_t n) {
    int prec;
    if (x != x) {
        snprintf(out, n, "nan");
        return;
    }
    if (x > DBL_MAX || x < -DBL_MAX) {
        snprintf(out, n, x > 0 ? "inf" : "-inf");
        return;
    }
    for (prec = 15; prec <= 17; prec++) {
        snprintf(out, n, "%.*g", prec, x);
        if (strtod(out, NULL) == x) break;
    }
    if (!strpbrk(out, ".e")) {
        size_t len = strlen(out);
        if (len + 2 < n) memcpy(out + len, ".0", 3);
    }
}

/* a bound as gearte_fmi writes it: integers as integers, reals with %g */
static void bound_text(const gv_variable *var, double x, char *out, size_t n) {
    if (var->type == GV_INTEGER)
        snprintf(out, n, "%.0f", x);
    else
        snprintf(out, n, "%g", x);
}

void fmu_range_text(const gv_variable *var, char *out, size_t n) {
    char lo[40], hi[40], unit[40] = "";
    if (var->unit[0] && strcmp(var->unit, "1") != 0) snprintf(unit, sizeof unit, " %s", var->unit);
    bound_text(var, var->min, lo, sizeof lo);
    bound_text(var, var->max, hi, sizeof hi);
    if (var->has_min && var->has_max)
        snprintf(out, n, "in [%s, %s]%s", lo, hi, unit);
    else if (var->has_min)
        snprintf(out, n, ">= %s%s", lo, unit);
    else if (var->has_max)
        snprintf(out, n, "<= %s%s", hi, unit);
    else
        snprintf(out, n, "finite");
}

/* append to a "; "-separated list of problems */
static void append(char *list, size_t n, const char *item) {
    size_t len = strlen(list);
    if (len > 0 && len + 2 < n) {
        memcpy(list + len, "; ", 3);
        len += 2;
    }
    if (len < n) snprintf(list + len, n - len, "%s", item);
}

/* ------------------------------------------------------------------ values and their rules */

static int finite(double x) { return x - x == 0.0; }

/* why x cannot be a value of var (in any phase): "" if it can */
static int value_problem(const gv_variable *var, double x, const char *what, char *why, size_t n) {
    char got[40];
    int ok;
    fmu_repr_double(x, got, sizeof got);
    switch (var->type) {
    case GV_STRING: ok = 1; break;
    case GV_REAL: ok = finite(x); break;
    case GV_INTEGER: ok = finite(x) && x == floor(x) && x >= -2147483648.0 && x <= 2147483647.0; break;
    default: ok = x == 0.0 || x == 1.0; break;
    }
    if (ok) return 0;
    snprintf(why, n, "the state's %s %s must be %s, got %s", what, var->name,
             var->type == GV_REAL ? "a finite number"
             : var->type == GV_INTEGER ? "an integer in [-2147483648, 2147483647]" : "true or false", got);
    return 1;
}

/* the range problems of every parameter (all of them, "; "-separated), then the model's own rules:
 * 0 if none */
static int parameter_problems(const double *v, char *why, size_t n) {
    size_t k;
    why[0] = '\0';
    for (k = 0; k < N_PARAMETER_RULES; k++) { /* gearte_fmi check_parameters, in the slave's order */
        const gv_rule *rule = &MODEL_PARAMETER_RULES[k];
        const gv_variable *var = &MODEL_VARIABLES[rule->vr];
        double x = v[rule->vr];
        char item[600], range[120], got[40];
        if (var->type != GV_REAL && var->type != GV_INTEGER) continue;
        fmu_repr_double(x, got, sizeof got);
        if (var->type == GV_INTEGER) snprintf(got, sizeof got, "%.0f", x);
        if (var->type == GV_REAL && !finite(x)) {
            snprintf(item, sizeof item, "parameter %s must be %s, got %s", var->name,
                     rule->allowed[0] ? rule->allowed : "a finite number", got);
            append(why, n, item);
        } else if (rule->has_unset && x == rule->unset) {
            continue;
        } else if ((rule->has_lo && !(x >= rule->lo)) || (rule->has_hi && !(x <= rule->hi))) {
            gv_variable ranged = *var;
            ranged.has_min = rule->has_lo;
            ranged.min = rule->lo;
            ranged.has_max = rule->has_hi;
            ranged.max = rule->hi;
            fmu_range_text(&ranged, range, sizeof range);
            snprintf(item, sizeof item, "parameter %s must be %s, got %s", var->name,
                     rule->allowed[0] ? rule->allowed : range, got);
            append(why, n, item);
        }
    }
    if (why[0]) return 1;
    return model_check_parameters(v, why, n);
}

int fmu_string_slot(int vr) {
    int k, slot = 0;
    if (vr < 0 || vr >= N_VARIABLES || MODEL_VARIABLES[vr].type != GV_STRING) return -1;
    for (k = 0; k < vr; k++)
        if (MODEL_VARIABLES[k].type == GV_STRING) slot++;
    return slot;
}

const char *fmu_string(const Instance *inst, int vr) {
    int slot = fmu_string_slot(vr);
    return slot < 0 ? "" : inst->str[slot];
}

/* a local String's value: the build (the native FMUs run no Python package) */
#define LOCAL_STRING_TEXT "gearte native (C99) build, sources sha256 " GEARTE_SOURCE_SHA256

static void set_start_values(Instance *inst) {
    size_t vr;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const gv_variable *var = &MODEL_VARIABLES[vr];
        inst->v[vr] = var->start;
        inst->bad[vr] = 0;
        inst->bad_value[vr] = 0.0;
        if (var->type == GV_STRING)
            snprintf(inst->str[fmu_string_slot((int)vr)], GV_STRING_SIZE, "%s",
                     var->causality == GV_LOCAL ? LOCAL_STRING_TEXT : var->start_text);
    }
    memset(inst->str_refused, 0, sizeof inst->str_refused);
    model_reset(inst);
    inst->phase = PHASE_INSTANTIATED;
    inst->init_failed = 0;
    inst->step_failed = 0;
    memset(inst->failure, 0, sizeof inst->failure);
    inst->n_refused = 0;
    inst->t_s = 0.0;
}

/* inst->failure = the formatted reason (cut to FAILURE_SIZE, marked "..."; a control character, which an
 * FMU state's check refuses, as '?'), the rest of it zeroed */
static void set_failure(Instance *inst, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static void set_failure(Instance *inst, const char *fmt, ...) {
    va_list ap;
    int len;
    memset(inst->failure, 0, sizeof inst->failure);
    va_start(ap, fmt);
    len = vsnprintf(inst->failure, sizeof inst->failure, fmt, ap);
    va_end(ap);
    if (len >= (int)sizeof inst->failure) memcpy(inst->failure + sizeof inst->failure - 4, "...", 4);
    for (char *q = inst->failure; *q; q++)
        if ((unsigned char)*q < 0x20 || *q == 0x7f) *q = '?';
}

double fmu_parameter_in_range(const Instance *inst, int vr) {
    const gv_variable *var = &MODEL_VARIABLES[vr];
    double v = inst->v[vr];
    if (!finite(v)) v = var->start;
    if (var->has_min && v < var->min) v = var->min;
    if (var->has_max && v > var->max) v = var->max;
    return v;
}

/* the first String parameter refused at fmi2SetString as too long, as "parameter <name> must be ...": 1,
 * or 0 if none */
static int refused_string(const Instance *inst, char *why, size_t n) {
    size_t vr;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        int slot = fmu_string_slot((int)vr);
        if (slot >= 0 && inst->str_refused[slot]) {
            snprintf(why, n, "parameter %s must be a text of at most %d bytes natively, got %lu bytes (refused "
                     "at fmi2SetString)", MODEL_VARIABLES[vr].name, GV_STRING_SIZE - 1, inst->str_refused[slot]);
            return 1;
        }
    }
    return 0;
}

static int any_bad_input(const Instance *inst) {
    size_t vr;
    for (vr = 0; vr < N_VARIABLES; vr++)
        if (inst->bad[vr]) return 1;
    return 0;
}

/* ------------------------------------------------------------------ call checks */

#define INSTANCE(c, fname)                                                                            \
    Instance *inst = (Instance *)(c);                                                                 \
    if (!live_has(inst, LIVE_INSTANCE)) return fmi2Error

#define REQUIRE_ARRAY(p, fname)                                                                       \
    do {                                                                                              \
        if (nvr > 0 && !(p)) {                                                                        \
            fmu_log_error(inst, "%s: argument %s must not be NULL when nvr = %lu", fname, #p,         \
                          (unsigned long)nvr);                                                        \
            return fmi2Error;                                                                         \
        }                                                                                             \
    } while (0)

static fmi2Status sequence_error(Instance *inst, const char *call, const char *allowed) {
    fmu_log_error(inst, "%s called in phase '%s': ignored (allowed %s; FMI 2.0 calling sequence)", call,
                  PHASE_NAMES[inst->phase], allowed);
    return fmi2Error;
}

/* "value reference 7 is not a Real variable ('pole_pairs' is an Integer parameter)" */
static void bad_reference(Instance *inst, const char *fname, fmi2ValueReference vr, const char *what,
                          const char *tail) {
    if (vr < N_VARIABLES)
        fmu_log_error(inst, "%s: value reference %u is not %s ('%s' is %s %s %s)%s", fname, vr, what,
                      MODEL_VARIABLES[vr].name, MODEL_VARIABLES[vr].type == GV_INTEGER ? "an" : "a",
                      TYPE_NAMES[MODEL_VARIABLES[vr].type],
                      CAUSALITY_NAMES[MODEL_VARIABLES[vr].causality], tail);
    else
        fmu_log_error(inst, "%s: value reference %u is not %s (no variable of %s has it (valid: 0..%d))%s",
                      fname, vr, what, MODEL_NAME, N_VARIABLES - 1, tail);
}

/* ------------------------------------------------------------------ lifecycle */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    char msg[MESSAGE_SIZE];
    Instance *inst;
    size_t len;
    (void)fmuResourceLocation; /* the native models read no resource files */
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (!instanceName) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: instanceName must not be NULL");
        log_to(functions->logger, functions->componentEnvironment, "", msg);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: %s is a co-simulation FMU, fmuType must be "
                 "fmi2CoSimulation (1), got %d", MODEL_NAME, (int)fmuType);
        log_to(functions->logger, functions->componentEnvironment, instanceName, msg);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: fmuGUID must be this FMU's %s (the GUID of its "
                 "modelDescription.xml), got %.80s", MODEL_GUID, fmuGUID ? fmuGUID : "NULL");
        log_to(functions->logger, functions->componentEnvironment, instanceName, msg);
        return NULL;
    }
    len = strlen(instanceName);
    inst = functions->allocateMemory ? (Instance *)functions->allocateMemory(1, sizeof *inst)
                                     : (Instance *)calloc(1, sizeof *inst);
    if (!inst) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: out of memory");
        log_to(functions->logger, functions->componentEnvironment, instanceName, msg);
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->logger = functions->logger;
    inst->allocate = functions->allocateMemory;
    inst->free_memory = functions->allocateMemory ? functions->freeMemory : NULL;
    inst->env = functions->componentEnvironment;
    inst->name = inst->allocate ? (char *)inst->allocate(len + 1, 1) : (char *)calloc(len + 1, 1);
    if (!inst->name) {
        if (inst->free_memory) inst->free_memory(inst); else free(inst);
        snprintf(msg, sizeof msg, "fmi2Instantiate: out of memory");
        log_to(functions->logger, functions->componentEnvironment, instanceName, msg);
        return NULL;
    }
    memcpy(inst->name, instanceName, len + 1);
    if (live_add(inst, LIVE_INSTANCE)) {
        if (inst->free_memory) { inst->free_memory(inst->name); inst->free_memory(inst); }
        else { free(inst->name); free(inst); }
        snprintf(msg, sizeof msg, "fmi2Instantiate: out of memory");
        log_to(functions->logger, functions->componentEnvironment, instanceName, msg);
        return NULL;
    }
    inst->logging_on = loggingOn != fmi2False;
    set_start_values(inst);
    return inst;
}

static void release(Instance *inst, void *p) {
    if (!p) return;
    if (inst->free_memory) inst->free_memory(p); else free(p);
}

static void *allocate(Instance *inst, size_t size) {
    void *p = inst->allocate ? inst->allocate(1, size) : calloc(1, size);
    if (p) memset(p, 0, size);
    return p;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!live_remove(inst, LIVE_INSTANCE)) return; /* freed before, or never an instance */
    model_free(inst);
    release(inst, inst->name);
    release(inst, inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t i, k;
    INSTANCE(c, "fmi2SetDebugLogging");
    if (nCategories > 0 && !categories) {
        fmu_log_error(inst, "fmi2SetDebugLogging: categories must not be NULL when nCategories = %lu",
                      (unsigned long)nCategories);
        return fmi2Error;
    }
    for (i = 0; i < nCategories; i++) {
        int known = 0;
        for (k = 0; k < N_LOG_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], LOG_CATEGORIES[k]) == 0) known = 1;
        if (!known) {
            fmu_log_error(inst, "fmi2SetDebugLogging: log category %.80s is not one of logStatusWarning, "
                          "logStatusDiscard, logStatusError, logStatusFatal, logAll",
                          categories[i] ? categories[i] : "NULL");
            return fmi2Error;
        }
    }
    inst->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE(c, "fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (inst->phase != PHASE_INSTANTIATED)
        return sequence_error(inst, "setupExperiment", "after fmi2Instantiate or fmi2Reset only");
    if (!(fabs(startTime) <= TIME_BOUND_S)) {
        char got[40];
        fmu_repr_double(startTime, got, sizeof got);
        fmu_log_error(inst, "startTime must be %s, got %s", finite(startTime) ? "within +-1e+09 s" : "finite", got);
        return fmi2Error;
    }
    inst->t_s = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE(c, "fmi2EnterInitializationMode");
    if (inst->phase != PHASE_INSTANTIATED)
        return sequence_error(inst, "enterInitializationMode", "after fmi2Instantiate or fmi2Reset only");
    inst->phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    char why[MESSAGE_SIZE];
    INSTANCE(c, "fmi2ExitInitializationMode");
    if (inst->phase != PHASE_INITIALIZATION)
        return sequence_error(inst, "exitInitializationMode", "after enterInitializationMode only");
    if (refused_string(inst, why, sizeof why - 200) || parameter_problems(inst->v, why, sizeof why - 200)) {
        inst->init_failed = 1;
        inst->phase = PHASE_TERMINATED;
        set_failure(inst, "%s", why);
        fmu_log_error(inst, "exitInitializationMode: %s. %s will not step: every doStep returns an error; "
                      "fix the parameter and reset or re-instantiate.", why, MODEL_NAME);
        return fmi2Error;
    }
    if (model_setup(inst, why, sizeof why - 200)) {
        inst->init_failed = 1;
        inst->phase = PHASE_TERMINATED;
        set_failure(inst, "%s", why);
        fmu_log_error(inst, "exitInitializationMode: %s. %s will not step: every doStep returns an error; "
                      "fix the parameter and reset or re-instantiate.", why, MODEL_NAME);
        return fmi2Error;
    }
    inst->phase = PHASE_STEPPING;
    inst->init_failed = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE(c, "fmi2Terminate");
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE(c, "fmi2Reset");
    set_start_values(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------------ get / set */

static void outputs_now(Instance *inst) {
    if (inst->phase != PHASE_STEPPING) model_outputs_before_init(inst);
}

static fmi2Status get_values(Instance *inst, const char *fname, gv_type type, const fmi2ValueReference vr[],
                             size_t nvr, double *out) {
    fmi2Status status = fmi2OK;
    size_t i;
    char what[40];
    outputs_now(inst);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARIABLES || MODEL_VARIABLES[vr[i]].type != type) {
            /* the texts of a message are made only when one is logged (a per-call snprintf cost as much as
             * the step of a light model) */
            snprintf(what, sizeof what, "a%s %s variable", type == GV_INTEGER ? "n" : "", TYPE_NAMES[type]);
            bad_reference(inst, fname, vr[i], what, "");
            out[i] = type == GV_REAL ? NAN : 0.0;
            status = fmi2Error;
        } else {
            out[i] = inst->v[vr[i]];
        }
    }
    return status;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    INSTANCE(c, "fmi2GetReal");
    REQUIRE_ARRAY(vr, "getReal");
    REQUIRE_ARRAY(value, "getReal");
    return get_values(inst, "getReal", GV_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    fmi2Status status = fmi2OK;
    size_t i;
    INSTANCE(c, "fmi2GetInteger");
    REQUIRE_ARRAY(vr, "getInteger");
    REQUIRE_ARRAY(value, "getInteger");
    for (i = 0; i < nvr; i++) {
        double x;
        fmi2Status s = get_values(inst, "getInteger", GV_INTEGER, &vr[i], 1, &x);
        if (s != fmi2OK) status = s;
        value[i] = (fmi2Integer)x; /* an Integer's value is always an integer in range (setInteger) */
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    fmi2Status status = fmi2OK;
    size_t i;
    INSTANCE(c, "fmi2GetBoolean");
    REQUIRE_ARRAY(vr, "getBoolean");
    REQUIRE_ARRAY(value, "getBoolean");
    for (i = 0; i < nvr; i++) {
        double x;
        fmi2Status s = get_values(inst, "getBoolean", GV_BOOLEAN, &vr[i], 1, &x);
        if (s != fmi2OK) status = s;
        value[i] = x != 0.0 ? fmi2True : fmi2False;
    }
    return status;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    size_t i;
    INSTANCE(c, "fmi2GetString");
    REQUIRE_ARRAY(vr, "getString");
    REQUIRE_ARRAY(value, "getString");
    fmi2Status status = fmi2OK;
    for (i = 0; i < nvr; i++) {
        int slot = vr[i] < N_VARIABLES ? fmu_string_slot((int)vr[i]) : -1;
        if (slot < 0) {
            bad_reference(inst, "getString", vr[i], "a String variable", "");
            value[i] = "";
            status = fmi2Error;
        } else {
            value[i] = inst->str[slot];
        }
    }
    return status;
}

/* Python's repr of a str for a message (the pythonfmu build's {value!r}): quoted with ' (with " where
 * the text holds ' and no "), backslash, the quote, \t \n \r and the other ASCII control characters
 * escaped, other bytes as they are (UTF-8 shows as itself); NULL as None; a text longer than the buffer
 * is cut, marked "..." */
static void repr_text(const char *t, char *out, size_t n) {
    char q;
    size_t k = 0;
    if (!t) {
        snprintf(out, n, "None");
        return;
    }
    q = strchr(t, '\'') && !strchr(t, '"') ? '"' : '\'';
    out[k++] = q;
    for (; *t && k + 8 < n; t++) {
        unsigned char ch = (unsigned char)*t;
        if (ch == '\\' || ch == (unsigned char)q) { out[k++] = '\\'; out[k++] = (char)ch; }
        else if (ch == '\n') { out[k++] = '\\'; out[k++] = 'n'; }
        else if (ch == '\r') { out[k++] = '\\'; out[k++] = 'r'; }
        else if (ch == '\t') { out[k++] = '\\'; out[k++] = 't'; }
        else if (ch < 0x20 || ch == 0x7f) k += (size_t)snprintf(out + k, n - k, "\\x%02x", ch);
        else out[k++] = (char)ch;
    }
    if (*t) { memcpy(out + k, "...", 3); k += 3; }
    out[k++] = q;
    out[k] = '\0';
}

/* set one value (already converted to double); 0 if refused (logged) */
static int set_value(Instance *inst, const char *fname, gv_type type, fmi2ValueReference vr, double x) {
    const gv_variable *var;
    char got[40], what[60];
    /* the texts of a message are made only when one is logged: the value's repr (up to three snprintf
     * and strtod of 17 digits for a full-precision input such as a torque from another FMU) cost per
     * call more than the step of a light model */
    if (vr >= N_VARIABLES || MODEL_VARIABLES[vr].type != type || MODEL_VARIABLES[vr].causality == GV_OUTPUT) {
        snprintf(what, sizeof what, "a settable %s variable (input or parameter)", TYPE_NAMES[type]);
        bad_reference(inst, fname, vr, what, ": ignored");
        return 0;
    }
    var = &MODEL_VARIABLES[vr];
    if (var->causality == GV_PARAMETER) {
        if (inst->phase != PHASE_INSTANTIATED && inst->phase != PHASE_INITIALIZATION &&
            var->variability != GV_TUNABLE) {
            /* the value as the pythonfmu build shows it: Python's repr of the int, bool or float */
            if (type == GV_INTEGER) snprintf(got, sizeof got, "%.0f", x);
            else if (type == GV_BOOLEAN) snprintf(got, sizeof got, "%s", x != 0.0 ? "True" : "False");
            else fmu_repr_double(x, got, sizeof got);
            fmu_log_error(inst, "parameter %s is fixed: it can only be set before exitInitializationMode "
                          "(got %s, ignored)", var->name, got);
            return 0;
        }
        inst->v[vr] = x;
        return 1;
    }
    if (!finite(x)) { /* an input: finite only */
        inst->bad[vr] = 1;
        inst->bad_value[vr] = x;
        fmu_repr_double(x, got, sizeof got);
        fmu_log_error(inst, "input %s must be a finite number%s%s%s, got %s: value ignored, doStep returns an "
                      "error until %s is finite", var->name, var->unit[0] ? " (" : "", var->unit,
                      var->unit[0] ? ")" : "", got, var->name);
        return 0;
    }
    inst->v[vr] = x;
    inst->bad[vr] = 0;
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    int ok = 1;
    size_t i;
    INSTANCE(c, "fmi2SetReal");
    REQUIRE_ARRAY(vr, "setReal");
    REQUIRE_ARRAY(value, "setReal");
    for (i = 0; i < nvr; i++) ok &= set_value(inst, "setReal", GV_REAL, vr[i], value[i]);
    return ok ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    int ok = 1;
    size_t i;
    INSTANCE(c, "fmi2SetInteger");
    REQUIRE_ARRAY(vr, "setInteger");
    REQUIRE_ARRAY(value, "setInteger");
    for (i = 0; i < nvr; i++) ok &= set_value(inst, "setInteger", GV_INTEGER, vr[i], (double)value[i]);
    return ok ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    int ok = 1;
    size_t i;
    INSTANCE(c, "fmi2SetBoolean");
    REQUIRE_ARRAY(vr, "setBoolean");
    REQUIRE_ARRAY(value, "setBoolean");
    for (i = 0; i < nvr; i++)
        ok &= set_value(inst, "setBoolean", GV_BOOLEAN, vr[i], value[i] != fmi2False ? 1.0 : 0.0);
    return ok ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    size_t i;
    INSTANCE(c, "fmi2SetString");
    REQUIRE_ARRAY(vr, "setString");
    REQUIRE_ARRAY(value, "setString");
    int ok = 1;
    for (i = 0; i < nvr; i++) {
        int slot = vr[i] < N_VARIABLES ? fmu_string_slot((int)vr[i]) : -1;
        const gv_variable *var = slot < 0 ? NULL : &MODEL_VARIABLES[vr[i]];
        if (!var || var->causality != GV_PARAMETER) {
            bad_reference(inst, "setString", vr[i], "a settable String variable (a parameter)", ": ignored");
            ok = 0;
        } else if (inst->phase != PHASE_INSTANTIATED && inst->phase != PHASE_INITIALIZATION &&
                   var->variability != GV_TUNABLE) {
            char text[400];
            repr_text(value[i], text, sizeof text);
            fmu_log_error(inst, "parameter %s is fixed: it can only be set before exitInitializationMode "
                          "(got %s, ignored)", var->name, text);
            ok = 0;
        } else if (!value[i]) {
            fmu_log_error(inst, "setString: the value of %s must be a text, got NULL (ignored)", var->name);
            ok = 0;
        } else if (strlen(value[i]) >= GV_STRING_SIZE) {
            inst->str_refused[slot] = (unsigned long)strlen(value[i]);
            fmu_log_error(inst, "parameter %s must be a text of at most %d bytes natively, got %lu bytes "
                          "(not taken: exitInitializationMode refuses it until %s is set again)", var->name,
                          GV_STRING_SIZE - 1, inst->str_refused[slot], var->name);
            ok = 0;
        } else {
            snprintf(inst->str[slot], GV_STRING_SIZE, "%s", value[i]);
            inst->str_refused[slot] = 0;
        }
    }
    return ok ? fmi2OK : fmi2Error;
}

/* ------------------------------------------------------------------ stepping */


static void block_reason(const Instance *inst, char *out, size_t n) {
    size_t vr;
    char text[300];
    if (inst->init_failed && refused_string(inst, text, sizeof text)) /* the String refused at setString */
        snprintf(out, n, "initialisation failed: %s", text);
    else if (inst->init_failed)
        snprintf(out, n, "initialisation failed: %s", inst->failure);
    else if (inst->phase == PHASE_INSTANTIATED || inst->phase == PHASE_INITIALIZATION)
        snprintf(out, n, "exitInitializationMode has not been called");
    else if (inst->phase == PHASE_TERMINATED)
        snprintf(out, n, "the instance is terminated");
    else if (inst->step_failed)
        snprintf(out, n, "an earlier step failed (%s); restore an FMU state or reset", inst->failure);
    else {
        snprintf(out, n, "non-finite input (");
        for (vr = 0; vr < N_VARIABLES; vr++)
            if (inst->bad[vr]) {
                char got[40], item[120];
                fmu_repr_double(inst->bad_value[vr], got, sizeof got);
                snprintf(item, sizeof item, "%s%s=%s", out[strlen(out) - 1] == '(' ? "" : ", ",
                         MODEL_VARIABLES[vr].name, got);
                strncat(out, item, n - strlen(out) - 1);
            }
        strncat(out, "); inputs must be finite numbers", n - strlen(out) - 1);
    }
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    char why[FAILURE_SIZE + 100], got[40];
    size_t vr;
    INSTANCE(c, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst->phase != PHASE_STEPPING || inst->step_failed || any_bad_input(inst)) {
        inst->n_refused++;
        if (inst->n_refused <= MAX_REPEATED_MESSAGES) {
            block_reason(inst, why, sizeof why);
            fmu_log_error(inst, "doStep at t=%.9g s refused: %s%s", currentCommunicationPoint, why,
                          inst->n_refused < MAX_REPEATED_MESSAGES ? "" : " (further refusals not logged)");
        }
        return fmi2Error;
    }
    if (!(communicationStepSize > 0.0 && communicationStepSize <= MAX_COMMUNICATION_STEP_S)) {
        fmu_repr_double(communicationStepSize, got, sizeof got);
        fmu_log_error(inst, "doStep at t=%.9g s refused: communicationStepSize must be in (0, %g] s, got %s "
                      "(state kept)", currentCommunicationPoint, MAX_COMMUNICATION_STEP_S, got);
        return fmi2Error;
    }
    if (!(fabs(currentCommunicationPoint - inst->t_s) <= TIME_REL_TOL * fabs(inst->t_s) + TIME_ABS_TOL_S)) {
        fmu_log_error(inst, "fmi2DoStep from t = %.10g s, the %s is at t = %.10g s",
                      isnan(currentCommunicationPoint) ? fabs(currentCommunicationPoint) : currentCommunicationPoint,
                      MODEL_NAME, inst->t_s);
        return fmi2Error;
    }
    why[0] = '\0';
    if (model_step(inst, currentCommunicationPoint, communicationStepSize, why, sizeof why) != 0) {
        inst->step_failed = 1;
        set_failure(inst, "at t=%.9g s: %s", currentCommunicationPoint, why);
        fmu_log_error(inst, "doStep at t=%.9g s failed: %s. The instance refuses further steps until an FMU "
                      "state is restored or it is reset.", currentCommunicationPoint, why);
        return fmi2Error;
    }
    for (vr = 0; vr < N_VARIABLES; vr++)
        if (MODEL_VARIABLES[vr].causality == GV_OUTPUT && !finite(inst->v[vr])) {
            inst->step_failed = 1;
            set_failure(inst, "at t=%.9g s: the model diverged (non-finite output %s)", currentCommunicationPoint,
                        MODEL_VARIABLES[vr].name);
            fmu_log_error(inst, "doStep at t=%.9g s failed: the model diverged (non-finite output %s). The "
                          "instance refuses further steps until an FMU state is restored or it is reset.",
                          currentCommunicationPoint, MODEL_VARIABLES[vr].name);
            return fmi2Error;
        }
    inst->t_s += communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    INSTANCE(c, "fmi2CancelStep");
    fmu_log_error(inst, "fmi2CancelStep: doStep never runs asynchronously (canRunAsynchronuously=false)");
    return fmi2Error;
}

/* FMI 2.0 (4.2.3): a status kind that is not available is answered with fmi2Discard; doStep never runs
 * asynchronously (canRunAsynchronuously=false), so fmi2DoStepStatus and fmi2PendingStatus never are;
 * fmi2LastSuccessfulTime (the communication point reached) and fmi2Terminated (false: the FMU never asks
 * to stop) are. The same answers and texts as the pythonfmu build's export library. */
static const char *status_kind_name(fmi2StatusKind k) {
    switch (k) {
    case fmi2DoStepStatus: return "fmi2DoStepStatus";
    case fmi2PendingStatus: return "fmi2PendingStatus";
    case fmi2LastSuccessfulTime: return "fmi2LastSuccessfulTime";
    case fmi2Terminated: return "fmi2Terminated";
    }
    return "(unknown)";
}

/* fmi2Error (value NULL) or fmi2Discard (kind not available), logged; fmi2OK if the caller may answer */
static fmi2Status status_inquiry(Instance *inst, const char *fname, fmi2StatusKind k, const void *value,
                                 int available) {
    if (!value) {
        fmu_log_error(inst, "%s: argument value must not be NULL", fname);
        return fmi2Error;
    }
    if (available) return fmi2OK;
    snprintf(inst->msg, sizeof inst->msg, "%s: status kind %s (%d) is not available (doStep runs synchronously: "
             "canRunAsynchronuously=false)", fname, status_kind_name(k), (int)k);
    log_status(inst->logger, inst->env, inst->name, fmi2Discard, inst->msg);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    INSTANCE(c, "fmi2GetStatus");
    return status_inquiry(inst, "fmi2GetStatus", s, value, 0);
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    fmi2Status q;
    INSTANCE(c, "fmi2GetRealStatus");
    q = status_inquiry(inst, "fmi2GetRealStatus", s, value, s == fmi2LastSuccessfulTime);
    if (q == fmi2OK) *value = inst->t_s;
    return q;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    INSTANCE(c, "fmi2GetIntegerStatus");
    return status_inquiry(inst, "fmi2GetIntegerStatus", s, value, 0);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    fmi2Status q;
    INSTANCE(c, "fmi2GetBooleanStatus");
    q = status_inquiry(inst, "fmi2GetBooleanStatus", s, value, s == fmi2Terminated);
    if (q == fmi2OK) *value = fmi2False;
    return q;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    INSTANCE(c, "fmi2GetStringStatus");
    return status_inquiry(inst, "fmi2GetStringStatus", s, value, 0);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    INSTANCE(c, "fmi2GetDirectionalDerivative");
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    fmu_log_error(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    INSTANCE(c, "fmi2SetRealInputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    fmu_log_error(inst, "fmi2SetRealInputDerivatives: inputs are held over a step (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    INSTANCE(c, "fmi2GetRealOutputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    fmu_log_error(inst, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

/* ------------------------------------------------------------------ FMU state */

/* a state slot beyond these was not written by this FMU: refused (s) */
#define TIME_BASE_BOUND_S 1e9

int fmu_slot_problem(const double *s, int k, double lo, double hi, const char *unit, char *why, size_t n) {
    char got[40], a[40], b[40];
    if (s[k] >= lo && s[k] <= hi) return 0;
    fmu_repr_double(s[k], got, sizeof got);
    snprintf(a, sizeof a, "%.17g", lo);
    snprintf(b, sizeof b, "%.17g", hi);
    snprintf(why, n, "the state's %s must be in [%s, %s] %s, got %s", MODEL_STATE_NAMES[k], a, b, unit, got);
    return 1;
}

int fmu_time_base_problem(const double *s, int k, char *why, size_t n) {
    static const char *const rule[] = {"", "in [0, 1e9] s", "an integer in [0, 4096]", "-1 or in (0, 10] s"};
    char got[40];
    int bad = gw_check_state(s + k, TIME_BASE_BOUND_S, MAX_COMMUNICATION_STEP_S);
    if (!bad) return 0;
    fmu_repr_double(s[k + bad - 1], got, sizeof got);
    snprintf(why, n, "the state's %s must be %s, got %s (a wander's time base t0 + i h)",
             MODEL_STATE_NAMES[k + bad - 1], rule[bad], got);
    return 1;
}

#define SNAPSHOT_MAGIC 0x47454152u /* "GEAR" */

typedef struct {
    unsigned magic;
    int phase, init_failed, step_failed;
    double t_s;
    double v[N_VARIABLES];
    unsigned char bad[N_VARIABLES];
    double bad_value[N_VARIABLES];
    char str[N_STRING_SLOTS][GV_STRING_SIZE];
    double s[N_MODEL_STATE];
    char failure[FAILURE_SIZE];
} Snapshot;

/* the serialized form: this header text, then the Snapshot's fields in order, each little-endian
 * (int32 for the ints, IEEE 754 binary64 for the doubles, one byte per flag, the texts as their bytes) */
#define SERIAL_HEADER "GEARTE-NATIVE-FMUSTATE/1 " MODEL_NAME " " MODEL_GUID "\n"
#define SERIAL_HEADER_SIZE (sizeof SERIAL_HEADER - 1)
#define SERIAL_SIZE (SERIAL_HEADER_SIZE + 4 * 4 + 8 * N_VARIABLES + N_VARIABLES + 8 * N_VARIABLES + \
                     (size_t)GV_STRING_SIZE * N_STRING_VARIABLES + 8 * N_MODEL_STATE + 8 + FAILURE_SIZE)

/* why snapshot s cannot be restored into this FMU ("" if it can): every slot checked */
static int snapshot_problem(Instance *inst, const Snapshot *s, char *why, size_t n) {
    size_t vr;
    int params_valid;
    if (s->magic != SNAPSHOT_MAGIC) {
        snprintf(why, n, "not an FMU state of %s", MODEL_NAME);
        return 1;
    }
    if (s->phase < PHASE_INSTANTIATED || s->phase > PHASE_TERMINATED) {
        snprintf(why, n, "unknown phase %d in the state (0..3)", s->phase);
        return 1;
    }
    if ((s->init_failed != 0 && s->init_failed != 1) || (s->step_failed != 0 && s->step_failed != 1)) {
        snprintf(why, n, "the state's failure flags must be 0 or 1");
        return 1;
    }
    if (s->init_failed && s->phase != PHASE_TERMINATED) {
        snprintf(why, n, "a state with a failed initialisation must be in phase 'terminated', not '%s'",
                 PHASE_NAMES[s->phase]);
        return 1;
    }
    if (s->step_failed && s->phase != PHASE_STEPPING && s->phase != PHASE_TERMINATED) {
        snprintf(why, n, "a state with a failed step must be in phase 'stepping' or 'terminated', not '%s'",
                 PHASE_NAMES[s->phase]);
        return 1;
    }
    if (!(fabs(s->t_s) <= TIME_BOUND_S)) {
        char got[40];
        fmu_repr_double(s->t_s, got, sizeof got);
        snprintf(why, n, "the state's communication time must be within +-%g s, got %s", TIME_BOUND_S, got);
        return 1;
    }
    {   /* the reason of the failure: a text (no control characters) if it failed, else empty */
        const char *end = (const char *)memchr(s->failure, '\0', FAILURE_SIZE), *q;
        int failed = s->init_failed || s->step_failed, printable = end != NULL;
        for (q = s->failure; printable && q < end; q++) printable = (unsigned char)*q >= 0x20 && *q != 0x7f;
        if (!printable || (failed ? end == s->failure : end != s->failure)) {
            snprintf(why, n, "the state's failure reason must be %s", failed
                     ? "a text of at most 511 bytes without control characters (the state records a failure)"
                     : "empty (the state records no failure)");
            return 1;
        }
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const gv_variable *var = &MODEL_VARIABLES[vr];
        const char *what = var->causality == GV_PARAMETER ? "parameter"
                           : var->causality == GV_INPUT  ? "input" : "output";
        char got[40], a[40], b[40];
        if (var->type == GV_STRING) {   /* (its value is the text slot's; this slot holds the start, 0) */
            if (s->v[vr] != var->start) {
                fmu_repr_double(s->v[vr], got, sizeof got);
                snprintf(why, n, "the state's numeric slot of String %s %s must be 0, got %s", what, var->name, got);
                return 1;
            }
        } else if (value_problem(var, s->v[vr], what, why, n)) {
            return 1;
        }
        if (var->causality != GV_PARAMETER && ((var->has_min && !(s->v[vr] >= var->min)) ||
                                               (var->has_max && !(s->v[vr] <= var->max)))) {
            /* (the parameters' ranges: the rules below, in phase stepping) */
            fmu_repr_double(s->v[vr], got, sizeof got);
            snprintf(a, sizeof a, "%.17g", var->has_min ? var->min : -DBL_MAX);
            snprintf(b, sizeof b, "%.17g", var->has_max ? var->max : DBL_MAX);
            snprintf(why, n, "the state's %s %s must be in its declared range [%s, %s], got %s", what, var->name,
                     a, b, got);
            return 1;
        }
        if (s->bad[vr] > 1 || (s->bad[vr] && var->causality != GV_INPUT)) {
            snprintf(why, n, "the state's refused-input flag of %s must be %s", var->name,
                     var->causality == GV_INPUT ? "0 or 1" : "0 (not an input)");
            return 1;
        }
        /* the refused value of an input: non-finite (setReal refuses only those) if refused, else 0 */
        if (s->bad[vr] ? finite(s->bad_value[vr]) : s->bad_value[vr] != 0.0) {
            fmu_repr_double(s->bad_value[vr], got, sizeof got);
            snprintf(why, n, "the state's refused value of %s must be %s, got %s", var->name,
                     s->bad[vr] ? "non-finite (the input was refused as such)" : "0 (no value refused)", got);
            return 1;
        }
    }
#if N_STRING_VARIABLES > 0 /* (the models without Strings: no loop to warn about) */
    for (int k = 0; k < N_STRING_VARIABLES; k++)
        if (memchr(s->str[k], '\0', GV_STRING_SIZE) == NULL) {
            snprintf(why, n, "the state's String value %d is not a text of at most %d bytes", k, GV_STRING_SIZE - 1);
            return 1;
        }
#endif
#if N_STRING_VARIABLES > 0
    for (vr = 0; vr < N_VARIABLES; vr++)
        if (MODEL_VARIABLES[vr].type == GV_STRING && MODEL_VARIABLES[vr].causality == GV_LOCAL &&
            strcmp(s->str[fmu_string_slot((int)vr)], LOCAL_STRING_TEXT) != 0) {
            snprintf(why, n, "the state's %s must be this build's (%s)", MODEL_VARIABLES[vr].name, LOCAL_STRING_TEXT);
            return 1;
        }
#endif
    if (s->phase == PHASE_STEPPING && parameter_problems(s->v, why, n)) return 1;
    params_valid = !parameter_problems(s->v, why, n);
    why[0] = '\0';
    if (model_check_state(inst, s->v, (const char (*)[GV_STRING_SIZE])s->str, s->phase, params_valid, s->s, why, n))
        return 1;
    return s->phase == PHASE_STEPPING && model_check_outputs(s->v, s->s, why, n);
}

int fmu_output_problem(const double *v, int vr, double bound, const char *why_bound, char *why, size_t n) {
    char got[40];
    if (fabs(v[vr]) <= bound) return 0;
    fmu_repr_double(v[vr], got, sizeof got);
    snprintf(why, n, "the state's output %s must be within +-%.17g %s (%s), got %s", MODEL_VARIABLES[vr].name, bound,
             MODEL_VARIABLES[vr].unit, why_bound, got);
    return 1;
}

static void take_snapshot(const Instance *inst, Snapshot *s) {
    s->magic = SNAPSHOT_MAGIC;
    s->phase = (int)inst->phase;
    s->init_failed = inst->init_failed;
    s->step_failed = inst->step_failed;
    s->t_s = inst->t_s;
    memcpy(s->v, inst->v, sizeof s->v);
    memcpy(s->bad, inst->bad, sizeof s->bad);
    memcpy(s->bad_value, inst->bad_value, sizeof s->bad_value);
    memcpy(s->str, inst->str, sizeof s->str);
    model_get_state(inst, s->s);
    memcpy(s->failure, inst->failure, sizeof s->failure);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Snapshot *s;
    INSTANCE(c, "fmi2GetFMUstate");
    if (!FMUstate) {
        fmu_log_error(inst, "getFMUstate: argument FMUstate must not be NULL");
        return fmi2Error;
    }
    s = (Snapshot *)*FMUstate;
    if (s && (!live_has(s, LIVE_STATE) || s->magic != SNAPSHOT_MAGIC)) {
        fmu_log_error(inst, "getFMUstate: *FMUstate is not an FMU state of %s (pass NULL for a new one)",
                      MODEL_NAME);
        return fmi2Error;
    }
    if (!s) {
        s = (Snapshot *)allocate(inst, sizeof *s);
        if (s && live_add(s, LIVE_STATE)) {
            release(inst, s);
            s = NULL;
        }
    }
    if (!s) {
        fmu_log_error(inst, "getFMUstate: out of memory");
        return fmi2Error;
    }
    take_snapshot(inst, s);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    const Snapshot *s = (const Snapshot *)FMUstate;
    char why[MESSAGE_SIZE - 100];
    INSTANCE(c, "fmi2SetFMUstate");
    if (!s) {
        fmu_log_error(inst, "setFMUstate refused: the state is NULL (instance unchanged)");
        return fmi2Error;
    }
    if (!live_has(s, LIVE_STATE)) {
        fmu_log_error(inst, "setFMUstate refused: not an FMU state of %s (freed, or never one; instance "
                      "unchanged)", MODEL_NAME);
        return fmi2Error;
    }
    if (snapshot_problem(inst, s, why, sizeof why)) {
        fmu_log_error(inst, "setFMUstate refused: %s (instance unchanged)", why);
        return fmi2Error;
    }
    memcpy(inst->v, s->v, sizeof inst->v);
    memcpy(inst->str, s->str, sizeof inst->str);
    memcpy(inst->bad, s->bad, sizeof inst->bad);
    memcpy(inst->bad_value, s->bad_value, sizeof inst->bad_value);
    inst->phase = (Phase)s->phase;
    inst->init_failed = s->init_failed;
    inst->step_failed = s->step_failed;
    inst->t_s = s->t_s;
    memcpy(inst->failure, s->failure, sizeof inst->failure);
    inst->n_refused = 0;
    if (inst->phase == PHASE_STEPPING) {
        size_t vr;
        double out[N_VARIABLES];
        memcpy(out, s->v, sizeof out);
        /* the model for the state's parameters (model_check_state accepted them); then its state, outputs */
        if (model_setup(inst, why, sizeof why)) {
            inst->phase = PHASE_TERMINATED;
            inst->init_failed = 1;
            inst->step_failed = 0;
            set_failure(inst, "setFMUstate could not rebuild the state's model: %s", why);
            fmu_log_error(inst, "setFMUstate failed: %s (the instance is terminated)", why);
            return fmi2Error;
        }
        for (vr = 0; vr < N_VARIABLES; vr++) inst->v[vr] = out[vr];
    }
    model_set_state(inst, s->s);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE(c, "fmi2FreeFMUstate");
    if (!FMUstate || !*FMUstate) return fmi2OK;
    if (!live_has(*FMUstate, LIVE_STATE) || ((Snapshot *)*FMUstate)->magic != SNAPSHOT_MAGIC) {
        fmu_log_error(inst, "freeFMUstate: not an FMU state of %s (freed before, or never one)", MODEL_NAME);
        return fmi2Error;
    }
    live_remove(*FMUstate, LIVE_STATE);
    ((Snapshot *)*FMUstate)->magic = 0;
    release(inst, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    INSTANCE(c, "fmi2SerializedFMUstateSize");
    if (!FMUstate || !size || !live_has(FMUstate, LIVE_STATE) || ((Snapshot *)FMUstate)->magic != SNAPSHOT_MAGIC) {
        fmu_log_error(inst, "serializedFMUstateSize: needs an FMU state of %s and a size pointer", MODEL_NAME);
        return fmi2Error;
    }
    *size = SERIAL_SIZE;
    return fmi2OK;
}

static unsigned char *put_u32(unsigned char *p, unsigned long x) {
    int k;
    for (k = 0; k < 4; k++) *p++ = (unsigned char)((x >> (8 * k)) & 0xffu);
    return p;
}

static unsigned char *put_double(unsigned char *p, double x) {
    unsigned char b[8];
    int k, little = 1;
    memcpy(b, &x, 8);
    if (*(unsigned char *)&little != 1) /* a big-endian host: write little-endian anyway */
        for (k = 0; k < 4; k++) { unsigned char t = b[k]; b[k] = b[7 - k]; b[7 - k] = t; }
    memcpy(p, b, 8);
    return p + 8;
}

static const unsigned char *get_u32(const unsigned char *p, unsigned long *x) {
    int k;
    *x = 0;
    for (k = 0; k < 4; k++) *x |= (unsigned long)p[k] << (8 * k);
    return p + 4;
}

static const unsigned char *get_double(const unsigned char *p, double *x) {
    unsigned char b[8];
    int k, little = 1;
    memcpy(b, p, 8);
    if (*(unsigned char *)&little != 1)
        for (k = 0; k < 4; k++) { unsigned char t = b[k]; b[k] = b[7 - k]; b[7 - k] = t; }
    memcpy(x, b, 8);
    return p + 8;
}

/* the snapshot's int fields read from the wire: values beyond int range become -1 (refused later) */
static int as_int(unsigned long x) { return x <= 0x7fffffffUL ? (int)x : -1; }

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    const Snapshot *s = (const Snapshot *)FMUstate;
    unsigned char *p = (unsigned char *)serializedState;
    size_t i;
    INSTANCE(c, "fmi2SerializeFMUstate");
    if (!s || !live_has(s, LIVE_STATE) || s->magic != SNAPSHOT_MAGIC || !serializedState || size < SERIAL_SIZE) {
        fmu_log_error(inst, "serializeFMUstate: needs an FMU state of %s and a buffer of %lu bytes (got %lu)",
                      MODEL_NAME, (unsigned long)SERIAL_SIZE, (unsigned long)size);
        return fmi2Error;
    }
    memcpy(p, SERIAL_HEADER, SERIAL_HEADER_SIZE);
    p += SERIAL_HEADER_SIZE;
    p = put_u32(p, s->magic);
    p = put_u32(p, (unsigned long)s->phase);
    p = put_u32(p, (unsigned long)s->init_failed);
    p = put_u32(p, (unsigned long)s->step_failed);
    for (i = 0; i < N_VARIABLES; i++) p = put_double(p, s->v[i]);
    for (i = 0; i < N_VARIABLES; i++) *p++ = s->bad[i];
    for (i = 0; i < N_VARIABLES; i++) p = put_double(p, s->bad_value[i]);
#if N_STRING_VARIABLES > 0 /* (the models without Strings: no loop to warn about) */
    for (int k = 0; k < N_STRING_VARIABLES; k++) {
        memcpy(p, s->str[k], GV_STRING_SIZE);
        p += GV_STRING_SIZE;
    }
#endif
    for (i = 0; i < N_MODEL_STATE; i++) p = put_double(p, s->s[i]);
    p = put_double(p, s->t_s);
    memcpy(p, s->failure, FAILURE_SIZE);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    const unsigned char *p = (const unsigned char *)serializedState;
    Snapshot tmp, *s;
    unsigned long x;
    size_t i;
    char why[MESSAGE_SIZE - 100];
    INSTANCE(c, "fmi2DeSerializeFMUstate");
    if (!serializedState || !FMUstate) {
        fmu_log_error(inst, "deSerializeFMUstate refused: serializedState and FMUstate must not be NULL");
        return fmi2Error;
    }
    if (size != SERIAL_SIZE || memcmp(p, SERIAL_HEADER, SERIAL_HEADER_SIZE) != 0) {
        fmu_log_error(inst, "deSerializeFMUstate refused: not a serialized state of this %s (it must be %lu "
                      "bytes starting with the header 'GEARTE-NATIVE-FMUSTATE/1 %s %s', got %lu bytes)",
                      MODEL_NAME, (unsigned long)SERIAL_SIZE, MODEL_NAME, MODEL_GUID, (unsigned long)size);
        return fmi2Error;
    }
    p += SERIAL_HEADER_SIZE;
    memset(&tmp, 0, sizeof tmp);
    p = get_u32(p, &x);
    tmp.magic = (unsigned)x;
    p = get_u32(p, &x);
    tmp.phase = as_int(x);
    p = get_u32(p, &x);
    tmp.init_failed = as_int(x);
    p = get_u32(p, &x);
    tmp.step_failed = as_int(x);
    for (i = 0; i < N_VARIABLES; i++) p = get_double(p, &tmp.v[i]);
    for (i = 0; i < N_VARIABLES; i++) tmp.bad[i] = *p++;
    for (i = 0; i < N_VARIABLES; i++) p = get_double(p, &tmp.bad_value[i]);
#if N_STRING_VARIABLES > 0 /* (the models without Strings: no loop to warn about) */
    for (int k = 0; k < N_STRING_VARIABLES; k++) {
        memcpy(tmp.str[k], p, GV_STRING_SIZE);
        p += GV_STRING_SIZE;
    }
#endif
    for (i = 0; i < N_MODEL_STATE; i++) p = get_double(p, &tmp.s[i]);
    p = get_double(p, &tmp.t_s);
    memcpy(tmp.failure, p, FAILURE_SIZE);
    if (snapshot_problem(inst, &tmp, why, sizeof why)) {
        fmu_log_error(inst, "deSerializeFMUstate refused: %s", why);
        return fmi2Error;
    }
    i = strlen(tmp.failure);   /* (a text: snapshot_problem found its NUL; the bytes after it zeroed) */
    memset(tmp.failure + i, 0, FAILURE_SIZE - i);
    s = (Snapshot *)*FMUstate;
    if (s && (!live_has(s, LIVE_STATE) || s->magic != SNAPSHOT_MAGIC)) {
        fmu_log_error(inst, "deSerializeFMUstate: *FMUstate is not an FMU state of %s (pass NULL for a new one)",
                      MODEL_NAME);
        return fmi2Error;
    }
    if (!s) {
        s = (Snapshot *)allocate(inst, sizeof *s);
        if (s && live_add(s, LIVE_STATE)) {
            release(inst, s);
            s = NULL;
        }
    }
    if (!s) {
        fmu_log_error(inst, "deSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    *s = tmp;
    *FMUstate = s;
    return fmi2OK;
}
