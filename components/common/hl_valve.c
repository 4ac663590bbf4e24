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

int hl_valve_saturated(const hl_valve_params *v, double u, const double *s)
{
    const double x_cmd = v->T_sol > 0.0 ? v->Kxv * s[3] : v->Ka * v->Kxv * u;
    return fabs(x_cmd) >= v->xv_max;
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

/* flow into one port at pressure pr, and its derivative d(flow)/d(pr) <= 0 */
static double port_flow(const hl_valve_params *v, double xv, int port, double pr, double *dq)
{
    const double x = hl_valve_limit(v, xv);
    const double ap = x - v->overlap_pos > 0.0 ? x - v->overlap_pos : 0.0;  /* P->A, B->T */
    const double an = -x - v->overlap_neg > 0.0 ? -x - v->overlap_neg : 0.0; /* P->B, A->T */
    const double in = port == 0 ? ap : an;   /* edge from supply into this port */
    const double out = port == 0 ? an : ap;  /* edge from this port to tank    */
    const double d2 = v->dp_lam * v->dp_lam;
    const double x1 = v->ps - pr, x2 = pr - v->p0;
    const double r1 = x1 * x1 + d2, r2 = x2 * x2 + d2;
    /* d sq(x)/dx = (x^2/2 + d^2) / (x^2 + d^2)^(5/4) */
    const double s1 = (0.5 * x1 * x1 + d2) / (r1 * sqrt(sqrt(r1)));
    const double s2 = (0.5 * x2 * x2 + d2) / (r2 * sqrt(sqrt(r2)));
    *dq = -v->Kd * (in * s1 + out * s2);
    return v->Kd * (in * hl_sqrt_reg(x1, v->dp_lam) - out * hl_sqrt_reg(x2, v->dp_lam));
}

double hl_valve_tlm_flow(const hl_valve_params *v, double xv, int port, double c, double Zc, double *p)
{
    double dq;
    const double q0 = port_flow(v, xv, port, c, &dq);
    /* g(q) = q - q_port(c + Zc q) rises with q; its root lies between 0 and q0 */
    double lo = q0 < 0.0 ? q0 : 0.0, hi = q0 < 0.0 ? 0.0 : q0;
    double q = 0.5 * (lo + hi);
    for (int it = 0; it < 60; ++it) {
        const double f = port_flow(v, xv, port, c + Zc * q, &dq);
        const double g = q - f;
        if (g > 0.0) hi = q; else lo = q;
        const double gp = 1.0 - dq * Zc;   /* >= 1 */
        double qn = q - g / gp;
        if (!(qn > lo && qn < hi)) qn = 0.5 * (lo + hi);  /* keep Newton inside the bracket */
        if (fabs(qn - q) <= 1e-14 * (fabs(q) + 1e-12)) { q = qn; break; }
        q = qn;
    }
    *p = c + Zc * q;
    return q;
}
