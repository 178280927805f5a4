/* TEMPORARY (n20s integration, until branch n20k exports these from step_kernel.c): the kernel
 * entries GearPair's simulator needs for its initialisation, written on the kernel's own statics by
 * compiling step_kernel.c into this translation unit. Link this file INSTEAD of step_kernel.c. */
#include "../../gearte_physics/_kernel/step_kernel.c"

void gk_excitation_state(const gk_model *M, int64_t g, int64_t cycle, int64_t config, double th, double om,
                         double alpha, double thg, double omg, double *E3)
{
    double drive[12], back[12], ks[8];
    int dpres[4], bpres[4];
    pair_stiffness_slope(M, g, local_angle(M, g, th), ks);
    slot_excitation(M, g, cycle, th, om, alpha, thg, omg, drive, dpres, back, bpres);
    excitation_state(M, config, om, drive, dpres, back, bpres, ks, E3);
}

int64_t gk_refresh_excitation(const gk_sim *sim, int64_t fresh)
{
    double *S = sim->S;
    int64_t cfg = (int64_t)S[GK_S_CONFIG], g = (int64_t)S[GK_S_G];
    const gk_tables *T = sim->reg[cfg == BACK ? 16 : cfg];
    if (T == NULL || !T->built[g]) {
        S[GK_S_NEED_CFG] = (double)cfg;
        S[GK_S_NEED_G] = (double)g;
        return GK_TABLES;
    }
    refresh_excitation(sim->M, T, sim->z, S, (int)fresh);
    return 0;
}

int64_t gk_first_negative_margin(const gk_sim *sim, double clock)
{
    careful c = {sim->M, sim->reg, NULL, sim->S, 0, 0, 0, NULL};
    int keys[16];
    double vals[16];
    int m = margins(&c, sim->z, clock, keys, vals);
    for (int q = 0; q < m; q++)
        if (vals[q] < 0.0)
            return keys[q];
    return -1;
}

int64_t gk_config_after(int64_t config, int64_t key) { return config_after(config, (int)key); }

int64_t gk_switch_config(const gk_sim *sim, int64_t new_config)
{
    double *S = sim->S;
    int64_t cfg = (int64_t)S[GK_S_CONFIG];
    careful c = {sim->M, sim->reg, sim->reg[cfg == BACK ? 16 : cfg], S, 0, 0, 0, NULL};
    switch_config(&c, sim->z, new_config);
    if (c.bail == 2) {
        S[GK_S_NEED_CFG] = (double)c.need_cfg;
        S[GK_S_NEED_G] = (double)c.need_g;
        return GK_TABLES;
    }
    return c.bail ? GK_PYTHON : 0;
}
