/*
 * velocity_compensator.c -- velocity (motion-flow) compensator, paper 000 sec. 3.1.
 *
 * Piston-side continuity of the cylinder: dpA/dt = beta/VA (Q_A - A1 v - leak).
 * With the valve made a constant flow gain by a FlowCompensator
 * (Q_A = Kq0 u_c), adding
 *   u_v = k_v A1 v / Kq0,   u_out = u_in + u_v,   Kq0 = Kd Ka Kxv sqrt(dp_ref)
 * supplies the flow A1 v the moving piston takes, so the chamber pressure --
 * and the force -- respond to u_in alone, as a first-order inertia link
 * through the leakage / flow-pressure coefficient (eq. 7), whatever mass or
 * stiffness the leg is loaded with.  Algebraic (direct feedthrough), no state.
 */
#include "VelocityCompensator_vars.h"
#include "hl_core.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    double Kq0;
    struct {
        double t;
    } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->Kq0 = params[P_Kd] * params[P_Ka] * params[P_Kxv] * sqrt(params[P_dp_ref]);
    return c;
}

static void compute(const hl_core *c, const double *u, double *y)
{
    const double uv = c->p[P_k_v] * c->p[P_A1] * u[U_v_piston] / c->Kq0;
    y[Y_u_out] = u[U_u_in] + uv;
    y[Y_u_v] = uv;
    y[Y_Kq0] = c->Kq0;
}

HL_ALGEBRAIC_STEP

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
}
