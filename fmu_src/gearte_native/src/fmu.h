/* The shared FMI 2.0 co-simulation layer of the gearte native FMUs: what a model folder provides and
 * what it may use. The layer (fmu.c) is compiled once per model, with the model's folder on the
 * include path, from which it takes:
 *
 *   variables.h  generated from the variable table of the pythonfmu slave (gearte_native.codegen):
 *                MODEL_NAME, N_VARIABLES, one VR_<name> per variable, MODEL_VARIABLES[] (gv_variable)
 *   config.h     the model's data (ModelData) and the size of its internal state (N_MODEL_STATE)
 *   model.c      the model: the functions declared at the end of this file
 *
 * Everything an instance has lives in its Instance (no globals): instances are independent, in one
 * thread or many. Values of every variable are held as doubles in v[] by value reference (Integer and
 * Boolean values are exact in a double); the layer does the FMI plumbing once: call sequence, argument
 * checks, parameter ranges, non-finite inputs, logging, FMU state get/set/serialize with every slot
 * validated before anything is restored.
 */
#ifndef GEARTE_FMU_H
#define GEARTE_FMU_H

#include <stddef.h>

#include "fmi2_api.h"

typedef enum { GV_REAL, GV_INTEGER, GV_BOOLEAN, GV_STRING } gv_type;
typedef enum { GV_PARAMETER, GV_INPUT, GV_OUTPUT, GV_LOCAL } gv_causality;
typedef enum { GV_FIXED, GV_TUNABLE, GV_CONTINUOUS, GV_DISCRETE } gv_variability;

/* one row of the variable table (variables.h). An Enumeration is an Integer whose range is its items'. */
typedef struct {
    const char *name;
    gv_type type;
    gv_causality causality;
    gv_variability variability;
    int has_min;
    double min;
    int has_max;
    double max;
    double start;
    const char *unit;       /* "" for none */
    const char *start_text; /* a String's start ("" for none and for the other types) */
} gv_variable;

/* a parameter's rule as the pythonfmu slave checks it at exitInitializationMode (gearte_fmi
 * check_parameters): [lo, hi] (has_lo/has_hi), or exactly `unset` where it has one ("0 = from preset"),
 * and the text of the allowed values in its message ("" = the range's text) */
typedef struct {
    int vr;
    int has_lo;
    double lo;
    int has_hi;
    double hi;
    int has_unset;
    double unset;
    const char *allowed;
} gv_rule;

/* the longest String value (bytes, with its NUL) the native layer holds */
#define GV_STRING_SIZE 1024

#include "variables.h"
#include "config.h"

/* String variables are held apart from v[], by their rank among the String variables */
#define N_STRING_SLOTS (N_STRING_VARIABLES > 0 ? N_STRING_VARIABLES : 1)

/* the lifecycle (FMI 2.0 CS), as the pythonfmu slaves name it; TERMINATED also after a failed
 * exitInitializationMode */
typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEPPING, PHASE_TERMINATED } Phase;

#define MESSAGE_SIZE 1024
/* bytes of the reason an instance refuses to step (a failed initialisation or the first failed step),
 * NUL included; a longer reason is cut, marked "..." */
#define FAILURE_SIZE 512

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory free_memory;
    fmi2ComponentEnvironment env;
    char *name;
    int logging_on;
    Phase phase;
    int init_failed;           /* exitInitializationMode refused the parameters */
    int step_failed;           /* a step failed: restore a state or reset */
    char failure[FAILURE_SIZE]; /* why (init_failed: the refusal; step_failed: "at t=... s: " the first
                                   failed step's reason; else ""): the later doSteps' refusals repeat it */
    unsigned n_refused;        /* refused doSteps logged so far */
    double t_s;                /* the communication point reached: start time + the sum of the steps (s) */
    double v[N_VARIABLES];     /* every variable's value, by value reference */
    unsigned char bad[N_VARIABLES]; /* inputs whose last set value was refused (non-finite) */
    double bad_value[N_VARIABLES];
    char str[N_STRING_SLOTS][GV_STRING_SIZE]; /* the String variables' values */
    /* bytes of a String refused at fmi2SetString as longer than its slot (0: none), until the variable is
     * set again or reset: exitInitializationMode refuses it (the pythonfmu build holds any text and
     * refuses it there), so the old value never initialises */
    unsigned long str_refused[N_STRING_SLOTS];
    ModelData m;               /* the model's own data (config.h) */
    char msg[MESSAGE_SIZE];    /* scratch for messages */
} Instance;

