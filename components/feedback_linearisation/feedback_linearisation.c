/*
 * feedback_linearisation.c -- MIMO feedback-linearising position controller of
 * the hydraulic HyQ leg (model FeedbackLinearisation; paper 001 sec. IV.C).
 *
 * At each sample k (t_k = t0 + k Ts), with the measured state held from the
 * start of the communication step (q, qd, pA, pB per joint):
 *
 *   model (the controller's own parameters):
 *     F_i   = Ap pA_i - alpha Ap pB_i
 *     qdd   = f(q, qd, F) = B(q)^-1 (r(q) F - C(q,qd) qd - G(q) - D qd)
 *     r_i   = a b sin(q_i + theta0)/L_i,  L_i = sqrt(a^2 + b^2 - 2ab cos(q_i + theta0))
 *     x_i   = clamp(L_i - L_retracted_i, 0, stroke_i),  v_i = r_i qd_i
 *     VA = V_hoseA + V_deadA + Ap x,  VB = V_hoseB + V_deadB + alpha Ap (stroke - x)
 *     Fdot_i = fF_i + gF_i U_i  (flows linear in the law output U outside the dead band)
 *       s = +1: KqA = Kd Ka Kxv sq(ps - pA), KqB = Kd Ka Kxv sq(pB - p0)
 *       s = -1: KqA = Kd Ka Kxv sq(pA - p0), KqB = Kd Ka Kxv sq(ps - pB)
 *       gF = beta (Ap KqA/VA + alpha Ap KqB/VB)
 *       fF = -beta (Ap (QL + Ap v)/VA + alpha Ap (QL + alpha Ap v)/VB),  QL = C_leak (pA - pB)
 *   qddd = J + B^-1 diag(r) (fF + gF U) = F_q + G_q U
 *     J = (df/dq) qd + (df/dqd) qdd at constant F, by central differences
 *     (dq = 1e-6 rad, dqd = 1e-3 rad/s); F_q = J + B^-1 r fF, G_q = B^-1 diag(r gF)
 *   V (eq. 15) with backward differences of the sampled reference,
 *   U = G_q^-1(-F_q + V) (eq. 13) or U = G_q^-1(-F_q) + V (eq. 16),
 *   branch: computed with the previous sample's sign of U per joint (+1 at
 *   the first sample); if a joint's U comes out with the other sign, U is
 *   recomputed once with the signs of that result, and that is used.
 *   u = U + overlap_pos/(Ka Kxv) (U > u_eps), U - overlap_neg/(Ka Kxv) (U < -u_eps),
 *       linear through zero inside |U| <= u_eps; then clamped to [u_min, u_max].
 * Outputs held between samples.
 */
#include "FeedbackLinearisation_vars.h"
#include "hl_pid.h"
#include "hl_valve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

static const double HL_PI = 3.14159265358979323846;

