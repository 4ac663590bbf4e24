/* hl_valve.c -- see hl_valve.h */
#include "hl_valve.h"

#include <math.h>

double hl_sqrt_reg(double dp, double dp_lam)
{
    return dp / sqrt(sqrt(dp * dp + dp_lam * dp_lam));
}

double hl_valve_limit(const hl_valve_params *v, double xv)
{
    if (xv > v->xv_max) return v->xv_max;
    if (xv < -v->xv_max) return -v->xv_max;
    return xv;
}

int hl_valve_nstates(const hl_valve_params *v)
{
    return v->T_sol > 0.0 ? HL_VALVE_NSTATES_MAX : HL_VALVE_NSTATES;
}

void hl_valve_derivs(const hl_valve_params *v, double u, const double *s, double *ds)
{
    double x_cmd;
    if (v->T_sol > 0.0) {
        /* solenoid lag: the current s[3] follows Ka u with time constant T_sol */
        ds[3] = (v->Ka * u - s[3]) / v->T_sol;
        x_cmd = hl_valve_limit(v, v->Kxv * s[3]);
    } else {
        x_cmd = hl_valve_limit(v, v->Ka * v->Kxv * u);
    }
    ds[0] = v->Kvf * (x_cmd - s[0]);
    ds[1] = s[2];
    ds[2] = v->omega * v->omega * (s[0] - s[1]) - 2.0 * v->zeta * v->omega * s[2];
}

void hl_valve_flows(const hl_valve_params *v, double xv, double pA, double pB, double *qA, double *qB)
{
    const double x = hl_valve_limit(v, xv);
    const double dpos = x - v->overlap_pos;  /* opening of P->A and B->T */
    const double dneg = -x - v->overlap_neg; /* opening of P->B and A->T */
    const double xp = dpos > 0.0 ? dpos : 0.0;
    const double xn = dneg > 0.0 ? dneg : 0.0;
    *qA = v->Kd * (xp * hl_sqrt_reg(v->ps - pA, v->dp_lam) - xn * hl_sqrt_reg(pA - v->p0, v->dp_lam));
    *qB = v->Kd * (xn * hl_sqrt_reg(v->ps - pB, v->dp_lam) - xp * hl_sqrt_reg(pB - v->p0, v->dp_lam));
}
