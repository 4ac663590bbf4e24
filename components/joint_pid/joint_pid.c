/*
 * joint_pid.c -- sampled PID position controller of one joint (model PID),
 * with the valve dead-band inverse.
 *
 * At each sample k (t_k = t0 + k Ts), inputs held from the start of the
 * communication step, the shared PID of components/common/hl_pid.c on
 *   e_k = q_ref - q_meas                                     [rad]
 * with the derivative term
 *   D_k = -Kd dq_meas                  (derivative_on_measurement = true)
 *   D_k = Kd s/(Td_f s + 1) on e, ZOH  (derivative_on_measurement = false)
 * no output filter, saturation of u_pid to [u_min + u_db_neg, u_max - u_db_pos]
 * (so that the compensated command stays in [u_min, u_max]) and conditional-
 * integration anti-windup.  Then the dead-band (overlap) inverse:
 *   u = u_pid + u_db_pos                   u_pid >  u_eps
 *   u = u_pid - u_db_neg                   u_pid < -u_eps
 *   u = u_pid (1 + u_db_pos/u_eps)         0 <= u_pid <= u_eps
 *   u = u_pid (1 + u_db_neg/u_eps)         -u_eps <= u_pid < 0
 * continuous, monotonic, u = 0 at u_pid = 0; u = u_pid exactly when both
 * offsets are 0.  Outputs held between samples.
 */
#include "PID_vars.h"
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
        double u;        /* compensated command of the last sample */
        double fresh;    /* 1 from hl_create to the first outputs: init_steady sets I there */
    } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    const double u_hi = params[P_u_max] - params[P_u_db_pos];
    const double u_lo = params[P_u_min] + params[P_u_db_neg];
    if (!(u_hi > params[P_u_eps])) {
        snprintf(err, errlen, "parameter u_db_pos = %g V leaves no room below u_max = %g V: "
                 "need u_max - u_db_pos > u_eps = %g V", params[P_u_db_pos], params[P_u_max], params[P_u_eps]);
        return NULL;
    }
    if (!(u_lo < -params[P_u_eps])) {
        snprintf(err, errlen, "parameter u_db_neg = %g V leaves no room above u_min = %g V: "
                 "need u_min + u_db_neg < -u_eps = %g V", params[P_u_db_neg], params[P_u_min], -params[P_u_eps]);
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
    pid->T_out = 0.0;
    pid->u_min = u_lo;
    pid->u_max = u_hi;
    pid->Ts = params[P_Ts];
    pid->anti_windup = params[P_anti_windup] != 0.0;
    pid->d_mode = params[P_derivative_on_measurement] != 0.0 ? HL_PID_D_EXTERNAL : HL_PID_D_ERROR;
    hl_pid_init(pid, &c->st.pid);
    c->st.fresh = 1.0;
    return c;
}


/* the valve dead-band (overlap) inverse (hl_pid.c); u_pid is limited so that u fits */
static double deadband_inverse(const double *p, double v)
{
    return hl_deadband_inverse(v, p[P_u_db_pos], p[P_u_db_neg], p[P_u_eps], p[P_u_min], p[P_u_max]);
}

static void outputs(const hl_core *c, double *y)
{
    y[Y_u] = c->st.u;
    y[Y_u_pid] = c->st.pid.u;
    y[Y_e] = c->st.pid.e;
    y[Y_u_int] = c->st.pid.I;
}

/* init_steady (from hl_create to the first step): the integrator whose output, through the dead-band inverse, is the command
 * u_hold (zero error, at rest: u_pid = I): hl_deadband_uninverse, u_pid limited to
 * [u_min + u_db_neg, u_max - u_db_pos] as the samples limit it (hl_pid_preset) */
static void steady_integrator(hl_core *c, double u_hold)
{
    const double *p = c->p;
    hl_pid_preset(&c->pid, &c->st.pid, hl_deadband_uninverse(u_hold, p[P_u_db_pos], p[P_u_db_neg], p[P_u_eps]));
    c->st.u = deadband_inverse(p, c->st.pid.u);
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    /* fresh stays set: the first hl_step takes u_hold again, from its own inputs */
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0 && isfinite(u[U_u_hold])) steady_integrator(c, u[U_u_hold]);
    outputs(c, y);
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    rc = hl_sampler_limit(&c->st.clk, t, h, c->pid.Ts, c->err, sizeof c->err);
    if (rc) return rc;
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0) steady_integrator(c, u[U_u_hold]);
    c->st.fresh = 0.0;
    while (hl_sampler_due(&c->st.clk, t, h, c->pid.Ts)) {
        const double e = u[U_q_ref] - u[U_q_meas];
        const double v = hl_pid_sample(&c->pid, &c->st.pid, e, -u[U_dq_meas]);
        c->st.u = deadband_inverse(c->p, v);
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
