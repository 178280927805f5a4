/* The housing accelerometer chain (gearte_physics/housing.py) in C99: bearings <-> housing modes ->
 * accelerometer -> anti-aliasing filter, as the matrices MeshModel takes (GmParams' observer), the text
 * form of the modes (the String FMU parameter housing_modes, housing.parse_modes) with the Python's
 * refusals character for character, and the seat stiffness bound (housing.seat_stiffness_problem).
 * The same floating-point operations in the same order as the Python; the constants (DEFAULT_MODES, the
 * grammar's texts and ranges, the analogue prototypes of aa_prototypes.py, HousingChain's defaults) are
 * generated from it (housing_constants.h). No FMI here.
 *
 * API (what the GearPair FMU does with its parameters housing (0 off, 1 two-way, 2 one-way),
 * housing_modes (text) and the effective preset's bearing stiffness k_bearing, N/m):
 *
 *     hc_chain chain;
 *     hc_matrices mats;                     (about 12 kB: keep it where GmParams' pointers may point)
 *     char msg[HC_MSG_SIZE];
 *     if (hc_from_fmu_parameters(housing_modes, housing, k_bearing, &chain, msg, sizeof msg))
 *         -> refuse: msg is the pythonfmu slave's message ("parameter housing_modes='...' is invalid: ...")
 *     if (housing > 0) {
 *         if (hc_build(&chain, &mats, msg, sizeof msg)) -> refuse with msg (not reached from the FMU's
 *                                                          parameters: they are checked above)
 *         hc_gm_observer(&mats, &gm_params);   (obs_A, obs_B, obs_C, obs_S, n_obs, n_obs_out; obs_S = NULL
 *                                               for one-way: exactly mesh_params.housing_observer's tuple)
 *     }
 *     a_housing = sum_j mats.C[j] w[j]   (w: the chain's n_obs states, i.e. MeshModel's C_obs row 0: the
 *                                        chain's first and only output, what the DAQ samples, m/s^2)
 *
 * Messages: buffers of HC_MSG_SIZE bytes hold every message whole (a refused text is echoed cut to
 * ECHO_CHARS characters, as echo_text). Texts are UTF-8; a text that is not valid UTF-8 is refused with
 * its own message (Python never sees one). Return values: 0 = done, 1 = refused (message in why). */
#ifndef GEARTE_HOUSING_H
#define GEARTE_HOUSING_H

#include <stddef.h>

#include "mesh_model.h"

#define HC_MAX_MODES 8           /* housing.MAX_MODES (checked against the Python by the tests) */
#define HC_MAX_AA_ORDER 8        /* HousingChain.aa_order in 4..8 */
#define HC_MAX_STATES (2 * HC_MAX_MODES + 2 + HC_MAX_AA_ORDER)
#define HC_MSG_SIZE 4096

/* GearPair's parameter housing: 1 = two-way, 2 = one-way (housing.COUPLINGS[housing - 1]) */
enum { HC_TWO_WAY = 1, HC_ONE_WAY = 2 };
/* HousingChain.aa_kind */
enum { HC_ELLIPTIC = 0, HC_BUTTERWORTH = 1 };

/* housing.HousingMode: natural frequency (Hz), damping ratio, modal mass (kg), the mode shape at the four
 * bearing seats (F_bx_p, F_by_p, F_bx_g, F_by_g order) and at the sensor */
typedef struct {
    double frequency_Hz, damping_ratio, modal_mass_kg;
    double participation[4];
    double sensor_participation;
} hc_mode;

/* housing.HousingChain's parameters (SI; hc_chain_init gives the Python's defaults) */
typedef struct {
    int n_modes;
    hc_mode modes[HC_MAX_MODES];
    double sensor_resonance_Hz, sensor_damping_ratio, sensitivity_V_per_m_s2;
    int aa_kind, aa_order;
    double aa_passband_Hz, aa_ripple_dB, aa_stopband_dB, sample_rate_Hz;
    int coupling; /* HC_TWO_WAY or HC_ONE_WAY */
} hc_chain;

