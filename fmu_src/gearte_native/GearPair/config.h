/* GearPair's data (see model.c): the model built from the parameters (pair_model.c) and its simulator
 * (simulator.c). */
#ifndef GEARPAIR_CONFIG_H
#define GEARPAIR_CONFIG_H

#include "simulator.h"
#include "pair_model.h"

/* internal state slots: the simulator state's length L (0: no simulator state), then its L values
 * (GearPairSimulator.get_state's layout, gs_get_state), zeros after them */
#define N_MODEL_STATE (1 + NMAX + GS_HEAD + 15 + GS_N_ENERGY)
#define GP_STRING_SLOTS (N_STRING_VARIABLES > 0 ? N_STRING_VARIABLES : 1)

/* a model and its simulator, with the parameter values they were built from */
typedef struct {
    GpModel *model;
    GsSim *sim;
    double v[N_VARIABLES];                          /* the parameters' values (other slots 0) */
    char str[GP_STRING_SLOTS][GV_STRING_SIZE];      /* the String parameters' values */
} GpBuilt;

typedef struct {
    GpBuilt cur;          /* the instance's model (kept across fmi2Reset: rebuilt only for other parameters) */
    GpBuilt pending;      /* a model model_check_state built for a restored state's parameters */
    int set_up;           /* cur was initialised by model_setup (the simulator has a state) */
    double h_host;        /* the last communication step, and its split into nominal substeps + remainder */
    double n_sub, r_sub;
} ModelData;

#endif
