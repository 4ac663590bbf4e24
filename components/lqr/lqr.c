/*
 * lqr.c -- sampled LQR position controller with two integrators (paper 001, IV.B, Fig. 5).
 *
 * At each sample k (t_k = t0 + k Ts), with the inputs held from the start of
 * the communication step:
 *   e_k  = q_k - q_ref,k                                  (2: hip, knee)
 *   dX_k = [e_k, dq_k, F_k - F_ref]                       (6: X - X_ref)
 *   v_k  = -K_s dX_k - K_i z_k                            (2, unsaturated)
 *   u_k  = clamp(v_k, -u_max, u_max)
 *   z_{k+1,j} = z_{k,j} + Ts e_{k,j}   (forward Euler), skipped (anti-windup)
 *               when some output i is saturated (|v_i| > u_max) and the update
 *               of z_j drives v_i further out: sign(-K_i[i][j] e_j) = sign(v_i).
 * The output is held until the next sample.  The gains come from
 * design_lqr.py (lqr_design.json); see README.md.
 */
#include "LQR_vars.h"
#include "hl_pid.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    double Ks[2][6], Ki[2][2];
    struct {
        double t0, k;      /* first sample time, samples taken so far */
        double z[2], u[2];
        int started;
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
    for (int i = 0; i < 2; ++i) {
        for (int j = 0; j < 6; ++j) c->Ks[i][j] = params[P_Ks_1_1 + 6 * i + j];
        for (int j = 0; j < 2; ++j) c->Ki[i][j] = params[P_Ki_1_1 + 2 * i + j];
    }
    return c;
}


static void sample(hl_core *c, const double *u)
{
    const double *p = c->p;
    const double umax = p[P_u_max];
    const double e[2] = {u[U_q_hip] - u[U_q_ref_hip], u[U_q_knee] - u[U_q_ref_knee]};
    const double dX[6] = {e[0], e[1], u[U_dq_hip], u[U_dq_knee],
                          u[U_F_hip] - p[P_F_ref_hip], u[U_F_knee] - p[P_F_ref_knee]};
    double v[2];
    for (int i = 0; i < 2; ++i) {
        double s = 0.0;
        for (int j = 0; j < 6; ++j) s -= c->Ks[i][j] * dX[j];
        for (int j = 0; j < 2; ++j) s -= c->Ki[i][j] * c->st.z[j];
        v[i] = s;
        /* saturate, then invert the valve dead band (0 offsets: plain saturation) */
        const double vs = v[i] > umax ? umax : (v[i] < -umax ? -umax : v[i]);
        c->st.u[i] = hl_deadband_inverse(vs, p[P_u_db_pos], p[P_u_db_neg], p[P_u_eps], -umax, umax);
    }
    for (int j = 0; j < 2; ++j) {
        int freeze = 0;
        if (p[P_anti_windup] != 0.0) {
            for (int i = 0; i < 2; ++i) {
                const double push = -c->Ki[i][j] * e[j];   /* change of v_i by this update (per Ts) */
                if ((v[i] > umax && push > 0.0) || (v[i] < -umax && push < 0.0)) freeze = 1;
            }
        }
        if (!freeze) c->st.z[j] += p[P_Ts] * e[j];
    }
}

static void outputs(const hl_core *c, double *y)
{
    y[Y_u_hip] = c->st.u[0];
    y[Y_u_knee] = c->st.u[1];
    y[Y_z_hip] = c->st.z[0];
    y[Y_z_knee] = c->st.z[1];
}

HL_OUTPUTS_FROM_STATE

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    const double Ts = c->p[P_Ts];
    rc = hl_sample_clock_limit(c->st.t0, c->st.k, c->st.started, t, h, Ts, c->err, sizeof c->err);
    if (rc) return rc;
    if (!c->st.started) { c->st.t0 = t; c->st.k = 0.0; c->st.started = 1; }
    /* every sample instant t0 + k Ts in [t, t+h) (tolerance: 1e-6 Ts) */
    while (c->st.t0 + c->st.k * Ts < t + h - 1e-6 * Ts) {
        sample(c, u);
        c->st.k += 1.0;
    }
    outputs(c, y);
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_sampler_check_fields(HL_SAVED(buf, t0), HL_SAVED(buf, k), HL_SAVED(buf, started), err, errlen);
}
