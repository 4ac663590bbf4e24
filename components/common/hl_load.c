/* hl_load.c -- the piston and load laws of paper 002 (hl_load.h). */
#include "hl_load.h"

#include <math.h>

void hl_load_law(const hl_load_params *l, double x, double *K, double *B)
{
    if (l->variable) {
        const double ax = fabs(x);
        *K = l->K0 + l->M * ax * ax * ax;
        *B = l->Bp0 + l->N * x * x;
    } else {
        *K = l->K0;
        *B = l->Bp0;
    }
}

double hl_load_friction(const hl_load_params *l, double v)
{
    return l->F_coulomb * tanh(v / l->v_coulomb) + l->b_viscous * v;
}

double hl_load_end_stop(const hl_load_params *l, double pos, double v)
{
    if (pos < 0.0) return -l->k_endstop * pos - l->d_endstop * v;
    if (pos > l->L) return -l->k_endstop * (pos - l->L) - l->d_endstop * v;
    return 0.0;
}
