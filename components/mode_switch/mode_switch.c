/*
 * mode_switch.c -- swing / support controller blending for paper 000's phases.
 *
 *   s = 1 if contact > contact_level else 0          (held over the step)
 *   w(t + h) = s + (w(t) - s) exp(-h / T_blend)       (exact first-order lag)
 *   u = (1 - w) u_swing + w u_support                 (inputs held over the step)
 * State: w.  The output is the blend at the end of the step with the step's inputs.
 */
#include "ModeSwitch_vars.h"
#include "hl_core.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    struct {
        double t;
        double w;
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
    c->st.w = params[P_w_start];
    return c;
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    const double w = c->st.w;
    y[Y_u] = (1.0 - w) * u[U_u_swing] + w * u[U_u_support];
    y[Y_w] = w;
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    const double s = u[U_contact] > c->p[P_contact_level] ? 1.0 : 0.0;
    c->st.w = s + (c->st.w - s) * exp(-h / c->p[P_T_blend]);
    c->st.t = t + h;
    return hl_outputs(c, u, y);
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    int rc = hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
    return rc ? rc : hl_saved_finite(HL_SAVED(buf, w), 1, "w", err, errlen);
}
