/*
 * asymmetric_cylinder.c -- double-acting unequal-area cylinder (paper 001, eq. 1-2).
 *
 * States (2): chamber pressures pA (cap side), pB (rod side), absolute.
 * Inputs, held over a communication step [t0, t0 + h]: qA, qB (flows INTO
 * the chambers), x_piston, v_piston (imposed by the mechanics).  Inside the
 * step the rod moves as x(t) = x_piston + v_piston (t - t0) (first-order hold,
 * consistent with v), so the chamber volumes follow the velocity.
 *   Ap = pi/4 D_bore^2, alpha = (D_bore^2 - d_rod^2)/D_bore^2
 *   VA = V_hoseA + V_deadA + Ap xc, VB = V_hoseB + V_deadB + alpha Ap (stroke - xc),
 *        xc = x clamped to [0, stroke]
 *   QL = C_leak (pA - pB)                      (A -> B)
 *   dpA/dt = beta_A/VA (qA - QL - Ap v)
 *   dpB/dt = beta_B/VB (qB + QL + alpha Ap v)
 *   beta_i = beta_eff                         when the net flow into i >= 0
 *          = beta_eff tanh((p_i - p_min)/dp_cav) when it is < 0 (emptying):
 *     the chamber's stiffness vanishes at p_min (air release / cavitation),
 *     so an emptying chamber approaches p_min from above and never crosses it
 *     (below p_min the factor is negative and pushes the pressure back up).
 *     Continuous in the flow (the factor multiplies a flow that is zero at the
 *     switch).  After each step a pressure below p_min (an overshoot at the
 *     level of the tolerance) is set to p_min.
 * Plausibility (hl_step returns HL_WARN, logged once each as fmi2Warning): a
 * chamber pressure above k_p_max times the highest the supply makes there
 * (pA: ps; pB: ps / alpha, the annulus intensifying A's supply pressure) --
 * not from the supply: load work or a coupling artefact; the piston at an end
 * stop (x_piston outside [0, stroke]).
 * Outputs: F_piston = Ap pA - alpha Ap pB - F_friction(v) + F_endstop(x, v),
 *   F_friction = (F_c + (F_s - F_c) exp(-(v/v_s)^2)) tanh(v/v_tanh) + b_v v,
 *   F_endstop  = max(-k x - d v, 0) for x < 0, min(-k (x - stroke) - d v, 0)
 *                for x > stroke, else 0 (pushes only).
 */
#include "AsymmetricCylinder_vars.h"
#include "hl_integrator.h"
#include "hl_line.h"
#include "hl_valve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

enum { S_PA, S_PB, NS };

struct hl_core {
    double p[NP];
    double Ap, alpha;
    double u[NU];   /* inputs held over the step */
    double t0;      /* start of the current step */
    double h;       /* its length */
    double t_eval;  /* time of the current right-hand-side evaluation */
    struct {
        double t;
        double tlm_live;   /* 0 until the first step: the lines start at rest */
        double fresh;      /* 1 from hl_create to the first hl_outputs: init_steady sets the start there */
        double cA_prev, cB_prev; /* TLM waves received one step earlier */
        hl_line line;      /* TLM with a fixed delay T_line > 0: the waves received */
        double x[NS];
        hl_ode ode;
    } st;
    unsigned warned;   /* plausibility warnings given (W_*): once per instance, not state */
    char err[HL_ERRLEN];
};

enum { W_PA = 1u, W_PB = 2u, W_ENDSTOP = 4u };

static double clamp_stroke(const hl_core *c, double x)
{
    if (x < 0.0) return 0.0;
    if (x > c->p[P_stroke]) return c->p[P_stroke];
    return x;
}

static void volumes(const hl_core *c, double x, double *VA, double *VB)
{
    const double *p = c->p;
    const double xc = clamp_stroke(c, x);
    *VA = p[P_V_hoseA] + p[P_V_deadA] + c->Ap * xc;
    *VB = p[P_V_hoseB] + p[P_V_deadB] + c->alpha * c->Ap * (p[P_stroke] - xc);
}