/* the value of variable <name> of instance `inst` in the model's code */
#define V(name) (inst->v[VR_##name])

/* parameter `vr` pulled into its declared range, for an output shown before exitInitializationMode has
 * checked the parameters: a value that is not a finite number reads as its start value, one beyond
 * [min, max] as the nearer end (gearte_fmi's Fmi2Slave.parameter_in_range) */
double fmu_parameter_in_range(const Instance *inst, int vr);

/* Log an error through the host's logger (always) and, like the pythonfmu slaves, nothing else. */
void fmu_log_error(Instance *inst, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* A double as Python's repr writes it (7000.0, 0.001, 1e+300, nan): values in messages. */
void fmu_repr_double(double x, char *out, size_t n);

/* A range as the pythonfmu slaves write it: "in [0, 6000] rpm", ">= 0 N.m", "finite". */
void fmu_range_text(const gv_variable *var, char *out, size_t n);

/* For model_check_state: 0 if state slot s[k] is in [lo, hi], else 1 with "the state's <slot name>
 * must be in [lo, hi] <unit>, got <value>" written to why. */
/* 0 if |v[vr]| <= bound, else 1 with why: "the state's output <name> must be within +-<bound> <unit>
 * (<why_bound>), got <value>" */
int fmu_output_problem(const double *v, int vr, double bound, const char *why_bound, char *why, size_t n);
int fmu_slot_problem(const double *s, int k, double lo, double hi, const char *unit, char *why, size_t n);
/* For model_check_state: 0 if slots s[k..k+GW_N_STATE-1] are a wander's time base (wander.h), else 1
 * with the bad slot and its rule written to why. */
int fmu_time_base_problem(const double *s, int k, char *why, size_t n);

/* ---- what each model provides (model.c) ---- */

/* The names of the model's internal state slots (for messages). */
extern const char *const MODEL_STATE_NAMES[];

/* the value of String variable vr (by value reference) in instance inst, "" for another type */
const char *fmu_string(const Instance *inst, int vr);
/* the String slot of variable vr, -1 if it is not a String */
int fmu_string_slot(int vr);

/* The model's data at instantiation and at fmi2Reset (m is zero at instantiation): its state cleared,
 * what it may keep for the next setup (a built model) kept. */
void model_reset(Instance *inst);
/* Release everything the model holds (fmi2FreeInstance). */
void model_free(Instance *inst);

/* Rules beyond the table's min/max for the parameter values v (by value reference): 0 if they hold,
 * else 1 with "parameter <name> must be <rule>, got <value>" written to why. */
int model_check_parameters(const double *v, char *why, size_t n);
/* Build the model from the parameters (exitInitializationMode, checked) and set the outputs: 0, or 1
 * with why written (a parameter set the model refuses, naming the parameter). */
int model_setup(Instance *inst, char *why, size_t n);
/* The outputs before exitInitializationMode (from the start values, parameters unchecked). */
void model_outputs_before_init(Instance *inst);
/* Advance by h (s) from time t (s) with the inputs held; set the outputs. 0, or 1 with why written. */
int model_step(Instance *inst, double t, double h, char *why, size_t n);
/* The internal state, N_MODEL_STATE doubles. */
void model_get_state(const Instance *inst, double *s);
/* 0 if state s can be the internal state of a model with parameters v and Strings str (by String
 * slot) in lifecycle phase `phase`, else 1 with why written (naming the slot and its range): called
 * before anything is restored (the model may build, for inst, what the state's parameters need).
 * params_valid: v passed every parameter rule (else the model was never built from them and its
 * slots must hold what an unbuilt model may: finite, within the bounds that need no parameter). */
int model_check_state(Instance *inst, const double *v, const char (*str)[GV_STRING_SIZE], int phase,
                      int params_valid, const double *s, char *why, size_t n);
/* 0 if the outputs v of a stepping state (its parameters v valid, its internal state s accepted by
 * model_check_state) are within the bounds the model's physics gives them, else 1 with why written
 * (naming the output and its bound). */
int model_check_outputs(const double *v, const double *s, char *why, size_t n);
/* Restore the internal state (after model_setup for the same parameters). */
void model_set_state(Instance *inst, const double *s);

#endif
