/*
 * flow_compensator.c -- servo-valve flow compensator (paper 000, section 2 / 3.1).
 *
 * A 4-way valve with matched edges on an asymmetric cylinder (A2 = n A1), in
 * steady motion (Q_B = n Q_A), with pL = pA - n pB (the force over A1):
 *   extending (xv > 0): Q_A = Kd xv sqrt(dp+),  dp+ = (ps - pL - n p0) / (1 + n^3)
 *   retracting (xv < 0): Q_A = Kd xv sqrt(dp-),  dp- = (n ps + pL - p0) / (1 + n^3)
 * (Jelali & Kroll; for n = 1, p0 = 0: (ps -+ pL)/2, the sqrt(ps - pL) and
 * sqrt(ps + pL) of paper 000).  The compensator makes the valve a constant
 * flow gain Kq0 = Kd Ka Kxv sqrt(dp_ref):
 *   g = sqrt(dp_ref / max(dp(sign u_c), dp_min)),   v = g u_c,
 *   u = deadband_inverse(v; u_db_pos, u_db_neg, u_eps) limited to [u_min, u_max]
 * so that Q_A = Kq0 u_c (outside the limits).  Algebraic (direct feedthrough),
 * no state.  The dead-band inverse is the shared one of the PID
 * (components/common/hl_pid.c).
 */
#include "FlowCompensator_vars.h"
#include "hl_pid.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    struct {
        double t;
    } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    if (!(params[P_ps] > params[P_p0])) {
        snprintf(err, errlen, "parameter ps = %g Pa must be above p0 = %g Pa (valid range (p0, inf))",
                 params[P_ps], params[P_p0]);
        return NULL;
    }
    if (!(params[P_u_min] < params[P_u_max])) {
        snprintf(err, errlen, "parameter u_min = %g V must be below u_max = %g V", params[P_u_min], params[P_u_max]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    return c;
}

static void compute(const hl_core *c, const double *u, double *y)
{
    const double *p = c->p;
    const double n = p[P_n], uc = u[U_u_c];
    const double pL = u[U_pA] - n * u[U_pB];
    const double n3 = 1.0 + n * n * n;
    const double dp = uc >= 0.0 ? (p[P_ps] - pL - n * p[P_p0]) / n3 : (n * p[P_ps] + pL - p[P_p0]) / n3;
    const double dpe = fmax(dp, p[P_dp_min]);
    const double g = sqrt(p[P_dp_ref] / dpe);
    y[Y_u] = hl_deadband_inverse(g * uc, p[P_u_db_pos], p[P_u_db_neg], p[P_u_eps], p[P_u_min], p[P_u_max]);
    y[Y_gain] = g;
    y[Y_pL] = pL;
    y[Y_dp_eff] = dpe;
    y[Y_Kq0] = p[P_Kd] * p[P_Ka] * p[P_Kxv] * sqrt(p[P_dp_ref]);
}

HL_ALGEBRAIC_STEP

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
}