/* bulk modulus of a chamber with net inflow q at pressure pr */
static double beta_of(const hl_core *c, double pr, double q)
{
    const double b = c->p[P_beta_eff];
    if (q >= 0.0) return b;
    return b * tanh((pr - c->p[P_p_min]) / c->p[P_dp_cav]);
}

/* flow entering each chamber: the valve's flow (plain) or the far end of the
 * transmission line (TLM): p = c - Zc q with the wave c = p_port + Zc q_port
 * sent from the valve end one communication step (the line delay) earlier */
static void inflows(const hl_core *c, double pA, double pB, double *qA, double *qB)
{
    double w[2];
    if (c->p[P_tlm] != 0.0 && c->p[P_T_line] > 0.0) {
        /* fixed delay: the wave sent at t' - T_line, from the history (at rest
         * until the first wave has travelled the line) */
        if (hl_line_at(&c->st.line, c->p[P_T_line], c->t_eval, w)) {
            *qA = *qB = 0.0;
        } else {
            *qA = (w[0] - pA) / c->p[P_Zc_A];
            *qB = (w[1] - pB) / c->p[P_Zc_B];
        }
    } else if (c->p[P_tlm] != 0.0 && c->st.tlm_live == 0.0) {
        /* lines at rest until the first exchange: the valve's first outputs come
         * from its start values, not from a wave that travelled the line */
        *qA = *qB = 0.0;
    } else if (c->p[P_tlm] != 0.0) {
        /* the wave sent at t' - T arrives at t' (T = the step): between the one
         * received a step ago and the one received now, linearly */
        const double w = c->h > 0.0 ? (c->t_eval - c->t0) / c->h : 1.0;
        const double cA_now = c->u[U_pA_port] + c->p[P_Zc_A] * c->u[U_qA];
        const double cB_now = c->u[U_pB_port] + c->p[P_Zc_B] * c->u[U_qB];
        const double cA = c->st.cA_prev + (cA_now - c->st.cA_prev) * w;
        const double cB = c->st.cB_prev + (cB_now - c->st.cB_prev) * w;
        *qA = (cA - pA) / c->p[P_Zc_A];
        *qB = (cB - pB) / c->p[P_Zc_B];
    } else {
        *qA = c->u[U_qA];
        *qB = c->u[U_qB];
    }
}

static void rhs(void *model, double t, const double *s, double *ds)
{
    hl_core *c = model;
    c->t_eval = t;
    const double v = c->u[U_v_piston];
    const double x = c->u[U_x_piston] + v * (t - c->t0);
    double VA, VB, qA, qB;
    volumes(c, x, &VA, &VB);
    inflows(c, s[S_PA], s[S_PB], &qA, &qB);
    const double QL = c->p[P_C_leak] * (s[S_PA] - s[S_PB]);
    const double netA = qA - QL - c->Ap * v;
    const double netB = qB + QL + c->alpha * c->Ap * v;
    ds[S_PA] = beta_of(c, s[S_PA], netA) / VA * netA;
    ds[S_PB] = beta_of(c, s[S_PB], netB) / VB * netB;
}

static double friction(const hl_core *c, double v)
{
    const double *p = c->p;
    const double r = v / p[P_v_s];
    return (p[P_F_c] + (p[P_F_s] - p[P_F_c]) * exp(-r * r)) * tanh(v / p[P_v_tanh]) + p[P_b_v] * v;
}

static double endstop(const hl_core *c, double x, double v)
{
    const double *p = c->p;
    if (x < 0.0) return fmax(-p[P_k_endstop] * x - p[P_d_endstop] * v, 0.0);
    if (x > p[P_stroke]) return fmin(-p[P_k_endstop] * (x - p[P_stroke]) - p[P_d_endstop] * v, 0.0);
    return 0.0;
}

