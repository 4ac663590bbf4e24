/*
 * variable_load.c -- the mechanical half of paper 002's HDU: the piston mass with its seal
 * friction and end stops, pushing the load of eq. 3-5, driven by the rod force of a cylinder.
 *
 * States (2): x (= x_F, displacement from the contact position, positive in compression),
 * v = dx/dt.  Input F_piston (the cylinder's rod force, positive extending), held over the
 * communication step.
 *   m_t dv/dt = F_piston - F(x, v) - Ff(v) + F_stop(L0 + x, v)
 *   F = K(x) x + B(x) v, K = K0 + M|x|^3, B = Bp0 + N x^2 (variable_load; else K0, Bp0)
 *   Ff = F_coulomb tanh(v / v_coulomb) + b_viscous v
 *   F_stop: spring-damper beyond extension 0 and L
 * (the laws: ../common/hl_load.h, the same code as VariableLoadHDU's piston, so that
 * AsymmetricCylinder + VariableLoad coupled exactly are VariableLoadHDU's equations).
 * Solver: the shared integrator, Rosenbrock-W by default (the damper B/m_t = 4.4e4 1/s).
 * Energy: E_total = m_t v^2 / 2 + U(x) + k_endstop d^2 / 2 (U = K0 x^2/2 + M|x|^5/5 with
 * variable_load, else K0 x^2/2; d the penetration beyond the stroke); the work of F_piston
 * W_in = int F_piston v dt, its absolute value, and W_diss = int (B v^2 + Ff v + d_endstop v^2
 * in a stop) dt ride along as quadratures outside the error norm, so that
 * E_balance = E_total - W_in + W_diss (E_total(t0) = 0) is the integration's error in energy.
 * Plausibility (HL_WARN once each): the piston at an end stop (L0 + x outside [0, L]); the
 * energy balance beyond energy_tol (|W_in| + W_diss) + energy_atol.
 * At t0: x = v = 0 (the load just touched).
 */
#include "VariableLoad_vars.h"
#include "hl_integrator.h"
#include "hl_load.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

enum { S_X, S_V, NX,                       /* the physical states */
       Q_W_IN = NX, Q_W_ABS, Q_W_DISS, NS };  /* the work quadratures */

struct hl_core {
    double p[NP];
    hl_load_params load;
    double F_in;    /* input held over the step */
    struct {
        double t;
        double x[NS];
        double E0;        /* stored energy at t0 (x_start): the balance's reference */
        hl_ode ode;
    } st;
    unsigned warned;   /* plausibility warnings given: once per instance, not state */
    char err[HL_ERRLEN];
};

enum { W_ENDSTOP = 1u, W_ENERGY = 2u };

/* penetration beyond the stroke at extension pos (0 inside) */
static double penetration(const hl_core *c, double pos)
{
    if (pos < 0.0) return pos;
    if (pos > c->p[P_L]) return pos - c->p[P_L];
    return 0.0;
}

static void rhs(void *model, double t, const double *s, double *ds)
{
    (void)t;
    const hl_core *c = model;
    const double x = s[S_X], v = s[S_V], pos = c->p[P_L0] + x;
    double K, B;
    hl_load_law(&c->load, x, &K, &B);
    const double F_load = K * x + B * v, F_fr = hl_load_friction(&c->load, v);
    ds[S_X] = v;
    ds[S_V] = (c->F_in - F_load - F_fr + hl_load_end_stop(&c->load, pos, v)) / c->p[P_m_t];
    const double P_in = c->F_in * v;
    ds[Q_W_IN] = P_in;
    ds[Q_W_ABS] = fabs(P_in);
    ds[Q_W_DISS] = (B * v + F_fr + (penetration(c, pos) != 0.0 ? c->p[P_d_endstop] * v : 0.0)) * v;
}

/* stored energy: kinetic, the load spring's, the end stop's */
static double stored_energy(const hl_core *c, double x, double v)
{
    const double *p = c->p, ax = fabs(x), d = penetration(c, p[P_L0] + x);
    const double U = 0.5 * p[P_K0] * x * x + (c->load.variable ? 0.2 * p[P_M] * ax * ax * ax * ax * ax : 0.0);
    return 0.5 * p[P_m_t] * v * v + U + 0.5 * p[P_k_endstop] * d * d;
}

