/*
 * force_controller.c -- sampled PID on the force-sensor voltage error.
 *
 * At each sample k (t_k = t0 + k Ts), with inputs held from the start of the
 * communication step:
 *   e_k  = K_F (F_ref - F_meas)
 *   d_k  = (Kd/Td_f)(e_k - w_k),   w_{k+1} = a_d w_k + (1 - a_d) e_k,  a_d = exp(-Ts/Td_f)
 *   v_k  = Kp e_k + I_k + d_k
 *   f_k  = a_o f_{k-1} + (1 - a_o) v_k,   a_o = exp(-Ts/T_out)  (f_k = v_k if T_out = 0)
 *   u_k  = min(max(f_k, u_min), u_max)
 *   I_{k+1} = I_k + Ki Ts e_k, skipped (anti-windup) when u_k is saturated and
 *             e_k pushes it further into saturation
 * i.e. the zero-order-hold discretisation of
 *   C(s) = (Kp + Ki/s + Kd s/(Td_f s + 1)) / (T_out s + 1)
 * (integral: forward Euler = ZOH of Ki/s; filters: exact exponentials).
 * The output is held between samples.
 */
#include "ForceController_vars.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    double a_d, a_o;
    struct {
        double t0, k;   /* first sample time, samples taken so far */
        double I, w, f, u, e;
        int started;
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
    c->a_d = exp(-params[P_Ts] / params[P_Td_f]);
    c->a_o = params[P_T_out] > 0.0 ? exp(-params[P_Ts] / params[P_T_out]) : 0.0;
    return c;
}

void hl_free(hl_core *c) { free(c); }

static void sample(hl_core *c, const double *u)
{
    const double *p = c->p;
    const double e = p[P_K_F] * (u[U_F_ref] - u[U_F_meas]);
    const double d = p[P_Kd] / p[P_Td_f] * (e - c->st.w);
    const double v = p[P_Kp] * e + c->st.I + d;
    const double f = c->a_o * c->st.f + (1.0 - c->a_o) * v;
    double out = f;
    if (out > p[P_u_max]) out = p[P_u_max];
    if (out < p[P_u_min]) out = p[P_u_min];
    const int pushing_out = (f > p[P_u_max] && e > 0.0) || (f < p[P_u_min] && e < 0.0);
    if (!(p[P_anti_windup] != 0.0 && pushing_out)) c->st.I += p[P_Ki] * p[P_Ts] * e;
    c->st.w = c->a_d * c->st.w + (1.0 - c->a_d) * e;
    c->st.f = f;
    c->st.u = out;
    c->st.e = e;
}

static void outputs(const hl_core *c, double *y)
{
    y[Y_u] = c->st.u;
    y[Y_e_V] = c->st.e;
    y[Y_u_int] = c->st.I;
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    (void)u;
    outputs(c, y);
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    const double Ts = c->p[P_Ts];
    if (!c->st.started) { c->st.t0 = t; c->st.k = 0.0; c->st.started = 1; }
    /* every sample instant t0 + k Ts in [t, t+h) (tolerance: 1e-6 Ts) */
    while (c->st.t0 + c->st.k * Ts < t + h - 1e-6 * Ts) {
        sample(c, u);
        c->st.k += 1.0;
    }
    outputs(c, y);
    return HL_OK;
}
