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
 * then the valve's dead-band inverse (u_db_pos / u_db_neg, 0 by default: the
 * HDU's critically lapped servo valve; the hip's proportional valve needs it)
 * and the limits: u = hl_deadband_inverse(u_k) (= u_k when both are 0).
 * The output is held between samples.  The PID arithmetic, the dead-band
 * inverse and the sample clock are the shared ones of components/common/hl_pid.c.
 */
#include "ForceController_vars.h"
#include "hl_pid.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    hl_pid pid;
    struct {
        hl_sampler clk;
        hl_pid_state pid;
        double fresh;     /* 1 from hl_create to the first step (init_steady) */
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
    hl_pid *pid = &c->pid;
    pid->Kp = params[P_Kp];
    pid->Ki = params[P_Ki];
    pid->Kd = params[P_Kd];
    pid->Td_f = params[P_Td_f];
    pid->T_out = params[P_T_out];
    pid->u_min = params[P_u_min];
    pid->u_max = params[P_u_max];
    pid->Ts = params[P_Ts];
    pid->anti_windup = params[P_anti_windup] != 0.0;
    pid->d_mode = HL_PID_D_ERROR;
    hl_pid_init(pid, &c->st.pid);
    c->st.fresh = 1.0;
    return c;
}


static void outputs(const hl_core *c, double *y)
{
    y[Y_u] = hl_deadband_inverse(c->st.pid.u, c->p[P_u_db_pos], c->p[P_u_db_neg], c->p[P_u_eps],
                                 c->p[P_u_min], c->p[P_u_max]);
    y[Y_e_V] = c->st.pid.e;
    y[Y_u_int] = c->st.pid.I;
}

/* init_steady (from hl_create to the first step): at rest at the command u_hold */
static void steady_start(hl_core *c, double u_hold)
{
    const double *p = c->p;
    if (isfinite(u_hold)) hl_pid_preset(&c->pid, &c->st.pid, hl_deadband_uninverse(u_hold, p[P_u_db_pos], p[P_u_db_neg], p[P_u_eps]));
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0) steady_start(c, u[U_u_hold]);
    outputs(c, y);
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    rc = hl_sampler_limit(&c->st.clk, t, h, c->pid.Ts, c->err, sizeof c->err);
    if (rc) return rc;
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0) steady_start(c, u[U_u_hold]);
    c->st.fresh = 0.0;
    /* every sample instant t0 + k Ts in [t, t+h) */
    while (hl_sampler_due(&c->st.clk, t, h, c->pid.Ts)) {
        const double e = c->p[P_K_F] * (u[U_F_ref] - u[U_F_meas]);
        hl_pid_sample(&c->pid, &c->st.pid, e, 0.0);
    }
    outputs(c, y);
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_sampler_check_bytes(HL_SAVED(buf, clk), err, errlen);
}
