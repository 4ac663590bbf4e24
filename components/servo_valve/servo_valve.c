/*
 * servo_valve.c -- the valve of hl_valve.h as a component of its own.
 * States: y1, xv, vv (spool) and, when T_sol > 0, the solenoid current i.
 * Flows are algebraic in the spool position and the port pressures (inputs),
 * evaluated at the communication points.  Plausibility: the spool command
 * saturated (|Ka Kxv u| >= xv_max) for longer than t_sat_max -> hl_step
 * returns HL_WARN, logged once as fmi2Warning.  With T_sol = 0 the solenoid lag is off
 * and the integrator sees 3 states; the overlaps enter only the flow law.
 * spool_exact (default): the spool dynamics are linear under the held command, so each
 * communication step is their exact solution (hl_lti: matrix exponential, computed once
 * per step size); the integrator only while the solenoid current saturates.
 */
#include "ServoValve_vars.h"
#include "hl_integrator.h"
#include "hl_valve.h"
#include "hl_line.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct hl_core {
    double p[NP];
    hl_valve_params valve;
    hl_lti spool;          /* exact steps of the linear spool dynamics (spool_exact) */
    double u;
    struct {
        double x[HL_VALVE_NSTATES_MAX];
        hl_ode ode;
        double t;          /* time of the last communication point */
        hl_line line;      /* TLM with a fixed delay T_line > 0: the waves received */
        double t_sat;      /* time the spool command has been saturated without a break */
        double fresh;      /* 1 from hl_create to the first outputs: init_steady sets the spool there */
    } st;
    unsigned warned;       /* plausibility warning given: once per instance, not state */
    char err[HL_ERRLEN];
};

HL_STANDARD_API_BUT_STATE
HL_LINE_STATE_COPY(line)

