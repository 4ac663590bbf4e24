/*
 * variable_load_hdu.c -- HDU of paper 002 pushing a variable-impedance load.
 *
 * States (7): valve y1, xv, vv | chamber pressures p1, p2 | piston x, v
 *   valve:      see hl_valve.h (Ka, Kxv, Kvf, omega_mf, zeta_mf, xv_max)
 *   volumes:    V1 = Vg1 + Ap (L0 + x),  V2 = Vg2 + Ap (L - L0 - x)
 *   continuity: dp1/dt = beta_e/V1 (Q1 - Ap v - Cip (p1 - p2) - Cep p1)
 *               dp2/dt = beta_e/V2 (Ap v + Cip (p1 - p2) - Cep p2 - Q2)
 *   load (eq. 3-5): F = K(x) x + B(x) v,  K = K0 + M|x|^3, B = Bp0 + N x^2
 *               (|x| keeps K >= K0 when the load is pulled; constant K0, Bp0
 *               when variable_load = false)
 *   piston:     m_t dv/dt = Ap (p1 - p2) - F - Ff(v) + F_stop
 *               Ff = F_coulomb tanh(v / v_coulomb) + b_viscous v
 *               F_stop = stiff spring-damper beyond both stroke ends
 * Q1 = qA and Q2 = -qB of the valve's edge flows. At t0 the spool is
 * centred, x = v = 0 (load just touched) and p1 = p2 = (ps + p0)/2.
 */
#include "VariableLoadHDU_vars.h"
#include "hl_integrator.h"
#include "hl_valve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

enum { S_Y1, S_XV, S_VV, S_P1, S_P2, S_X, S_V, NS };

struct hl_core {
    double p[NP];
    hl_valve_params valve;
    double u;                 /* input held over the step */
    struct {
        double t;
        double x[NS];
        hl_ode ode;
    } st;
    char err[HL_ERRLEN];
};

static void load_law(const hl_core *c, double x, double *K, double *B)
{
    if (c->p[P_variable_load] != 0.0) {
        const double ax = fabs(x);
        *K = c->p[P_K0] + c->p[P_M] * ax * ax * ax;
        *B = c->p[P_Bp0] + c->p[P_N] * x * x;
    } else {
        *K = c->p[P_K0];
        *B = c->p[P_Bp0];
    }
}

static void rhs(void *model, double t, const double *s, double *ds)
{
    (void)t;
    const hl_core *c = model;
    const double *p = c->p;
    const double x = s[S_X], v = s[S_V], p1 = s[S_P1], p2 = s[S_P2];

    hl_valve_derivs(&c->valve, c->u, s, ds);
    double qA, qB;
    hl_valve_flows(&c->valve, s[S_XV], p1, p2, &qA, &qB);

    const double pos = p[P_L0] + x;
    const double V1 = p[P_Vg1] + p[P_Ap] * fmax(pos, 0.0);
    const double V2 = p[P_Vg2] + p[P_Ap] * fmax(p[P_L] - pos, 0.0);
    const double q_int = p[P_Cip] * (p1 - p2);
    ds[S_P1] = p[P_beta_e] / V1 * (qA - p[P_Ap] * v - q_int - p[P_Cep] * p1);
    ds[S_P2] = p[P_beta_e] / V2 * (qB + p[P_Ap] * v + q_int - p[P_Cep] * p2);

    double K, B;
    load_law(c, x, &K, &B);
    const double F_load = K * x + B * v;
    const double F_fric = p[P_F_coulomb] * tanh(v / p[P_v_coulomb]) + p[P_b_viscous] * v;
    double F_stop = 0.0;
    if (pos < 0.0) F_stop = -p[P_k_endstop] * pos - p[P_d_endstop] * v;
    else if (pos > p[P_L]) F_stop = -p[P_k_endstop] * (pos - p[P_L]) - p[P_d_endstop] * v;

    ds[S_X] = v;
    ds[S_V] = (p[P_Ap] * (p1 - p2) - F_load - F_fric + F_stop) / p[P_m_t];
}

static void outputs(const hl_core *c, double *y)
{
    const double *s = c->st.x, *p = c->p;
    double K, B, qA, qB;
    load_law(c, s[S_X], &K, &B);
    hl_valve_flows(&c->valve, s[S_XV], s[S_P1], s[S_P2], &qA, &qB);
    y[Y_F_out] = K * s[S_X] + B * s[S_V];
    y[Y_x_piston] = s[S_X];
    y[Y_v_piston] = s[S_V];
    y[Y_p1] = s[S_P1];
    y[Y_p2] = s[S_P2];
    y[Y_pL] = s[S_P1] - s[S_P2];
    y[Y_Q1] = qA;
    y[Y_Q2] = 0.0 - qB; /* +0.0, not -0.0, when the valve is closed */
    y[Y_xv] = hl_valve_limit(&c->valve, s[S_XV]);
    y[Y_K_load] = K;
    y[Y_B_load] = B;
    y[Y_solver_steps] = c->st.ode.n_steps;
    y[Y_CdW] = p[P_Kd] * sqrt(p[P_rho] / 2.0);
    const double V1 = p[P_Vg1] + p[P_Ap] * p[P_L0];
    const double V2 = p[P_Vg2] + p[P_Ap] * (p[P_L] - p[P_L0]);
    y[Y_omega_h] = sqrt(p[P_beta_e] * p[P_Ap] * p[P_Ap] * (1.0 / V1 + 1.0 / V2) / p[P_m_t]);
}

HL_STANDARD_API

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
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->valve = (hl_valve_params){params[P_Ka], params[P_Kxv], params[P_Kvf], params[P_omega_mf],
                                 params[P_zeta_mf], params[P_xv_max], params[P_Kd], params[P_ps],
                                 params[P_p0], params[P_dp_lam],
                                 0.0, 0.0, 0.0 /* no solenoid lag, no overlap */};
    hl_ode_init(&c->st.ode, NS, params[P_solver_rtol], params[P_solver_h_max]);
    const double xv_scale = params[P_xv_max] * 1e-3;
    c->st.ode.atol[S_Y1] = xv_scale;
    c->st.ode.atol[S_XV] = xv_scale;
    c->st.ode.atol[S_VV] = xv_scale * params[P_omega_mf];
    c->st.ode.atol[S_P1] = c->st.ode.atol[S_P2] = params[P_ps] * 1e-6;
    c->st.ode.atol[S_X] = 1e-9;
    c->st.ode.atol[S_V] = 1e-7;
    c->st.x[S_P1] = c->st.x[S_P2] = 0.5 * (params[P_ps] + params[P_p0]);
    return c;
}


HL_OUTPUTS_FROM_STATE

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    c->u = u[U_u];
    rc = hl_ode_advance(&c->st.ode, rhs, c, t, h, c->st.x);
    const double ps = c->p[P_ps];
    if (!rc) {
        for (int i = S_P1; i <= S_P2; ++i)
            if (c->st.x[i] < -ps || c->st.x[i] > 10.0 * ps) rc = HL_ERR_SOLVER;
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
    return HL_OK;
}