static void outputs(const hl_core *c, double *y)
{
    const double x = c->st.x[S_X], v = c->st.x[S_V];
    double K, B;
    hl_load_law(&c->load, x, &K, &B);
    y[Y_x_piston] = c->p[P_L0] + x;
    y[Y_v_piston] = v;
    y[Y_x_F] = x;
    y[Y_F_out] = K * x + B * v;
    y[Y_K_load] = K;
    y[Y_B_load] = B;
    y[Y_F_friction] = hl_load_friction(&c->load, v);
    y[Y_F_endstop] = hl_load_end_stop(&c->load, c->p[P_L0] + x, v);
    y[Y_F_hold] = y[Y_F_out] + y[Y_F_friction] - y[Y_F_endstop];
    y[Y_solver_steps] = c->st.ode.n_steps;
    y[Y_E_total] = stored_energy(c, x, v);
    y[Y_W_in] = c->st.x[Q_W_IN];
    y[Y_W_diss] = c->st.x[Q_W_DISS];
    y[Y_E_balance] = y[Y_E_total] - c->st.E0 - c->st.x[Q_W_IN] + c->st.x[Q_W_DISS];
}

HL_STANDARD_API

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    if (params[P_L0] > params[P_L]) {
        snprintf(err, errlen, "parameter L0 = %g m must lie in [0, L] = [0, %g] m", params[P_L0], params[P_L]);
        return NULL;
    }
    if (params[P_L0] + params[P_x_start] < 0.0 || params[P_L0] + params[P_x_start] > params[P_L]) {
        snprintf(err, errlen, "parameter x_start = %g m puts the piston at L0 + x_start = %g m, outside the stroke "
                 "[0, L] = [0, %g] m", params[P_x_start], params[P_L0] + params[P_x_start], params[P_L]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->load = (hl_load_params){params[P_K0], params[P_M], params[P_Bp0], params[P_N],
                               params[P_variable_load] != 0.0, params[P_F_coulomb], params[P_v_coulomb],
                               params[P_b_viscous], params[P_k_endstop], params[P_d_endstop], params[P_L]};
    hl_ode_init(&c->st.ode, NS, params[P_solver_rtol], params[P_solver_h_max]);
    c->st.ode.n_err = NX;         /* the work integrals ride along, outside the error norm */
    c->st.ode.method = params[P_solver_stiff] != 0.0 ? HL_ODE_ROSW : HL_ODE_BS23;
    c->st.ode.atol[S_X] = 1e-9;   /* as VariableLoadHDU's piston states */
    c->st.ode.atol[S_V] = 1e-7;
    c->st.x[S_X] = params[P_x_start];
    c->st.E0 = stored_energy(c, params[P_x_start], 0.0);
    return c;
}

HL_OUTPUTS_FROM_STATE

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    c->F_in = u[U_F_piston];
    rc = hl_ode_advance_err(&c->st.ode, rhs, c, t, h, c->st.x, c->err, sizeof c->err);
    if (rc == HL_ERR_LIMIT) return rc;   /* refused at a bound: the message is the integrator's */
    if (rc) {
        snprintf(c->err, sizeof c->err, "solver diverged at t = %.9g s: x_F = %g m, v_piston = %g m/s "
                 "(F_piston = %g N)", t + h, c->st.x[S_X], c->st.x[S_V], c->F_in);
        return HL_ERR_SOLVER;
    }
    c->st.t = t + h;
    outputs(c, y);
    const double pos = c->p[P_L0] + c->st.x[S_X], *p = c->p;
    const double bound = p[P_energy_tol] * (c->st.x[Q_W_ABS] + c->st.x[Q_W_DISS]) + p[P_energy_atol];
    int w = 0;
    c->err[0] = '\0';
    if (pos < 0.0 || pos > p[P_L])
        w |= hl_warn_once(&c->warned, W_ENDSTOP, c->err, sizeof c->err,
                          "piston at its end stop at t = %.6g s: L0 + x_F = %.4g m outside the stroke [0, %.4g] m",
                          t + h, pos, p[P_L]);
    if (fabs(y[Y_E_balance]) > bound)
        w |= hl_warn_once(&c->warned, W_ENERGY, c->err, sizeof c->err,
                          "energy balance does not close at t = %.6g s: E_balance = E_total - W_in + W_diss = "
                          "%.4g J, beyond energy_tol (|W_in| + W_diss) + energy_atol = %.4g J (energy_tol = %g): "
                          "the integration is not accurate enough for this motion (solver_rtol = %g)",
                          t + h, y[Y_E_balance], bound, p[P_energy_tol], p[P_solver_rtol]);
    return w ? HL_WARN : HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    int rc = hl_ode_check_saved(&c->st.ode, HL_SAVED(buf, ode), HL_SAVED(buf, x), err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
    return rc;
}