/* outputs with the rod at x moving at v */
static void outputs(const hl_core *c, double x, double v, double *y)
{
    const double pA = c->st.x[S_PA], pB = c->st.x[S_PB];
    const double AA = c->Ap, AB = c->alpha * c->Ap;
    const double F_hyd = AA * pA - AB * pB;
    const double F_fr = friction(c, v);
    const double F_end = endstop(c, x, v);
    double VA, VB;
    volumes(c, x, &VA, &VB);
    y[Y_pA] = pA;
    y[Y_pB] = pB;
    y[Y_F_hydraulic] = F_hyd;
    y[Y_F_friction] = F_fr;
    y[Y_F_endstop] = F_end;
    y[Y_F_piston] = F_hyd - F_fr + F_end;
    y[Y_QL] = c->p[P_C_leak] * (pA - pB);
    y[Y_VA] = VA;
    y[Y_VB] = VB;
    inflows(c, pA, pB, &y[Y_qA_line], &y[Y_qB_line]);
    y[Y_solver_steps] = c->st.ode.n_steps;
    y[Y_Ap] = c->Ap;
    y[Y_alpha] = c->alpha;
}

HL_STANDARD_API_BUT_STATE
HL_LINE_STATE_COPY(line)

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    const double D = params[P_D_bore], d = params[P_d_rod];
    if (!(d < D)) {
        snprintf(err, errlen, "parameter d_rod = %g m must be below D_bore = %g m (valid range [0, D_bore)): "
                 "the annulus area alpha Ap must be positive", d, D);
        return NULL;
    }
    if (params[P_init_steady] != 0.0 && !(params[P_p0] < params[P_ps])) {
        snprintf(err, errlen, "parameter p0 = %g Pa must be below ps = %g Pa (valid range [0, ps)) for the "
                 "steady start (init_steady = true)", params[P_p0], params[P_ps]);
        return NULL;
    }
    if (params[P_pA_start] < params[P_p_min] || params[P_pB_start] < params[P_p_min]) {
        const int a = params[P_pA_start] < params[P_p_min];
        snprintf(err, errlen, "parameter %s = %g Pa must not be below p_min = %g Pa (valid range [p_min, inf))",
                 a ? "pA_start" : "pB_start", a ? params[P_pA_start] : params[P_pB_start], params[P_p_min]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->Ap = 0.25 * 3.14159265358979323846 * D * D;
    c->alpha = (D * D - d * d) / (D * D);
    hl_ode_init(&c->st.ode, NS, params[P_solver_rtol], params[P_solver_h_max]);
    const double p_scale = fmax(fmax(params[P_pA_start], params[P_pB_start]), 1e6);
    c->st.ode.atol[S_PA] = c->st.ode.atol[S_PB] = p_scale * 1e-6;
    c->st.x[S_PA] = params[P_pA_start];
    c->st.x[S_PB] = params[P_pB_start];
    c->st.fresh = 1.0;
    return c;
}

/* init_steady: the chamber pressures at rest that make F_piston = F_hold (README, "Steady
 * start"): pA + pB = ps + p0 (hl_valve_steady_chambers) and the hydraulic force F_hold plus the
 * friction less the end-stop force at x_piston, v_piston.  A force the supply cannot hold
 * leaves the given start and returns HL_ERR_PARAM with the message (the FMI layer reports it
 * at fmi2ExitInitializationMode). */
static int steady_start(hl_core *c, const double *u)
{
    const double *p = c->p;
    const double x = u[U_x_piston], v = u[U_v_piston];
    const double F = u[U_F_hold] + friction(c, v) - endstop(c, x, v);
    double pA, pB;
    if (!isfinite(F)) {
        snprintf(c->err, sizeof c->err, "steady start (init_steady = true): input F_hold = %g N, x_piston = %g m "
                 "or v_piston = %g m/s is not finite", u[U_F_hold], x, v);
        return HL_ERR_INPUT;
    }
    if (hl_valve_steady_chambers(F, c->Ap, c->alpha, p[P_ps], p[P_p0], p[P_p_min], &pA, &pB)) {
        snprintf(c->err, sizeof c->err, "steady start impossible: F_hold = %.6g N needs pA = %.6g Pa, "
                 "pB = %.6g Pa outside [max(p_min, p0), ps] = [%.6g, %.6g] Pa (pA + pB = ps + p0); "
                 "raise ps or D_bore, or set init_steady = false", u[U_F_hold], pA, pB,
                 fmax(p[P_p_min], p[P_p0]), p[P_ps]);
        return HL_ERR_PARAM;
    }
    c->st.x[S_PA] = pA;
    c->st.x[S_PB] = pB;
    c->st.ode.atol[S_PA] = c->st.ode.atol[S_PB] = fmax(fmax(pA, pB), 1e6) * 1e-6;
    return HL_OK;
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    int rc = HL_OK;
    memcpy(c->u, u, sizeof c->u);
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0) rc = steady_start(c, u);
    c->st.fresh = 0.0;
    outputs(c, u[U_x_piston], u[U_v_piston], y);
    return rc;
}

