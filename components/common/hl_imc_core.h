/*
 * hl_imc_core.h -- the whole core of an IMC-type controller FMU, written once.
 *
 * Included by components/imc/imc.c and components/improved_imc/improved_imc.c
 * after their generated <Model>_vars.h, which must define the parameters
 * K_m, tau_m, lambda, Ts, u_min, u_max, the inputs F_ref, F_meas and the
 * outputs u, F_model, d_hat, F_ref_eff; HL_IMC_EPS(p) gives eps (1 for the
 * plain IMC, the `epsilon` parameter for the improved one).  The law is
 * hl_imc.h's; the sample clock is hl_pid.h's; outputs are held between samples
 * (direct feedthrough at a sample, like the PID cores).
 */
#ifndef HL_IMC_CORE_H
#define HL_IMC_CORE_H

#include "hl_imc.h"
#include "hl_pid.h"

#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    hl_imc imc;
    struct {
        hl_sampler clk;
        hl_imc_state imc;
    } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    if (!(params[P_u_min] < params[P_u_max])) {
        snprintf(err, errlen, "parameter u_min = %g V must be below u_max = %g V", params[P_u_min], params[P_u_max]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->imc = (hl_imc){params[P_K_m], params[P_tau_m], params[P_lambda], HL_IMC_EPS(params), params[P_Ts],
                      params[P_u_min], params[P_u_max], 0.0, 0.0, 0.0};
    hl_imc_init(&c->imc, &c->st.imc);
    return c;
}

static void outputs(const hl_core *c, double *y)
{
    y[Y_u] = c->st.imc.u;
    y[Y_F_model] = c->st.imc.m;
    y[Y_d_hat] = c->st.imc.d;
    y[Y_F_ref_eff] = c->st.imc.r_eff;
}

HL_OUTPUTS_FROM_STATE

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    rc = hl_sampler_limit(&c->st.clk, t, h, c->imc.Ts, c->err, sizeof c->err);
    if (rc) return rc;
    while (hl_sampler_due(&c->st.clk, t, h, c->imc.Ts))
        hl_imc_sample(&c->imc, &c->st.imc, u[U_F_ref], u[U_F_meas]);
    outputs(c, y);
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_sampler_check_bytes(HL_SAVED(buf, clk), err, errlen);
}

#endif
