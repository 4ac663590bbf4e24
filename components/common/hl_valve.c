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

void hl_valve_linear(const hl_valve_params *v, double A[4][4])
{
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) A[i][j] = 0.0;
    A[0][0] = -v->Kvf;
    A[1][2] = 1.0;
    A[2][0] = v->omega * v->omega;
    A[2][1] = -v->omega * v->omega;
    A[2][2] = -2.0 * v->zeta * v->omega;
    if (v->T_sol > 0.0) {
        A[0][3] = v->Kvf * v->Kxv;
        A[3][3] = -1.0 / v->T_sol;
    }
}

void hl_valve_linear_input(const hl_valve_params *v, double u, double *b)
{
    b[1] = b[2] = 0.0;
    if (v->T_sol > 0.0) {
        b[0] = 0.0;
        b[3] = v->Ka * u / v->T_sol;
    } else {
        b[0] = v->Kvf * hl_valve_limit(v, v->Ka * v->Kxv * u);
    }
}

int hl_valve_linear_holds(const hl_valve_params *v, const double *s_start, const double *s_end)
{
    if (!(v->T_sol > 0.0)) return 1;
    return fabs(v->Kxv * s_start[3]) <= v->xv_max && fabs(v->Kxv * s_end[3]) <= v->xv_max;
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

/* one metering edge: sq(x) = x / (x^2 + d^2)^(1/4) and its slope
 * d sq(x)/dx = (x^2/2 + d^2) / (x^2 + d^2)^(5/4), sharing the one fourth root */
static double edge(double x, double d2, double *slope)
{
    const double r = x * x + d2, r4 = sqrt(sqrt(r));
    *slope = (0.5 * x * x + d2) / (r * r4);
    return x / r4;
}

/* the openings of one port's two edges: *in from supply into it, *out from it to tank */
static void port_openings(const hl_valve_params *v, double xv, int port, double *in, double *out)
{
    const double x = hl_valve_limit(v, xv);
    const double ap = x - v->overlap_pos > 0.0 ? x - v->overlap_pos : 0.0;  /* P->A, B->T */
    const double an = -x - v->overlap_neg > 0.0 ? -x - v->overlap_neg : 0.0; /* P->B, A->T */
    *in = port == 0 ? ap : an;
    *out = port == 0 ? an : ap;
}

/* flow into one port at pressure pr, and its derivative d(flow)/d(pr) <= 0; a closed edge
 * (opening 0) adds exactly nothing, so it is not evaluated */
static double port_flow(const hl_valve_params *v, double xv, int port, double pr, double *dq)
{
    double in, out;
    port_openings(v, xv, port, &in, &out);
    const double d2 = v->dp_lam * v->dp_lam;
    double q = 0.0, slope = 0.0, s;
    if (in > 0.0) { q += in * edge(v->ps - pr, d2, &s); slope += in * s; }
    if (out > 0.0) { q -= out * edge(pr - v->p0, d2, &s); slope += out * s; }
    *dq = -v->Kd * slope;
    return v->Kd * q;
}

/* The root of q = q_port(c + Zc q) with the turbulent law sqrt(|dp|) in place of the
 * regularised one (a quadratic in sqrt|dp|): Newton's first guess.  Only one edge of a port
 * is open at a time (a+ and a- never both positive). */
static double tlm_turbulent_guess(const hl_valve_params *v, double xv, int port, double c, double Zc)
{
    double in, out;
    port_openings(v, xv, port, &in, &out);
    const double k = v->Kd * (in > 0.0 ? in : out);
    const double R = in > 0.0 ? v->ps - c : c - v->p0;   /* the drop across the open edge at q = 0 */
    if (!(k > 0.0)) return 0.0;
    /* |R| - Zc k s = s^2, s = sqrt|dp| >= 0, in its cancellation-free form */
    const double kz = k * Zc, s = 2.0 * fabs(R) / (kz + sqrt(kz * kz + 4.0 * fabs(R)));
    const double q = k * s * (R < 0.0 ? -1.0 : 1.0);
    return in > 0.0 ? q : -q;
}

double hl_valve_tlm_flow(const hl_valve_params *v, double xv, int port, double c, double Zc, double *p)
{
    double dq;
    const double q0 = port_flow(v, xv, port, c, &dq);
    /* g(q) = q - q_port(c + Zc q) rises with q; its root lies between 0 and q0 */
    double lo = q0 < 0.0 ? q0 : 0.0, hi = q0 < 0.0 ? 0.0 : q0;
    double q = tlm_turbulent_guess(v, xv, port, c, Zc);
    if (!(q > lo && q < hi)) q = 0.5 * (lo + hi);
    for (int it = 0; it < 60; ++it) {
        const double f = port_flow(v, xv, port, c + Zc * q, &dq);
        const double g = q - f;
        if (g > 0.0) hi = q; else lo = q;
        const double gp = 1.0 - dq * Zc;   /* >= 1 */
        double qn = q - g / gp;
        /* converged before the bracket test: at the root a Newton step can land on the
         * bracket's end by rounding, and bisecting from there took some 35 steps more */
        if (fabs(qn - q) <= 1e-14 * (fabs(q) + 1e-12)) { q = qn; break; }
        if (!(qn > lo && qn < hi)) qn = 0.5 * (lo + hi);  /* keep Newton inside the bracket */
        q = qn;
    }
    *p = c + Zc * q;
    return q;
}

int hl_valve_steady_chambers(double F, double Ap, double alpha, double ps, double p0, double p_lo,
                             double *pA, double *pB)
{
    *pA = (F / Ap + alpha * (ps + p0)) / (1.0 + alpha);
    *pB = ps + p0 - *pA;
    const double lo = p_lo > p0 ? p_lo : p0;
    return !(*pA >= lo && *pA <= ps && *pB >= lo && *pB <= ps);
}

double hl_valve_hold_opening(const hl_valve_params *v, double q, double pA)
{
    if (q > 0.0) return hl_valve_limit(v, v->overlap_pos + q / (v->Kd * hl_sqrt_reg(v->ps - pA, v->dp_lam)));
    if (q < 0.0) return hl_valve_limit(v, -v->overlap_neg + q / (v->Kd * hl_sqrt_reg(pA - v->p0, v->dp_lam)));
    return 0.0;
}