/* the plausibility checks after a step to t: HL_WARN with the message(s) in c->err, once each */
static int plausibility(hl_core *c, double t, double x)
{
    /* the highest pressure the supply alone makes in each chamber: ps in A, ps / alpha in B
     * (A at ps holding against B: the annulus intensifies by the area ratio) */
    const double kps = c->p[P_k_p_max] * c->p[P_ps];
    const double bound[2] = {kps, kps / c->alpha};
    const char *name[2] = {"pA", "pB"}, *what[2] = {"k_p_max ps", "k_p_max ps / alpha"};
    int w = 0;
    c->err[0] = '\0';
    for (int i = S_PA; i <= S_PB; ++i)
        if (c->st.x[i] > bound[i])
            w |= hl_warn_once(&c->warned, i == S_PA ? W_PA : W_PB, c->err, sizeof c->err,
                              "implausible chamber pressure at t = %.6g s: %s = %.4g Pa above %s = "
                              "%.4g Pa (k_p_max = %g, ps = %.4g Pa, alpha = %.4g)", t, name[i], c->st.x[i],
                              what[i], bound[i], c->p[P_k_p_max], c->p[P_ps], c->alpha);
    if (x < 0.0 || x > c->p[P_stroke])
        w |= hl_warn_once(&c->warned, W_ENDSTOP, c->err, sizeof c->err,
                          "piston at its end stop at t = %.6g s: x_piston = %.4g m outside the stroke "
                          "[0, %.4g] m", t, x, c->p[P_stroke]);
    return w ? HL_WARN : HL_OK;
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
        if (hl_line_push(&c->st.line, T, t, u[U_pA_port] + c->p[P_Zc_A] * u[U_qA],
                         u[U_pB_port] + c->p[P_Zc_B] * u[U_qB])) {
            snprintf(c->err, sizeof c->err, "communication step %.9g s at t = %.9g s is too short for the line "
                     "history: more than %d steps within T_line = %.9g s", h, t, HL_LINE_HIST - 1, T);
            return HL_ERR_INPUT;
        }
    }
    if (c->st.fresh != 0.0 && c->p[P_init_steady] != 0.0 && (rc = steady_start(c, u)) != HL_OK) return rc;
    c->st.fresh = 0.0;
    memcpy(c->u, u, sizeof c->u);
    c->t0 = t;
    c->h = h;
    rc = hl_ode_advance_err(&c->st.ode, rhs, c, t, h, c->st.x, c->err, sizeof c->err);
    if (rc == HL_ERR_LIMIT) return rc;   /* refused at a bound: the message is the integrator's */
    c->st.tlm_live = 1.0;
    c->st.cA_prev = u[U_pA_port] + c->p[P_Zc_A] * u[U_qA];
    c->st.cB_prev = u[U_pB_port] + c->p[P_Zc_B] * u[U_qB];
    c->t_eval = t + h;
    if (rc) {
        snprintf(c->err, sizeof c->err,
                 "solver diverged at t = %.9g s: pA = %g Pa, pB = %g Pa, x_piston = %g m",
                 t + h, c->st.x[S_PA], c->st.x[S_PB], u[U_x_piston]);
        return HL_ERR_SOLVER;
    }
    for (int i = S_PA; i <= S_PB; ++i)
        if (c->st.x[i] < c->p[P_p_min]) c->st.x[i] = c->p[P_p_min];
    c->st.t = t + h;
    outputs(c, u[U_x_piston] + u[U_v_piston] * h, u[U_v_piston], y);
    return plausibility(c, t + h, u[U_x_piston] + u[U_v_piston] * h);
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    int rc = hl_ode_check_saved(&c->st.ode, HL_SAVED(buf, ode), HL_SAVED(buf, x), err, errlen);
    if (!rc) rc = hl_line_check_saved(HL_SAVED(buf, line), err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
    return rc;
}
