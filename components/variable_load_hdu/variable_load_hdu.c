/*
 * variable_load_hdu.c -- HDU of paper 002 pushing a variable-impedance load.
 *
 * States of the tested HDU (7): valve y1, xv, vv | chamber pressures p1, p2 |
 * piston x, v
 *   valve:      see hl_valve.h (Ka, Kxv, Kvf, omega_mf, zeta_mf, xv_max)
 *   volumes:    V1 = Vg1 + Ap (L0 + x),  V2 = Vg2 + Ap (L - L0 - x)
 *   continuity: dp1/dt = beta_e/V1 (Q1 - Ap v - Cip (p1 - p2) - Cep p1)
 *               dp2/dt = beta_e/V2 (Ap v + Cip (p1 - p2) - Cep p2 - Q2)
 *   piston:     m_t dv/dt = Ap (p1 - p2) - F - Ff(v) + F_stop
 *               Ff = F_coulomb tanh(v / v_coulomb) + b_viscous v
 *               F_stop = stiff spring-damper beyond both stroke ends
 *               (the load, friction and end-stop laws: ../common/hl_load.h,
 *               shared with the VariableLoad core)
 * Load F, emulated_load = false (ideal impedance, eq. 3-5):
 *               F = K(x) x + B(x) v,  K = K0 + M|x|^3, B = Bp0 + N x^2
 *               (|x| keeps K >= K0 when the load is pulled; constant K0, Bp0
 *               when variable_load = false)
 * emulated_load = true (the rig of Fig. 10/11): F is the force of a sensor
 * (k_sensor, d_sensor) between the tested piston and the piston of a second,
 * identical HDU (the load characteristics simulation HDU: L0_sim, ps_sim)
 * that is position controlled on x_F of eq. 6.  9 more states:
 *   loading valve y1s, xvs, vvs | pressures p1s (chamber pushing back), p2s |
 *   loading piston xs, vs (retraction, same sense as x) | x_F | int e
 *   sensor:     F = k_sensor (x - xs) + d_sensor (v - vs)
 *   volumes:    V1s = Vg1 + Ap (L0_sim - xs), V2s = Vg2 + Ap (L - L0_sim + xs)
 *   continuity: dp1s/dt = beta_e/V1s (Q1s + Ap vs - Cip (p1s - p2s) - Cep p1s)
 *               dp2s/dt = beta_e/V2s (-Ap vs + Cip (p1s - p2s) - Cep p2s - Q2s)
 *   piston:     m_t dvs/dt = F - Ap (p1s - p2s) - Ff(vs) - F_stop,s
 *   eq. 6:      dx_F/dt = (F - K(x_F) x_F) / B(x_F)
 *   position PI (continuous; e = x_F - xs):
 *               u_s = -K_xs (Kp_sim e + Ki_sim int e), limited to +-u_sim_max,
 *               d(int e)/dt = e, frozen while u_s is limited and e drives it
 *               further (anti-windup)
 * Q1 = qA and Q2 = -qB of the valve's edge flows. At t0 the spools are
 * centred, x = v = 0 (load just touched) and every chamber is at (ps + p0)/2
 * of its own supply.
 */
#include "VariableLoadHDU_vars.h"
#include "hl_integrator.h"
#include "hl_load.h"
#include "hl_valve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

enum { S_Y1, S_XV, S_VV, S_P1, S_P2, S_X, S_V, NS_IDEAL,
       /* emulated load only */
       S_Y1S = NS_IDEAL, S_XVS, S_VVS, S_P1S, S_P2S, S_XS, S_VS, S_XF, S_EI, NS };

struct hl_core {
    double p[NP];
    hl_valve_params valve, valve_sim;
    hl_load_params load;      /* the load law, seal friction and end stops (hl_load.h) */
    int emulated;
    double ff_gain;           /* V s/m: velocity feedforward of the load simulation HDU */
    double u;                 /* input held over the step */
    struct {
        double t;
        double x[NS];
        hl_ode ode;
        double t_sat;         /* time the spool command has been saturated without a break */
    } st;
    unsigned warned;          /* plausibility warnings given (W_*): once per instance, not state */
    char err[HL_ERRLEN];
};