/* HousingChain.observer() / state_space() / seat_matrices() / energy_forms(), row major, packed with
 * stride n (obs_A = A is n x n): dw/dt = A w + B u (u = the 4 bearing forces on the housing, N),
 * a_housing = C w (m/s^2; D = 0), seats s = S[0:4] w (m), s' = S[4:8] w (m/s) (S all zero for one-way),
 * stored energy w^T M_h w / 2 (J), dissipated power w^T D_h w (W) */
typedef struct {
    int n;       /* n_states = 2 n_modes + 2 + aa_order */
    int n_out;   /* 1 (a_housing) */
    int two_way; /* 1: S moves the seats (GmParams.obs_S = S), 0: one-way (obs_S = NULL) */
    double A[HC_MAX_STATES * HC_MAX_STATES];
    double B[HC_MAX_STATES * 4];
    double C[HC_MAX_STATES];
    double S[8 * HC_MAX_STATES];
    double M_h[HC_MAX_STATES * HC_MAX_STATES];
    double D_h[HC_MAX_STATES * HC_MAX_STATES];
} hc_matrices;

/* housing.DEFAULT_MODES: copies them to modes (HC_MAX_MODES slots), returns their number */
int hc_default_modes(hc_mode *modes);

/* housing.parse_modes(text): the modes (at most HC_MAX_MODES) into modes[], their number in *n_modes, 0;
 * or 1 with the Python's ValueError text in why. "" or a blank text = DEFAULT_MODES. NULL = Python's
 * None (refused as not text). */
int hc_parse_modes(const char *text, hc_mode *modes, int *n_modes, char *why, size_t why_n);

/* housing.echo_text(text) (limit ECHO_CHARS): repr of the text, cut to that many characters with
 * "... (<n> characters)"; NULL prints None */
void hc_echo_text(const char *text, char *out, size_t n);

/* housing.seat_stiffness_problem(modes, (k_pinion, k_gear), what): 1 with the message in why, or 0 with
 * why = "" (what: the name the message starts with, "housing_modes" in the FMU) */
int hc_seat_stiffness_problem(const hc_mode *modes, int n_modes, double k_pinion_N_per_m, double k_gear_N_per_m,
                              const char *what, char *why, size_t why_n);

/* HousingChain(modes=modes, coupling=...) with every other parameter at its default */
void hc_chain_init(hc_chain *c, const hc_mode *modes, int n_modes, int coupling);

/* HousingChain.__post_init__'s checks: 0, or 1 with the Python's message ("aa_order must be an integer
 * in 4..8, got 9"); an elliptic filter of other than the committed ripple and attenuation (which the
 * Python designs with scipy.signal) is refused as not native */
int hc_chain_check(const hc_chain *c, char *why, size_t why_n);

/* the chain's matrices (hc_chain_check first): 0, or 1 with the message */
int hc_build(const hc_chain *c, hc_matrices *out, char *why, size_t why_n);

/* GmParams' observer fields from the matrices (pointers into *m: keep it alive while p is used) */
void hc_gm_observer(const hc_matrices *m, GmParams *p);

/* The GearPair slave's housing_chain(preset): parse housing_modes (checked whatever housing is), check
 * each seat against k_bearing (both gears' bearings), then the chain of coupling housing (1 or 2) into
 * *out (housing = 0: *out holds the parsed modes, two-way, and is not used). 0, or 1 with the slave's
 * message ("parameter housing_modes='f=1' is invalid: housing_modes: mode 1: ..." /
 * "parameter housing_modes: the bearing seat along ... (k_bearing = 6.56e+07 N/m)"). */
int hc_from_fmu_parameters(const char *housing_modes, int housing, double k_bearing_N_per_m, hc_chain *out,
                           char *why, size_t why_n);

#endif