static void rhs(void *model, double t, const double *s, double *ds)
{
    (void)t;
    const hl_core *c = model;
    hl_valve_derivs(&c->valve, c->u, s, ds);
}

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    if (!(params[P_ps] > params[P_p0])) {
        snprintf(err, errlen, "parameter ps = %g Pa must be above p0 = %g Pa (valid range (p0, inf))",
                 params[P_ps], params[P_p0]);
        return NULL;
    }
    if (!(params[P_overlap_pos] < params[P_xv_max])) {
        snprintf(err, errlen, "parameter overlap_pos = %g m must be below xv_max = %g m (valid range [0, xv_max))",
                 params[P_overlap_pos], params[P_xv_max]);
        return NULL;
    }
    if (!(params[P_overlap_neg] < params[P_xv_max])) {
        snprintf(err, errlen, "parameter overlap_neg = %g m must be below xv_max = %g m (valid range [0, xv_max))",
                 params[P_overlap_neg], params[P_xv_max]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->valve = (hl_valve_params){params[P_Ka], params[P_Kxv], params[P_Kvf], params[P_omega_mf],
                                 params[P_zeta_mf], params[P_xv_max], params[P_Kd], params[P_ps],
                                 params[P_p0], params[P_dp_lam],
                                 params[P_T_sol], params[P_overlap_pos], params[P_overlap_neg]};
    hl_ode_init(&c->st.ode, hl_valve_nstates(&c->valve), params[P_solver_rtol], params[P_solver_h_max]);
    const double sc = params[P_xv_max] * 1e-3;
    c->st.ode.atol[0] = c->st.ode.atol[1] = sc;
    c->st.ode.atol[2] = sc * params[P_omega_mf];
    c->st.ode.atol[3] = sc / params[P_Kxv]; /* solenoid current (used only when T_sol > 0) */
    double A[4][4];
    hl_valve_linear(&c->valve, A);
    hl_lti_init(&c->spool, hl_valve_nstates(&c->valve), A);
    c->st.fresh = 1.0;
    return c;
}

/* the opening that feeds q into port A at rest (hl_valve_hold_opening) */
static double hold_opening(const hl_core *c, double q, double pA)
{
    return hl_valve_hold_opening(&c->valve, q, pA);
}

/* init_steady: the spool at rest at xv_hold (y1 = xv = xv_hold, vv = 0, i = xv_hold / Kxv) */
static void steady_spool(hl_core *c, double xv)
{
    c->st.x[0] = c->st.x[1] = xv;
    c->st.x[2] = 0.0;
    c->st.x[3] = xv / c->valve.Kxv;
}


/* The spool over [t, t + h] with u held: exactly (spool_exact, while the dynamics are linear),
 * else by the shared adaptive integrator */
static int spool_advance(hl_core *c, double t, double h)
{
    if (c->p[P_spool_exact] != 0.0 && h > 0.0) {
        double x[HL_VALVE_NSTATES_MAX], b[HL_VALVE_NSTATES_MAX];
        memcpy(x, c->st.x, sizeof x);
        hl_valve_linear_input(&c->valve, c->u, b);
        hl_lti_step(&c->spool, h, b, x);
        if (hl_valve_linear_holds(&c->valve, c->st.x, x)) {
            memcpy(c->st.x, x, sizeof x);
            return HL_OK;
        }
    }
    return hl_ode_advance_err(&c->st.ode, rhs, c, t, h, c->st.x, c->err, sizeof c->err);
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    const double xv_hold = hold_opening(c, u[U_q_hold], u[U_pA]);
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0 && isfinite(xv_hold)) steady_spool(c, xv_hold);
    c->st.fresh = 0.0;
    y[Y_u_hold] = xv_hold / (c->valve.Ka * c->valve.Kxv);
    y[Y_xv] = hl_valve_limit(&c->valve, c->st.x[1]);
    if (c->p[P_tlm] != 0.0) {
        /* wave arriving from the chamber end: c = p_far - Zc q_far (both from the
         * previous communication point, i.e. delayed by the line delay) */
        double cA = u[U_pA] - c->p[P_Zc_A] * u[U_qA_line];
        double cB = u[U_pB] - c->p[P_Zc_B] * u[U_qB_line];
        if (c->p[P_T_line] > 0.0 && c->st.line.n > 0) {
            /* fixed delay: the wave sent at t - T_line; before the first one has
             * travelled the line, the first one received (the lines start at rest) */
            double w[2];
            if (hl_line_at(&c->st.line, c->p[P_T_line], c->st.t, w)) {
                w[0] = c->st.line.c[0][0];
                w[1] = c->st.line.c[1][0];
            }
            cA = w[0];
            cB = w[1];
        }
        y[Y_qA] = hl_valve_tlm_flow(&c->valve, c->st.x[1], 0, cA, c->p[P_Zc_A], &y[Y_pA_port]);
        y[Y_qB] = hl_valve_tlm_flow(&c->valve, c->st.x[1], 1, cB, c->p[P_Zc_B], &y[Y_pB_port]);
    } else {
        hl_valve_flows(&c->valve, c->st.x[1], u[U_pA], u[U_pB], &y[Y_qA], &y[Y_qB]);
        y[Y_pA_port] = u[U_pA];
        y[Y_pB_port] = u[U_pB];
    }
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    if (c->p[P_tlm] != 0.0 && c->p[P_T_line] > 0.0) {
        const double T = c->p[P_T_line];
        if (h > T * (1.0 + 1e-9)) {
            snprintf(c->err, sizeof c->err, "communication step %.9g s at t = %.9g s exceeds the line delay "
                     "T_line = %.9g s (valid steps (0, T_line]): the wave it needs is not sent yet", h, t, T);
            return HL_ERR_INPUT;
        }
        if (hl_line_push(&c->st.line, T, t, u[U_pA] - c->p[P_Zc_A] * u[U_qA_line],
                         u[U_pB] - c->p[P_Zc_B] * u[U_qB_line])) {
            snprintf(c->err, sizeof c->err, "communication step %.9g s at t = %.9g s is too short for the line "
                     "history: more than %d steps within T_line = %.9g s", h, t, HL_LINE_HIST - 1, T);
            return HL_ERR_INPUT;
        }
    }
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0) steady_spool(c, hold_opening(c, u[U_q_hold], u[U_pA]));
    c->st.fresh = 0.0;
    c->u = u[U_u];
    rc = spool_advance(c, t, h);
    if (rc == HL_ERR_LIMIT) return rc;   /* refused at a bound: the message is the integrator's */
    if (rc) {
        snprintf(c->err, sizeof c->err, "solver diverged at t = %.9g s (spool state not finite)", t + h);
        return HL_ERR_SOLVER;
    }
    c->st.t = t + h;
    hl_outputs(c, u, y);
    c->st.t_sat = hl_valve_saturated(&c->valve, c->u, c->st.x) ? c->st.t_sat + h : 0.0;
    c->err[0] = '\0';
    if (c->st.t_sat > c->p[P_t_sat_max] &&
        hl_warn_once(&c->warned, 1u, c->err, sizeof c->err,
                     "valve saturated at t = %.6g s: spool command Ka Kxv u = %.4g m (u = %.4g V) at or beyond "
                     "xv_max = %.4g m for %.4g s, longer than t_sat_max = %.4g s", t + h,
                     c->valve.Ka * c->valve.Kxv * c->u, c->u, c->valve.xv_max, c->st.t_sat, c->p[P_t_sat_max]))
        return HL_WARN;
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    int rc = hl_ode_check_saved(&c->st.ode, HL_SAVED(buf, ode), HL_SAVED(buf, x), err, errlen);
    if (!rc) rc = hl_line_check_saved(HL_SAVED(buf, line), err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, x), HL_VALVE_NSTATES_MAX, "x", err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, t_sat), 1, "t_sat", err, errlen);
    return rc;
}