enum { W_P1 = 1u, W_P2 = 2u, W_ENDSTOP = 4u, W_SAT = 8u };

/* chamber pressure derivatives of a cylinder at extension pos moving at vext */
static void chambers(const double *p, double pos, double vext, double p1, double p2,
                     double q1, double q2, double *dp1, double *dp2)
{
    const double V1 = p[P_Vg1] + p[P_Ap] * fmax(pos, 0.0);
    const double V2 = p[P_Vg2] + p[P_Ap] * fmax(p[P_L] - pos, 0.0);
    const double q_int = p[P_Cip] * (p1 - p2);
    *dp1 = p[P_beta_e] / V1 * (q1 - p[P_Ap] * vext - q_int - p[P_Cep] * p1);
    *dp2 = p[P_beta_e] / V2 * (q2 + p[P_Ap] * vext + q_int - p[P_Cep] * p2);
}

static double sensor_force(const hl_core *c, const double *s)
{
    return c->p[P_k_sensor] * (s[S_X] - s[S_XS]) + c->p[P_d_sensor] * (s[S_V] - s[S_VS]);
}

/* position controller of the load simulation HDU; *unlimited: 1 while u_s is not limited */
static double sim_command(const hl_core *c, const double *s, int *integrate)
{
    const double *p = c->p;
    const double e = s[S_XF] - s[S_XS];
    double K, B;
    hl_load_law(&c->load, s[S_XF], &K, &B);
    const double dxF = (sensor_force(c, s) - K * s[S_XF]) / B;
    const double u = -p[P_K_xs] * (p[P_Kp_sim] * e + p[P_Ki_sim] * s[S_EI]) - c->ff_gain * dxF;
    const double lim = p[P_u_sim_max];
    if (integrate) *integrate = 1;
    if (u > lim || u < -lim) {
        /* -K_xs e has the sign of u when e drives the output further into the limit */
        if (integrate && (-e) * u > 0.0) *integrate = 0;
        return u > lim ? lim : -lim;
    }
    return u;
}

static void rhs(void *model, double t, const double *s, double *ds)
{
    (void)t;
    const hl_core *c = model;
    const double *p = c->p;
    const double x = s[S_X], v = s[S_V];

    hl_valve_derivs(&c->valve, c->u, s, ds);
    double qA, qB;
    hl_valve_flows(&c->valve, s[S_XV], s[S_P1], s[S_P2], &qA, &qB);
    const double pos = p[P_L0] + x;
    chambers(p, pos, v, s[S_P1], s[S_P2], qA, qB, &ds[S_P1], &ds[S_P2]);

    double F_load;
    if (c->emulated) {
        F_load = sensor_force(c, s);
        /* load simulation HDU: extension pos_s = L0_sim - xs, moving at -vs */
        const double xs = s[S_XS], vs = s[S_VS];
        int integrate;
        const double us = sim_command(c, s, &integrate);
        hl_valve_derivs(&c->valve_sim, us, s + S_Y1S, ds + S_Y1S);
        double qAs, qBs;
        hl_valve_flows(&c->valve_sim, s[S_XVS], s[S_P1S], s[S_P2S], &qAs, &qBs);
        const double pos_s = p[P_L0_sim] - xs;
        chambers(p, pos_s, -vs, s[S_P1S], s[S_P2S], qAs, qBs, &ds[S_P1S], &ds[S_P2S]);
        ds[S_XS] = vs;
        ds[S_VS] = (F_load - p[P_Ap] * (s[S_P1S] - s[S_P2S]) - hl_load_friction(&c->load, vs)
                    - hl_load_end_stop(&c->load, pos_s, -vs)) / p[P_m_t];
        double K, B;
        hl_load_law(&c->load, s[S_XF], &K, &B);
        ds[S_XF] = (F_load - K * s[S_XF]) / B;
        ds[S_EI] = integrate ? s[S_XF] - xs : 0.0;
    } else {
        double K, B;
        hl_load_law(&c->load, x, &K, &B);
        F_load = K * x + B * v;
    }
    ds[S_X] = v;
    ds[S_V] = (p[P_Ap] * (s[S_P1] - s[S_P2]) - F_load - hl_load_friction(&c->load, v)
               + hl_load_end_stop(&c->load, pos, v)) / p[P_m_t];
}