struct hl_core {
    double p[NP];
    double Ap, alpha, kv;     /* piston area, area ratio, Kd Ka Kxv */
    struct {
        hl_sampler clk;
        double rh[2][3];      /* reference samples k-1, k-2, k-3 per joint */
        double nref;          /* reference samples taken                   */
        double sgn[2];        /* branch of the last sample                 */
        double y[NY];         /* held outputs                              */
    } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

typedef struct { double a, b, theta0, Lret, stroke, damp; } joint_geo;

static joint_geo geo(const double *p, int i)
{
    joint_geo j;
    if (i == 0) {
        j.a = p[P_a_hip]; j.b = p[P_b_hip]; j.theta0 = p[P_theta0_hip];
        j.Lret = p[P_L_retracted_hip]; j.stroke = p[P_stroke_hip]; j.damp = p[P_damp_hip];
    } else {
        j.a = p[P_a_knee]; j.b = p[P_b_knee]; j.theta0 = p[P_theta0_knee];
        j.Lret = p[P_L_retracted_knee]; j.stroke = p[P_stroke_knee]; j.damp = p[P_damp_knee];
    }
    return j;
}

static double cyl_len(const joint_geo *j, double q)
{
    return sqrt(j->a * j->a + j->b * j->b - 2.0 * j->a * j->b * cos(q + j->theta0));
}

static double cyl_lever(const joint_geo *j, double q)
{
    return j->a * j->b * sin(q + j->theta0) / cyl_len(j, q);
}

/* B (B11, B12, B22) */
static void inertia(const double *p, const double *q, double B[3])
{
    const double l1 = p[P_l_femur], m1 = p[P_m_femur], m2 = p[P_m_tibia];
    const double d1 = p[P_c_femur] * l1, d2 = p[P_c_tibia] * p[P_l_tibia];
    const double I1 = p[P_I_femur], I2 = p[P_I_tibia], c2 = cos(q[1]);
    B[0] = I1 + m1 * d1 * d1 + I2 + m2 * (l1 * l1 + d2 * d2 + 2.0 * l1 * d2 * c2);
    B[1] = I2 + m2 * (d2 * d2 + l1 * d2 * c2);
    B[2] = I2 + m2 * d2 * d2;
}

static void solve2(const double B[3], const double *b, double *x)
{
    const double det = B[0] * B[2] - B[1] * B[1];
    x[0] = (B[2] * b[0] - B[1] * b[1]) / det;
    x[1] = (B[0] * b[1] - B[1] * b[0]) / det;
}

/* qdd = B^-1 (r F - C qd - G - D qd) at (q, qd) with forces F */
static void accel(const double *p, const double *q, const double *w, const double *F, double *qdd)
{
    const double l1 = p[P_l_femur], m1 = p[P_m_femur], m2 = p[P_m_tibia];
    const double d1 = p[P_c_femur] * l1, d2 = p[P_c_tibia] * p[P_l_tibia], g = p[P_g];
    double B[3], tau[2];
    inertia(p, q, B);
    const double h = m2 * l1 * d2 * sin(q[1]);
    const double cq[2] = {-h * (2.0 * w[0] * w[1] + w[1] * w[1]), h * w[0] * w[0]};
    const double s12 = sin(q[0] + q[1]);
    const double G[2] = {g * (m1 * d1 + m2 * l1) * sin(q[0]) + g * m2 * d2 * s12, g * m2 * d2 * s12};
    for (int i = 0; i < 2; ++i) {
        const joint_geo j = geo(p, i);
        tau[i] = cyl_lever(&j, q[i]) * F[i] - cq[i] - G[i] - j.damp * w[i];
    }
    solve2(B, tau, qdd);
}

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    const double *p = params;
    if (!(p[P_d_rod] < p[P_D_bore])) {
        snprintf(err, errlen, "parameter d_rod = %g m must be below D_bore = %g m (valid range [0, %g))",
                 p[P_d_rod], p[P_D_bore], p[P_D_bore]);
        return NULL;
    }
    if (!(p[P_p0] < p[P_ps])) {
        snprintf(err, errlen, "parameter p0 = %g Pa must be below ps = %g Pa (valid range [0, %g))",
                 p[P_p0], p[P_ps], p[P_ps]);
        return NULL;
    }
    if (!(p[P_u_min] < p[P_u_max])) {
        snprintf(err, errlen, "parameter u_min = %g V must be below u_max = %g V", p[P_u_min], p[P_u_max]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    c->Ap = 0.25 * HL_PI * p[P_D_bore] * p[P_D_bore];
    c->alpha = 1.0 - (p[P_d_rod] / p[P_D_bore]) * (p[P_d_rod] / p[P_D_bore]);
    c->kv = p[P_Kd] * p[P_Ka] * p[P_Kxv];
    c->st.sgn[0] = c->st.sgn[1] = 1.0;
    return c;
}


/* the model at one state: forces, acceleration, F_q and G_q (row-major) for
 * the flow branches sgn[] */
typedef struct { double F[2], qdd[2], Fq[2], Gq[4]; } model_out;

static void model_eval(const hl_core *c, const double *q, const double *w, const double *pA,
                       const double *pB, const double *sgn, model_out *m)
{
    const double *p = c->p;
    const double Ap = c->Ap, al = c->alpha, beta = p[P_beta_eff];
    double r[2], fF[2], gF[2];
    for (int i = 0; i < 2; ++i) {
        const joint_geo j = geo(p, i);
        m->F[i] = Ap * pA[i] - al * Ap * pB[i];
        r[i] = cyl_lever(&j, q[i]);
        const double r_min = 1e-6 * j.a;          /* outside the triangle's range only */
        if (fabs(r[i]) < r_min) r[i] = r[i] < 0.0 ? -r_min : r_min;
        double x = cyl_len(&j, q[i]) - j.Lret;
        if (x < 0.0) x = 0.0;
        if (x > j.stroke) x = j.stroke;
        const double v = r[i] * w[i];
        const double VA = p[P_V_hoseA] + p[P_V_deadA] + Ap * x;
        const double VB = p[P_V_hoseB] + p[P_V_deadB] + al * Ap * (j.stroke - x);
        double KqA, KqB;
        if (sgn[i] >= 0.0) {
            KqA = c->kv * hl_sqrt_reg(p[P_ps] - pA[i], p[P_dp_lam]);
            KqB = c->kv * hl_sqrt_reg(pB[i] - p[P_p0], p[P_dp_lam]);
        } else {
            KqA = c->kv * hl_sqrt_reg(pA[i] - p[P_p0], p[P_dp_lam]);
            KqB = c->kv * hl_sqrt_reg(p[P_ps] - pB[i], p[P_dp_lam]);
        }
        const double QL = p[P_C_leak] * (pA[i] - pB[i]);
        gF[i] = beta * (Ap * KqA / VA + al * Ap * KqB / VB);
        /* floor: 1e-6 of the gain at mid stroke with ps/2 across each edge */
        const double Vm = p[P_V_hoseA] + p[P_V_deadA] + 0.5 * Ap * j.stroke;
        const double g_min = 1e-6 * beta * Ap * c->kv * sqrt(0.5 * p[P_ps]) / Vm;
        if (!(gF[i] > g_min)) gF[i] = g_min;
        fF[i] = -beta * (Ap * (QL + Ap * v) / VA + al * Ap * (QL + al * Ap * v) / VB);
    }
    accel(p, q, w, m->F, m->qdd);
    /* J = (df/dq) qd + (df/dqd) qdd, central differences at constant F */
    double J[2] = {0.0, 0.0};
    const double dq = 1e-6, dw = 1e-3;
    for (int k = 0; k < 2; ++k) {
        double qp[2] = {q[0], q[1]}, qm[2] = {q[0], q[1]}, wp[2] = {w[0], w[1]}, wm[2] = {w[0], w[1]};
        double fp[2], fm[2];
        qp[k] += dq; qm[k] -= dq;
        accel(p, qp, w, m->F, fp);
        accel(p, qm, w, m->F, fm);
        for (int i = 0; i < 2; ++i) J[i] += (fp[i] - fm[i]) / (2.0 * dq) * w[k];
        wp[k] += dw; wm[k] -= dw;
        accel(p, q, wp, m->F, fp);
        accel(p, q, wm, m->F, fm);
        for (int i = 0; i < 2; ++i) J[i] += (fp[i] - fm[i]) / (2.0 * dw) * m->qdd[k];
    }
    double B[3], b[2], x[2];
    inertia(p, q, B);
    b[0] = r[0] * fF[0];
    b[1] = r[1] * fF[1];
    solve2(B, b, x);
    m->Fq[0] = J[0] + x[0];
    m->Fq[1] = J[1] + x[1];
    /* G_q = B^-1 diag(r gF): column k = B^-1 e_k r_k gF_k */
    for (int k = 0; k < 2; ++k) {
        double e[2] = {0.0, 0.0};
        e[k] = r[k] * gF[k];
        solve2(B, e, x);
        m->Gq[0 * 2 + k] = x[0];
        m->Gq[1 * 2 + k] = x[1];
    }
}

/* U from the model and V for the chosen law */
static void law(const hl_core *c, const model_out *m, const double *V, double *Uff, double *U)
{
    const double *G = m->Gq;
    const double det = G[0] * G[3] - G[1] * G[2];
    const double a0 = -m->Fq[0], a1 = -m->Fq[1];
    Uff[0] = (G[3] * a0 - G[1] * a1) / det;
    Uff[1] = (G[0] * a1 - G[2] * a0) / det;
    if (c->p[P_modified] != 0.0) {
        U[0] = Uff[0] + V[0];
        U[1] = Uff[1] + V[1];
    } else {
        const double b0 = a0 + V[0], b1 = a1 + V[1];
        U[0] = (G[3] * b0 - G[1] * b1) / det;
        U[1] = (G[0] * b1 - G[2] * b0) / det;
    }
}

/* the overlap (dead band) inverse and the saturation */
static double valve_command(const double *p, double U)
{
    const double kx = p[P_Ka] * p[P_Kxv];
    return hl_deadband_inverse(U, p[P_overlap_pos] / kx, p[P_overlap_neg] / kx, p[P_u_eps], p[P_u_min], p[P_u_max]);
}

static void sample(hl_core *c, const double *u)
{
    const double *p = c->p, Ts = p[P_Ts];
    const double q[2] = {u[U_q_hip], u[U_q_knee]}, w[2] = {u[U_dq_hip], u[U_dq_knee]};
    const double pA[2] = {u[U_pA_hip], u[U_pA_knee]}, pB[2] = {u[U_pB_hip], u[U_pB_knee]};
    const double ref[2] = {u[U_q_ref_hip], u[U_q_ref_knee]};
    const double ka[2] = {p[P_k1a], p[P_k2a]}, kd[2] = {p[P_k1d], p[P_k2d]}, kp[2] = {p[P_k1p], p[P_k2p]};
    const double n = c->st.nref;
    model_out m;
    double sgn[2] = {c->st.sgn[0], c->st.sgn[1]};
    model_eval(c, q, w, pA, pB, sgn, &m);
    double V[2];
    for (int i = 0; i < 2; ++i) {
        const double *h = c->st.rh[i];
        const double vr = n >= 1 ? (ref[i] - h[0]) / Ts : 0.0;
        const double ar = n >= 2 ? (ref[i] - 2.0 * h[0] + h[1]) / (Ts * Ts) : 0.0;
        const double jr = n >= 3 ? (ref[i] - 3.0 * h[0] + 3.0 * h[1] - h[2]) / (Ts * Ts * Ts) : 0.0;
        V[i] = p[P_k_jerk_ref] * jr + ka[i] * (ar - m.qdd[i]) + kd[i] * (vr - w[i]) + kp[i] * (ref[i] - q[i]);
    }
    double Uff[2], U[2];
    law(c, &m, V, Uff, U);
    double s2[2];
    int flip = 0;
    for (int i = 0; i < 2; ++i) {
        s2[i] = U[i] > 0.0 ? 1.0 : (U[i] < 0.0 ? -1.0 : sgn[i]);
        if (s2[i] != sgn[i]) flip = 1;
    }
    if (flip) {
        sgn[0] = s2[0];
        sgn[1] = s2[1];
        model_eval(c, q, w, pA, pB, sgn, &m);
        law(c, &m, V, Uff, U);   /* qdd, F and V do not depend on the branch */
    }
    for (int i = 0; i < 2; ++i) {
        c->st.sgn[i] = U[i] > 0.0 ? 1.0 : (U[i] < 0.0 ? -1.0 : sgn[i]);
        double *h = c->st.rh[i];
        h[2] = h[1];
        h[1] = h[0];
        h[0] = ref[i];
    }
    c->st.nref = n + 1.0;
    double *y = c->st.y;
    y[Y_u_hip] = valve_command(p, U[0]);
    y[Y_u_knee] = valve_command(p, U[1]);
    y[Y_ddq_hip] = m.qdd[0];
    y[Y_ddq_knee] = m.qdd[1];
    y[Y_F_hip] = m.F[0];
    y[Y_F_knee] = m.F[1];
    y[Y_U_hip] = U[0];
    y[Y_U_knee] = U[1];
    y[Y_Uff_hip] = Uff[0];
    y[Y_Uff_knee] = Uff[1];
    y[Y_Vlin_hip] = V[0];
    y[Y_Vlin_knee] = V[1];
    y[Y_Fq_hip] = m.Fq[0];
    y[Y_Fq_knee] = m.Fq[1];
    y[Y_Gq_11] = m.Gq[0];
    y[Y_Gq_12] = m.Gq[1];
    y[Y_Gq_21] = m.Gq[2];
    y[Y_Gq_22] = m.Gq[3];
    y[Y_branch_hip] = sgn[0];
    y[Y_branch_knee] = sgn[1];
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    (void)u;
    memcpy(y, c->st.y, sizeof c->st.y);
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    rc = hl_sampler_limit(&c->st.clk, t, h, c->p[P_Ts], c->err, sizeof c->err);
    if (rc) return rc;
    while (hl_sampler_due(&c->st.clk, t, h, c->p[P_Ts])) {
        sample(c, u);
        for (int i = 0; i < NY; ++i) {
            if (!isfinite(c->st.y[i])) {
                snprintf(c->err, sizeof c->err,
                         "output %s is not finite at t = %.9g s (model singular at q_hip = %g rad, "
                         "q_knee = %g rad)", OUTPUT_INFO[i].name, t, u[U_q_hip], u[U_q_knee]);
                return HL_ERR_SOLVER;
            }
        }
    }
    memcpy(y, c->st.y, sizeof c->st.y);
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_sampler_check_bytes(HL_SAVED(buf, clk), err, errlen);
}