static void outputs(const hl_core *c, double *y)
{
    const double *s = c->st.x, *p = c->p;
    double K, B, qA, qB;
    hl_load_law(&c->load, c->emulated ? s[S_XF] : s[S_X], &K, &B);
    hl_valve_flows(&c->valve, s[S_XV], s[S_P1], s[S_P2], &qA, &qB);
    y[Y_F_out] = c->emulated ? sensor_force(c, s) : K * s[S_X] + B * s[S_V];
    y[Y_x_piston] = s[S_X];
    y[Y_v_piston] = s[S_V];
    y[Y_p1] = s[S_P1];
    y[Y_p2] = s[S_P2];
    y[Y_pL] = s[S_P1] - s[S_P2];
    y[Y_Q1] = qA;
    y[Y_Q2] = 0.0 - qB; /* +0.0, not -0.0, when the valve is closed */
    y[Y_xv] = hl_valve_limit(&c->valve, s[S_XV]);
    y[Y_u_hold] = hl_valve_hold_opening(&c->valve, p[P_Cip] * (s[S_P1] - s[S_P2]), s[S_P1]) / (p[P_Ka] * p[P_Kxv]);
    y[Y_K_load] = K;
    y[Y_B_load] = B;
    y[Y_x_sim] = s[S_XS];
    y[Y_x_F_ref] = s[S_XF];
    y[Y_p1_sim] = s[S_P1S];
    y[Y_p2_sim] = s[S_P2S];
    y[Y_u_sim] = c->emulated ? 0.0 + sim_command(c, s, NULL) : 0.0; /* +0.0, not -0.0 */
    y[Y_solver_steps] = c->st.ode.n_steps;
    y[Y_CdW] = p[P_Kd] * sqrt(p[P_rho] / 2.0);
    const double V1 = p[P_Vg1] + p[P_Ap] * p[P_L0];
    const double V2 = p[P_Vg2] + p[P_Ap] * (p[P_L] - p[P_L0]);
    y[Y_Kv_sim] = p[P_Kp_sim] * p[P_K_xs] * p[P_Ka] * p[P_Kxv] * p[P_Kd]
                  * sqrt(0.5 * (p[P_ps_sim] - p[P_p0])) / p[P_Ap];
    y[Y_omega_h] = sqrt(p[P_beta_e] * p[P_Ap] * p[P_Ap] * (1.0 / V1 + 1.0 / V2) / p[P_m_t]);
}

HL_STANDARD_API

/* init_steady: the tested HDU at rest at x_start (README, "Steady start"): Ap pL = the load's
 * force less the end stop's, p1 + p2 = ps + p0 (hl_valve_steady_chambers, alpha = 1), the
 * spool at the opening that feeds the seal leakage Cip pL (hl_valve_hold_opening); 1 and the
 * message when the supply cannot hold the load */
static int steady_start(hl_core *c, char *err, size_t errlen)
{
    const double *p = c->p, x = p[P_x_start];
    double K, B, p1, p2;
    hl_load_law(&c->load, x, &K, &B);
    const double F = K * x - hl_load_end_stop(&c->load, p[P_L0] + x, 0.0);
    if (hl_valve_steady_chambers(F, p[P_Ap], 1.0, p[P_ps], p[P_p0], 0.0, &p1, &p2)) {
        snprintf(err, errlen, "steady start impossible: the load force %.6g N at x_start = %.6g m needs p1 = %.6g Pa, "
                 "p2 = %.6g Pa outside [p0, ps] = [%.6g, %.6g] Pa (p1 + p2 = ps + p0); lower x_start or K0, raise "
                 "ps, or set init_steady = false", F, x, p1, p2, p[P_p0], p[P_ps]);
        return 1;
    }
    c->st.x[S_P1] = p1;
    c->st.x[S_P2] = p2;
    c->st.x[S_Y1] = c->st.x[S_XV] = hl_valve_hold_opening(&c->valve, p[P_Cip] * (p1 - p2), p1);
    return 0;
}

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    if (!(params[P_ps] > params[P_p0])) {
        snprintf(err, errlen, "parameter ps = %g Pa must be above p0 = %g Pa (valid range (p0, inf))",
                 params[P_ps], params[P_p0]);
        return NULL;
    }
    if (params[P_L0] > params[P_L]) {
        snprintf(err, errlen, "parameter L0 = %g m must lie in [0, L] = [0, %g] m", params[P_L0], params[P_L]);
        return NULL;
    }
    if (params[P_ps_sim] <= params[P_p0]) {
        snprintf(err, errlen, "parameter ps_sim = %g Pa must be above p0 = %g Pa (valid range (p0, inf))",
                 params[P_ps_sim], params[P_p0]);
        return NULL;
    }
    if (params[P_L0_sim] > params[P_L]) {
        snprintf(err, errlen, "parameter L0_sim = %g m must lie in [0, L] = [0, %g] m",
                 params[P_L0_sim], params[P_L]);
        return NULL;
    }
    if (params[P_L0] + params[P_x_start] < 0.0 || params[P_L0] + params[P_x_start] > params[P_L]
        || (params[P_emulated_load] != 0.0 && params[P_x_start] != 0.0)) {
        snprintf(err, errlen, "parameter x_start = %g m must keep L0 + x_start in [0, L] = [0, %g] m and be 0 with "
                 "emulated_load = true (the rig starts unloaded)", params[P_x_start], params[P_L]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->valve = (hl_valve_params){params[P_Ka], params[P_Kxv], params[P_Kvf], params[P_omega_mf],
                                 params[P_zeta_mf], params[P_xv_max], params[P_Kd], params[P_ps],
                                 params[P_p0], params[P_dp_lam],
                                 0.0, 0.0, 0.0 /* no solenoid lag, no overlap */};
    c->valve_sim = c->valve;
    c->load = (hl_load_params){params[P_K0], params[P_M], params[P_Bp0], params[P_N],
                               params[P_variable_load] != 0.0, params[P_F_coulomb], params[P_v_coulomb],
                               params[P_b_viscous], params[P_k_endstop], params[P_d_endstop], params[P_L]};
    c->valve_sim.ps = params[P_ps_sim];
    c->ff_gain = params[P_ff_sim] * params[P_Ap]
               / (params[P_Ka] * params[P_Kxv] * params[P_Kd] * sqrt(0.5 * (params[P_ps_sim] - params[P_p0])));
    c->emulated = params[P_emulated_load] != 0.0;
    hl_ode_init(&c->st.ode, c->emulated ? NS : NS_IDEAL, params[P_solver_rtol], params[P_solver_h_max]);
    c->st.ode.method = params[P_solver_stiff] != 0.0 ? HL_ODE_ROSW : HL_ODE_BS23;
    const double xv_scale = params[P_xv_max] * 1e-3;
    c->st.ode.atol[S_Y1] = xv_scale;
    c->st.ode.atol[S_XV] = xv_scale;
    c->st.ode.atol[S_VV] = xv_scale * params[P_omega_mf];
    c->st.ode.atol[S_P1] = c->st.ode.atol[S_P2] = params[P_ps] * 1e-6;
    c->st.ode.atol[S_X] = 1e-9;
    c->st.ode.atol[S_V] = 1e-7;
    c->st.x[S_P1] = c->st.x[S_P2] = 0.5 * (params[P_ps] + params[P_p0]);
    c->st.x[S_X] = params[P_x_start];
    if (params[P_init_steady] != 0.0 && steady_start(c, err, errlen)) {
        free(c);
        return NULL;
    }
    if (c->emulated) {
        for (int i = 0; i < 3; ++i) c->st.ode.atol[S_Y1S + i] = c->st.ode.atol[S_Y1 + i];
        c->st.ode.atol[S_P1S] = c->st.ode.atol[S_P2S] = params[P_ps_sim] * 1e-6;
        c->st.ode.atol[S_XS] = c->st.ode.atol[S_XF] = 1e-9;
        c->st.ode.atol[S_VS] = 1e-7;
        c->st.ode.atol[S_EI] = 1e-9 * 1e-2;   /* m s: 1 nm over 10 ms */
        c->st.x[S_P1S] = c->st.x[S_P2S] = 0.5 * (params[P_ps_sim] + params[P_p0]);
    }
    return c;
}


HL_OUTPUTS_FROM_STATE

/* plausibility after a step to t (the tested HDU): chamber pressures above k_p_max ps, the
 * piston at an end stop, the valve saturated longer than t_sat_max; HL_WARN, once each */
static int plausibility(hl_core *c, double t, double h)
{
    const double *p = c->p, *s = c->st.x;
    const double bound = p[P_k_p_max] * p[P_ps], pos = p[P_L0] + s[S_X];
    int w = 0;
    c->err[0] = '\0';
    for (int i = S_P1; i <= S_P2; ++i)
        if (s[i] > bound)
            w |= hl_warn_once(&c->warned, i == S_P1 ? W_P1 : W_P2, c->err, sizeof c->err,
                              "implausible chamber pressure at t = %.6g s: %s = %.4g Pa above k_p_max ps = "
                              "%.4g Pa (k_p_max = %g, ps = %.4g Pa)", t, i == S_P1 ? "p1" : "p2", s[i], bound,
                              p[P_k_p_max], p[P_ps]);
    if (pos < 0.0 || pos > p[P_L])
        w |= hl_warn_once(&c->warned, W_ENDSTOP, c->err, sizeof c->err,
                          "piston at its end stop at t = %.6g s: L0 + x_piston = %.4g m outside the stroke "
                          "[0, %.4g] m", t, pos, p[P_L]);
    c->st.t_sat = hl_valve_saturated(&c->valve, c->u, s) ? c->st.t_sat + h : 0.0;
    if (c->st.t_sat > p[P_t_sat_max])
        w |= hl_warn_once(&c->warned, W_SAT, c->err, sizeof c->err,
                          "valve saturated at t = %.6g s: spool command Ka Kxv u = %.4g m (u = %.4g V) at or "
                          "beyond xv_max = %.4g m for %.4g s, longer than t_sat_max = %.4g s", t,
                          c->valve.Ka * c->valve.Kxv * c->u, c->u, c->valve.xv_max, c->st.t_sat, p[P_t_sat_max]);
    return w ? HL_WARN : HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    c->u = u[U_u];
    rc = hl_ode_advance_err(&c->st.ode, rhs, c, t, h, c->st.x, c->err, sizeof c->err);
    if (rc == HL_ERR_LIMIT) return rc;   /* refused at a bound: the message is the integrator's */
    const double ps = c->p[P_ps];
    if (!rc) {
        for (int i = S_P1; i <= S_P2; ++i)
            if (c->st.x[i] < -ps || c->st.x[i] > 10.0 * ps) rc = HL_ERR_SOLVER;
        if (c->emulated)
            for (int i = S_P1S; i <= S_P2S; ++i)
                if (c->st.x[i] < -c->p[P_ps_sim] || c->st.x[i] > 10.0 * c->p[P_ps_sim]) rc = HL_ERR_SOLVER;
    }
    if (rc) {
        snprintf(c->err, sizeof c->err,
                 "solver diverged at t = %.9g s: p1 = %g Pa, p2 = %g Pa, x_piston = %g m "
                 "(pressures must stay in [-ps, 10 ps])",
                 t + h, c->st.x[S_P1], c->st.x[S_P2], c->st.x[S_X]);
        return HL_ERR_SOLVER;
    }
    c->st.t = t + h;
    outputs(c, y);
    return plausibility(c, t + h, h);
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    int rc = hl_ode_check_saved(&c->st.ode, HL_SAVED(buf, ode), HL_SAVED(buf, x), err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, t_sat), 1, "t_sat", err, errlen);
    return rc;
}
