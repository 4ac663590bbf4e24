/*
 * leg_mechanics.c -- the planar 2-DOF HyQ leg of paper 001 (eq. 9) on a fixed hip, or
 *                   (support_rig) on paper 000's rig: hip on a vertical slider, foot-ground contact.
 *
 * States (4): q1 = q_hip, q2 = q_knee, w1 = dq_hip, w2 = dq_knee.
 *   frame: x forward, y up, hip at the origin; q1 from the downward vertical
 *   (positive swings the foot to +x), q2 of the tibia relative to the femur.
 *   links: lengths l1, l2; COM at d1 = c_femur l1, d2 = c_tibia l2 on the
 *   link axis; masses m1, m2; inertias I1, I2 about the COM.
 *   B(q) = [ I1 + m1 d1^2 + I2 + m2 (l1^2 + d2^2 + 2 l1 d2 cos q2),  I2 + m2 (d2^2 + l1 d2 cos q2) ;
 *            I2 + m2 (d2^2 + l1 d2 cos q2),                          I2 + m2 d2^2 ]
 *   C(q, qd) qd = [ -h (2 w1 w2 + w2^2) ; h w1^2 ],  h = m2 l1 d2 sin q2
 *   G(q) = [ g (m1 d1 + m2 l1) sin q1 + g m2 d2 sin(q1 + q2) ; g m2 d2 sin(q1 + q2) ]
 *   B qdd + C qd + G = tau,  tau_i = F_i r_i(q_i) - damp_i w_i + tau_lim_i
 *   cylinder i: phi = q_i + theta0_i, L = sqrt(a^2 + b^2 - 2 a b cos phi),
 *               r = dL/dq = a b sin phi / L,  x = L - L_retracted, v = r w
 *   joint limits: tau_lim = max(0, k (q_min - q) - d w) below q_min,
 *                 min(0, k (q_max - q) - d w) above q_max (pushes only).
 *
 * support_rig = true (paper 000's rig): 3 more states yb = y_body, vb = v_body
 * (the hip axis rides on a vertical slider at x = 0 carrying the body mass mb)
 * and z = stretch of the tangential contact spring.  World frame: x forward,
 * y up, origin at the hip axis when yb = 0.  Generalised coordinates
 * (yb, q1, q2); with M = mb + m1 + m2 and the COMs
 *   c1 = (d1 s1, yb - d1 c1),  c2 = (l1 s1 + d2 s12, yb - l1 c1 - d2 c12)
 * the kinetic energy T = 1/2 M vb^2 + vb (B01 w1 + B02 w2) + 1/2 w^T B w
 * gives the full mass matrix
 *   [ M    B01  B02 ]   B01 = (m1 d1 + m2 l1) s1 + m2 d2 s12   (= G1 / g)
 *   [ B01  B11  B12 ]   B02 = m2 d2 s12                        (= G2 / g)
 *   [ B02  B12  B22 ]   B11, B12, B22 as above (the fixed-hip B)
 * B0j = d(sum m_i y_ci)/dq_j is a gradient, so the body velocity adds no
 * Coriolis term to the joint rows; the body row gets the centripetal term
 *   c0 = (m1 d1 + m2 l1) c1 w1^2 + m2 d2 c12 (w1 + w2)^2.
 * Gravity: G0 = M g, G1, G2 unchanged.  Generalised forces of the foot force
 * (Ft along +x, Fn along +y) through the foot Jacobian
 *   foot = (l1 s1 + l2 s12, yb - l1 c1 - l2 c12)
 *   Q0 = Fn,  Q1 = (l1 s1 + l2 s12) Fn + (l1 c1 + l2 c12) Ft,  Q2 = l2 s12 Fn + l2 c12 Ft
 * and on the body F_body - c_slider vb + F_stop (slider end stops as the joint
 * limits).  Contact: d = y_ground - y_foot, d' = -vy_foot;
 *   linear:         Fn = max(0, k d + c d')                        (d > 0, else 0)
 *   Hunt-Crossley:  Fn = max(0, k dref (d/dref)^n (1 + 1.5 alpha d'))
 *   tangential:     spring k_t (stretch z) parallel to a damper c_t, in series
 *                   with a Coulomb slider of limit mu Fn:
 *                   Fc = clip(k_t z + c_t vx_foot, -mu Fn, mu Fn), Ft = -Fc,
 *                   z' = (Fc - k_t z) / c_t   (= vx_foot while sticking)
 *   so lift-off and touch-down follow from the law, and z relaxes to 0 in the air.
 * [M B01 B02; B01 B; B02 B] a = [Q0 - M g - c0; tau1 - Cq1 - G1 + Q1; tau2 - Cq2 - G2 + Q2]
 * is solved by Cholesky (the matrix is positive definite).
 */
#include "LegMechanics_vars.h"
#include "hl_integrator.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

enum { S_Q1, S_Q2, S_W1, S_W2, NS_FIXED,
       /* support rig only */
       S_YB = NS_FIXED, S_VB, S_ZT, NS };
/* quadratures after the nx physical states (outside the error norm): the work of the
 * inputs, its absolute value (the energy throughput, the scale of the balance), the
 * energy dissipated */
enum { Q_W_IN, Q_W_ABS, Q_W_DISS, NQ };

static const double HL_PI = 3.14159265358979323846;

typedef struct {
    double a, b, theta0, L_ret, stroke, q_min, q_max, damp;
    const char *name;  /* "hip" / "knee" */
    double s_th0, c_th0;   /* sin, cos theta0 (calculated) */
} joint;

struct hl_core {
    double p[NP];
    joint j[2];
    double F[2];              /* inputs held over the step */
    double F_body;            /* support rig: external vertical force on the body, held over the step */
    int rig;                  /* support_rig */
    int nx;                   /* physical states: NS_FIXED or NS; the NQ quadratures follow */
    unsigned warned;          /* the energy-balance warning given: once per instance, not state */
    double r_min[2], r_max[2]; /* lever-arm range over each joint range (calculated parameters) */
    struct {
        double t;
        double x[NS + NQ];
        double E0;            /* E_total at t0: the balance's reference */
        hl_ode ode;
    } st;
    char err[HL_ERRLEN];
};

static double cyl_length(const joint *jt, double q)
{
    const double phi = q + jt->theta0;
    return sqrt(jt->a * jt->a + jt->b * jt->b - 2.0 * jt->a * jt->b * cos(phi));
}

static double cyl_lever(const joint *jt, double q)
{
    const double phi = q + jt->theta0;
    return jt->a * jt->b * sin(phi) / cyl_length(jt, q);
}

/* The trigonometry of one configuration, from sin and cos of q1 and q2 alone (the sums by
 * the addition theorems): the angles of q1 + q2 and of each mounting triangle
 * phi_i = q_i + theta0_i, the cylinder lengths L_i and lever arms r_i = a b sin(phi_i) / L_i */
typedef struct {
    double s1, c1, s2, c2, s12, c12;
    double L[2], r[2];
} config;

static void configure(const hl_core *c, const double *s, config *k)
{
    k->s1 = sin(s[S_Q1]);
    k->c1 = cos(s[S_Q1]);
    k->s2 = sin(s[S_Q2]);
    k->c2 = cos(s[S_Q2]);
    k->s12 = k->s1 * k->c2 + k->c1 * k->s2;
    k->c12 = k->c1 * k->c2 - k->s1 * k->s2;
    const double sq[2] = {k->s1, k->s2}, cq[2] = {k->c1, k->c2};
    for (int i = 0; i < 2; ++i) {
        const joint *jt = &c->j[i];
        const double sp = sq[i] * jt->c_th0 + cq[i] * jt->s_th0, cp = cq[i] * jt->c_th0 - sq[i] * jt->s_th0;
        k->L[i] = sqrt(jt->a * jt->a + jt->b * jt->b - 2.0 * jt->a * jt->b * cp);
        k->r[i] = jt->a * jt->b * sp / k->L[i];
    }
}

static double limit_torque(const hl_core *c, const joint *jt, double q, double w)
{
    const double k = c->p[P_k_limit], d = c->p[P_d_limit];
    if (q < jt->q_min) return fmax(0.0, k * (jt->q_min - q) - d * w);
    if (q > jt->q_max) return fmin(0.0, k * (jt->q_max - q) - d * w);
    return 0.0;
}

/* how far x is beyond [lo, hi] (x - lo below, x - hi above, 0 inside): a one-sided stop of
 * stiffness k stores k e^2 / 2 and pushes back with -k e (its spring part) */
static double beyond(double x, double lo, double hi)
{
    if (x < lo) return x - lo;
    if (x > hi) return x - hi;
    return 0.0;
}

/* power lost in a one-sided stop of stiffness k at position x, velocity w, force F:
 * -(F + dV/dx) w with dV/dx = k beyond(x): the damper's d w^2, or, where the one-sided law
 * cuts the force to 0 (leaving the stop fast), the spring energy dropped */
static double stop_loss(double k, double x, double lo, double hi, double w, double F)
{
    return -(F + k * beyond(x, lo, hi)) * w;
}

static double limit_energy(const hl_core *c, const joint *jt, double q)
{
    const double pen = beyond(q, jt->q_min, jt->q_max);
    return 0.5 * c->p[P_k_limit] * pen * pen;
}

/* B(q), the Coriolis/centrifugal vector C(q, qd) qd and G(q) */
static void dynamics(const hl_core *c, const double *s, const config *k, double B[3], double cq[2], double G[2])
{
    const double *p = c->p;
    const double l1 = p[P_l_femur], m1 = p[P_m_femur], m2 = p[P_m_tibia];
    const double d1 = p[P_c_femur] * l1, d2 = p[P_c_tibia] * p[P_l_tibia];
    const double I1 = p[P_I_femur], I2 = p[P_I_tibia], g = p[P_g];
    const double w1 = s[S_W1], w2 = s[S_W2];
    const double c2 = k->c2, h = m2 * l1 * d2 * k->s2;
    B[0] = I1 + m1 * d1 * d1 + I2 + m2 * (l1 * l1 + d2 * d2 + 2.0 * l1 * d2 * c2);
    B[1] = I2 + m2 * (d2 * d2 + l1 * d2 * c2);
    B[2] = I2 + m2 * d2 * d2;
    cq[0] = -h * (2.0 * w1 * w2 + w2 * w2);
    cq[1] = h * w1 * w1;
    const double s12 = k->s12;
    G[0] = g * (m1 * d1 + m2 * l1) * k->s1 + g * m2 * d2 * s12;
    G[1] = g * m2 * d2 * s12;
}

static void rhs(void *model, double t, const double *s, double *ds)
{
    (void)t;
    const hl_core *c = model;
    double B[3], cq[2], G[2], tau[2], P_in = 0.0, P_loss = 0.0;
    config k;
    configure(c, s, &k);
    dynamics(c, s, &k, B, cq, G);
    for (int i = 0; i < 2; ++i) {
        const double q = s[S_Q1 + i], w = s[S_W1 + i], tl = limit_torque(c, &c->j[i], q, w);
        tau[i] = c->F[i] * k.r[i] - c->j[i].damp * w + tl
                 - cq[i] - G[i];
        P_in += c->F[i] * k.r[i] * w;
        P_loss += c->j[i].damp * w * w + stop_loss(c->p[P_k_limit], q, c->j[i].q_min, c->j[i].q_max, w, tl);
    }
    ds[NS_FIXED + Q_W_IN] = P_in;
    ds[NS_FIXED + Q_W_ABS] = fabs(P_in);
    ds[NS_FIXED + Q_W_DISS] = P_loss;
    const double det = B[0] * B[2] - B[1] * B[1]; /* > 0: B is positive definite */
    ds[S_Q1] = s[S_W1];
    ds[S_Q2] = s[S_W2];
    ds[S_W1] = (B[2] * tau[0] - B[1] * tau[1]) / det;
    ds[S_W2] = (B[0] * tau[1] - B[1] * tau[0]) / det;
}

/* ---- support rig (paper 000): body on a vertical slider, foot-ground contact ---- */

typedef struct {
    double xf, yf, vxf, vyf;   /* foot position and velocity, world frame */
    double d, Fn, Ft, z_dot;   /* penetration, normal / tangential force on the foot, spring stretch rate */
    double Fk;                 /* the normal law's spring part dV_contact/dd (Fn less its damping) */
    double F_stop;             /* slider end-stop force on the body */
} rig_contact;

static void rig_forces(const hl_core *c, const double *s, const config *cf, rig_contact *r)
{
    const double *p = c->p;
    const double l1 = p[P_l_femur], l2 = p[P_l_tibia];
    const double w1 = s[S_W1], w12 = s[S_W1] + s[S_W2];
    const double s1 = cf->s1, c1 = cf->c1, s12 = cf->s12, c12 = cf->c12;
    r->xf = l1 * s1 + l2 * s12;
    r->yf = s[S_YB] - l1 * c1 - l2 * c12;
    r->vxf = l1 * c1 * w1 + l2 * c12 * w12;
    r->vyf = s[S_VB] + l1 * s1 * w1 + l2 * s12 * w12;
    r->d = p[P_y_ground] - r->yf;
    const double dd = -r->vyf;
    double Fn = 0.0;
    r->Fk = 0.0;
    if (r->d > 0.0) {
        if (p[P_hunt_crossley] != 0.0) {
            const double dref = p[P_d_ref_ground];
            r->Fk = p[P_k_ground] * dref * pow(r->d / dref, p[P_n_ground]);
            Fn = r->Fk * (1.0 + 1.5 * p[P_alpha_ground] * dd);
        } else {
            r->Fk = p[P_k_ground] * r->d;
            Fn = r->Fk + p[P_c_ground] * dd;
        }
        if (Fn < 0.0) Fn = 0.0;   /* never pulls */
    }
    r->Fn = Fn;
    const double kt = p[P_k_ground_t], ct = p[P_c_ground_t], lim = p[P_mu_ground] * Fn;
    double Fc = kt * s[S_ZT] + ct * r->vxf;
    if (Fc > lim) Fc = lim;
    else if (Fc < -lim) Fc = -lim;
    r->Ft = 0.0 - Fc;   /* +0.0, not -0.0, in the air */
    r->z_dot = (Fc - kt * s[S_ZT]) / ct;
    const double y = s[S_YB], v = s[S_VB], k = p[P_k_slider_stop], dmp = p[P_d_slider_stop];
    r->F_stop = 0.0;
    if (y < p[P_y_body_min]) r->F_stop = fmax(0.0, k * (p[P_y_body_min] - y) - dmp * v);
    else if (y > p[P_y_body_max]) r->F_stop = fmin(0.0, k * (p[P_y_body_max] - y) - dmp * v);
}

/* contact and slider-stop spring energy */
static double rig_spring_energy(const hl_core *c, const double *s, const rig_contact *r)
{
    const double *p = c->p;
    double E = 0.5 * p[P_k_ground_t] * s[S_ZT] * s[S_ZT];
    if (r->d > 0.0) {
        if (p[P_hunt_crossley] != 0.0) {
            const double n = p[P_n_ground], dref = p[P_d_ref_ground];
            E += p[P_k_ground] * dref * dref * pow(r->d / dref, n + 1.0) / (n + 1.0);
        } else {
            E += 0.5 * p[P_k_ground] * r->d * r->d;
        }
    }
    const double pen = beyond(s[S_YB], p[P_y_body_min], p[P_y_body_max]);
    return E + 0.5 * p[P_k_slider_stop] * pen * pen;
}

/* body-link coupling of the mass matrix (B01, B02) and the body row's centripetal term c0 */
static void rig_coupling(const hl_core *c, const double *s, const config *k, double *B01, double *B02, double *c0)
{
    const double *p = c->p;
    const double l1 = p[P_l_femur], m1 = p[P_m_femur], m2 = p[P_m_tibia];
    const double d1 = p[P_c_femur] * l1, d2 = p[P_c_tibia] * p[P_l_tibia];
    const double w1 = s[S_W1], w12 = s[S_W1] + s[S_W2];
    *B01 = (m1 * d1 + m2 * l1) * k->s1 + m2 * d2 * k->s12;
    *B02 = m2 * d2 * k->s12;
    *c0 = (m1 * d1 + m2 * l1) * k->c1 * w1 * w1 + m2 * d2 * k->c12 * w12 * w12;
}

static double rig_total_mass(const double *p)
{
    return p[P_m_body] + p[P_m_femur] + p[P_m_tibia];
}

/* power lost in the rig's elements: the slider's damping, its end stops (as the joint
 * limits), the normal contact's damping (Fn - dV_contact/dd) dd/dt, and the tangential
 * element (damper and Coulomb slider): the foot's power Fc vx_foot less the stick spring's
 * k_t z dz/dt */
static double rig_loss(const hl_core *c, const double *s, const rig_contact *r)
{
    const double *p = c->p;
    const double v = s[S_VB], Fc = -r->Ft;
    return p[P_c_slider] * v * v
           + stop_loss(p[P_k_slider_stop], s[S_YB], p[P_y_body_min], p[P_y_body_max], v, r->F_stop)
           + (r->Fn - r->Fk) * (-r->vyf) + Fc * r->vxf - p[P_k_ground_t] * s[S_ZT] * r->z_dot;
}

static void rhs_rig(void *model, double t, const double *s, double *ds)
{
    (void)t;
    const hl_core *c = model;
    const double *p = c->p;
    const double l1 = p[P_l_femur], l2 = p[P_l_tibia];
    double B[3], cq[2], G[2], B01, B02, c0;
    config k;
    configure(c, s, &k);
    dynamics(c, s, &k, B, cq, G);
    rig_coupling(c, s, &k, &B01, &B02, &c0);
    rig_contact r;
    rig_forces(c, s, &k, &r);
    const double jx1 = l1 * k.c1 + l2 * k.c12, jx2 = l2 * k.c12;
    const double jy1 = l1 * k.s1 + l2 * k.s12, jy2 = l2 * k.s12;
    const double M = rig_total_mass(p);
    double f[3];
    f[0] = r.Fn + c->F_body - p[P_c_slider] * s[S_VB] + r.F_stop - M * p[P_g] - c0;
    double P_in = c->F_body * s[S_VB], P_loss = rig_loss(c, s, &r);
    for (int i = 0; i < 2; ++i) {
        const double q = s[S_Q1 + i], w = s[S_W1 + i], tl = limit_torque(c, &c->j[i], q, w);
        f[1 + i] = c->F[i] * k.r[i] - c->j[i].damp * w + tl
                   - cq[i] - G[i];
        P_in += c->F[i] * k.r[i] * w;
        P_loss += c->j[i].damp * w * w + stop_loss(c->p[P_k_limit], q, c->j[i].q_min, c->j[i].q_max, w, tl);
    }
    ds[NS + Q_W_IN] = P_in;
    ds[NS + Q_W_ABS] = fabs(P_in);
    ds[NS + Q_W_DISS] = P_loss;
    f[1] += jy1 * r.Fn + jx1 * r.Ft;
    f[2] += jy2 * r.Fn + jx2 * r.Ft;
    /* Cholesky of [M B01 B02; B01 B0 B1; B02 B1 B2] */
    const double L00 = sqrt(M);
    const double L10 = B01 / L00, L20 = B02 / L00;
    const double L11 = sqrt(B[0] - L10 * L10);
    const double L21 = (B[1] - L20 * L10) / L11;
    const double L22 = sqrt(B[2] - L20 * L20 - L21 * L21);
    const double y0 = f[0] / L00;
    const double y1 = (f[1] - L10 * y0) / L11;
    const double y2 = (f[2] - L20 * y0 - L21 * y1) / L22;
    const double a2 = y2 / L22;
    const double a1 = (y1 - L21 * a2) / L11;
    const double a0 = (y0 - L10 * a1 - L20 * a2) / L00;
    ds[S_Q1] = s[S_W1];
    ds[S_Q2] = s[S_W2];
    ds[S_W1] = a1;
    ds[S_W2] = a2;
    ds[S_YB] = s[S_VB];
    ds[S_VB] = a0;
    ds[S_ZT] = r.z_dot;
}

static void lever_range(const joint *jt, double *rmin, double *rmax)
{
    enum { N = 2000 };
    *rmin = HUGE_VAL;
    *rmax = -HUGE_VAL;
    for (int k = 0; k <= N; ++k) {
        const double r = cyl_lever(jt, jt->q_min + (jt->q_max - jt->q_min) * k / N);
        if (r < *rmin) *rmin = r;
        if (r > *rmax) *rmax = r;
    }
}

/* The cylinder forces that give q'' = 0 at state s (README, "Holding forces"): tau_i = F_i r_i
 * from the joint rows with q'' = 0; with the rig, the body row gives y_b'' at q'' = 0 and the
 * ground forces at the foot enter through J^T.  F_body: the held input (at t0 the one of
 * hl_outputs). */
static void hold_forces(const hl_core *c, const double *s, const config *k, const double cq[2],
                        const double G[2], double *y)
{
    double tau[2];
    for (int i = 0; i < 2; ++i) {
        const double q = s[S_Q1 + i], w = s[S_W1 + i];
        tau[i] = cq[i] + G[i] + c->j[i].damp * w - limit_torque(c, &c->j[i], q, w);
    }
    if (c->rig) {
        const double *p = c->p;
        const double l1 = p[P_l_femur], l2 = p[P_l_tibia];
        double B01, B02, c0;
        rig_coupling(c, s, k, &B01, &B02, &c0);
        rig_contact r;
        rig_forces(c, s, k, &r);
        const double M = rig_total_mass(p);
        const double a0 = (r.Fn + c->F_body - p[P_c_slider] * s[S_VB] + r.F_stop - M * p[P_g] - c0) / M;
        tau[0] += B01 * a0 - (l1 * k->s1 + l2 * k->s12) * r.Fn - (l1 * k->c1 + l2 * k->c12) * r.Ft;
        tau[1] += B02 * a0 - l2 * k->s12 * r.Fn - l2 * k->c12 * r.Ft;
    }
    y[Y_F_hold_hip] = tau[0] / k->r[0];
    y[Y_F_hold_knee] = tau[1] / k->r[1];
}

static void outputs(const hl_core *c, double *y)
{
    const double *s = c->st.x, *p = c->p;
    double B[3], cq[2], G[2];
    config k;
    configure(c, s, &k);
    dynamics(c, s, &k, B, cq, G);
    const double q1 = s[S_Q1], q2 = s[S_Q2], w1 = s[S_W1], w2 = s[S_W2];
    const double l1 = p[P_l_femur], l2 = p[P_l_tibia];
    const double d1 = p[P_c_femur] * l1, d2 = p[P_c_tibia] * l2;
    y[Y_q_hip] = q1;
    y[Y_q_knee] = q2;
    y[Y_dq_hip] = w1;
    y[Y_dq_knee] = w2;
    const double r1 = k.r[0], r2 = k.r[1];
    y[Y_x_hip] = k.L[0] - c->j[0].L_ret;
    y[Y_x_knee] = k.L[1] - c->j[1].L_ret;
    y[Y_v_hip] = r1 * w1;
    y[Y_v_knee] = r2 * w2;
    y[Y_lever_hip] = r1;
    y[Y_lever_knee] = r2;
    y[Y_foot_x] = l1 * k.s1 + l2 * k.s12;
    y[Y_foot_y] = -l1 * k.c1 - l2 * k.c12;
    y[Y_tau_gravity_hip] = G[0];
    y[Y_tau_gravity_knee] = G[1];
    hold_forces(c, s, &k, cq, G, y);
    const double T = 0.5 * (B[0] * w1 * w1 + 2.0 * B[1] * w1 * w2 + B[2] * w2 * w2);
    const double V = -p[P_g] * (p[P_m_femur] * d1 * k.c1 + p[P_m_tibia] * (l1 * k.c1 + d2 * k.c12));
    y[Y_E_total] = T + V + limit_energy(c, &c->j[0], q1) + limit_energy(c, &c->j[1], q2);
    y[Y_solver_steps] = c->st.ode.n_steps;
    if (c->rig) {
        double B01, B02, c0;
        rig_coupling(c, s, &k, &B01, &B02, &c0);
        rig_contact r;
        rig_forces(c, s, &k, &r);
        const double vb = s[S_VB], M = rig_total_mass(p);
        y[Y_E_total] += 0.5 * M * vb * vb + vb * (B01 * w1 + B02 * w2) + M * p[P_g] * s[S_YB]
                        + rig_spring_energy(c, s, &r);
        y[Y_y_body] = s[S_YB];
        y[Y_v_body] = vb;
        y[Y_F_ground] = r.Fn;
        y[Y_F_ground_t] = r.Ft;
        y[Y_contact] = r.Fn > 0.0 ? 1.0 : 0.0;
        y[Y_penetration] = r.d;
        y[Y_foot_x_world] = r.xf;
        y[Y_foot_y_world] = r.yf;
    } else {
        y[Y_y_body] = y[Y_v_body] = y[Y_F_ground] = y[Y_F_ground_t] = y[Y_contact] = y[Y_penetration] = 0.0;
        y[Y_foot_x_world] = y[Y_foot_x];
        y[Y_foot_y_world] = y[Y_foot_y];
    }
    y[Y_lever_hip_min] = c->r_min[0];
    y[Y_lever_hip_max] = c->r_max[0];
    y[Y_lever_knee_min] = c->r_min[1];
    y[Y_lever_knee_max] = c->r_max[1];
    const double *wq = s + c->nx;
    y[Y_W_in] = wq[Q_W_IN];
    y[Y_W_diss] = wq[Q_W_DISS];
    y[Y_E_balance] = y[Y_E_total] - c->st.E0 - wq[Q_W_IN] + wq[Q_W_DISS];
}

/* plausibility: the energy balance closes to energy_tol of the energy throughput (plus
 * energy_atol); else a warning, once, naming the residual and the bound */
static int check_energy(hl_core *c, double t, const double *y)
{
    const double *wq = c->st.x + c->nx, *p = c->p;
    const double bound = p[P_energy_tol] * (wq[Q_W_ABS] + wq[Q_W_DISS]) + p[P_energy_atol];
    if (!(fabs(y[Y_E_balance]) > bound)) return HL_OK;
    return hl_warn_once(&c->warned, 1u, c->err, sizeof c->err,
                        "energy balance does not close at t = %.6g s: E_balance = E_total - E_total(t0) - W_in "
                        "+ W_diss = %.4g J, beyond energy_tol (|W_in| + W_diss) + energy_atol = %.4g J "
                        "(energy_tol = %g, throughput %.4g J): the integration is not accurate enough for "
                        "this motion (solver_rtol = %g)", t, y[Y_E_balance], bound, p[P_energy_tol],
                        wq[Q_W_ABS] + wq[Q_W_DISS], p[P_solver_rtol]) ? HL_WARN : HL_OK;
}

HL_STANDARD_API

/* geometry of one joint: range ordered, triangle closes with a non-zero lever
 * arm over the whole range, range inside the stroke, start angle inside */
static int check_joint(const double *p, const joint *jt, int i_min, int i_max, int i_theta0,
                       int i_Lret, int i_stroke, int i_start, char *err, size_t errlen)
{
    const char *n = jt->name;
    if (!(jt->q_min < jt->q_max)) {
        snprintf(err, errlen, "parameter %s = %g rad must be below %s = %g rad (valid range (-3.1416, %g))",
                 PARAM_INFO[i_min].name, jt->q_min, PARAM_INFO[i_max].name, jt->q_max, jt->q_max);
        return HL_ERR_PARAM;
    }
    const double phi_lo = jt->q_min + jt->theta0, phi_hi = jt->q_max + jt->theta0;
    if (!(phi_lo > 0.0 && phi_hi < HL_PI)) {
        snprintf(err, errlen,
                 "parameter %s = %g rad: the %s mounting triangle cannot close with a non-zero lever "
                 "arm, %s + %s = %g rad and %s + %s = %g rad must lie in (0, pi); valid range (%g, %g) rad",
                 PARAM_INFO[i_theta0].name, jt->theta0, n, PARAM_INFO[i_min].name, PARAM_INFO[i_theta0].name,
                 phi_lo, PARAM_INFO[i_max].name, PARAM_INFO[i_theta0].name, phi_hi, -jt->q_min, HL_PI - jt->q_max);
        return HL_ERR_PARAM;
    }
    const double L_lo = cyl_length(jt, jt->q_min), L_hi = cyl_length(jt, jt->q_max);
    if (L_hi - L_lo > jt->stroke) {
        snprintf(err, errlen,
                 "parameter %s = %g m is shorter than the %s joint range needs: L(%s) - L(%s) = %g m "
                 "(valid range [%g, 10] m with this geometry)",
                 PARAM_INFO[i_stroke].name, jt->stroke, n, PARAM_INFO[i_max].name, PARAM_INFO[i_min].name,
                 L_hi - L_lo, L_hi - L_lo);
        return HL_ERR_PARAM;
    }
    if (jt->L_ret > L_lo || L_hi > jt->L_ret + jt->stroke) {
        snprintf(err, errlen,
                 "parameter %s = %g m puts the %s joint range outside the stroke: the cylinder spans "
                 "[%g, %g] m over [%s, %s] (valid range [%g, %g] m)",
                 PARAM_INFO[i_Lret].name, jt->L_ret, n, L_lo, L_hi, PARAM_INFO[i_min].name,
                 PARAM_INFO[i_max].name, L_hi - jt->stroke, L_lo);
        return HL_ERR_PARAM;
    }
    const double q0 = p[i_start];
    if (q0 < jt->q_min || q0 > jt->q_max) {
        snprintf(err, errlen, "parameter %s = %g rad is outside the joint range [%s, %s] = [%g, %g] rad",
                 PARAM_INFO[i_start].name, q0, PARAM_INFO[i_min].name, PARAM_INFO[i_max].name,
                 jt->q_min, jt->q_max);
        return HL_ERR_PARAM;
    }
    return HL_OK;
}

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    const double *p = params;
    joint j[2] = {
        {p[P_a_hip], p[P_b_hip], p[P_theta0_hip], p[P_L_retracted_hip], p[P_stroke_hip],
         p[P_q_hip_min], p[P_q_hip_max], p[P_damp_hip], "hip", sin(p[P_theta0_hip]), cos(p[P_theta0_hip])},
        {p[P_a_knee], p[P_b_knee], p[P_theta0_knee], p[P_L_retracted_knee], p[P_stroke_knee],
         p[P_q_knee_min], p[P_q_knee_max], p[P_damp_knee], "knee", sin(p[P_theta0_knee]), cos(p[P_theta0_knee])},
    };
    if (check_joint(p, &j[0], P_q_hip_min, P_q_hip_max, P_theta0_hip, P_L_retracted_hip, P_stroke_hip,
                    P_q_hip_start, err, errlen))
        return NULL;
    if (check_joint(p, &j[1], P_q_knee_min, P_q_knee_max, P_theta0_knee, P_L_retracted_knee, P_stroke_knee,
                    P_q_knee_start, err, errlen))
        return NULL;
    const int rig = p[P_support_rig] != 0.0;
    if (rig) {
        if (p[P_y_body_min] > p[P_y_body_max]) {
            snprintf(err, errlen, "parameter y_body_min = %g m must not be above y_body_max = %g m (valid range [-10, %g] m)",
                     p[P_y_body_min], p[P_y_body_max], p[P_y_body_max]);
            return NULL;
        }
        if (p[P_y_body_start] < p[P_y_body_min] || p[P_y_body_start] > p[P_y_body_max]) {
            snprintf(err, errlen, "parameter y_body_start = %g m is outside the slider travel [y_body_min, y_body_max] = [%g, %g] m",
                     p[P_y_body_start], p[P_y_body_min], p[P_y_body_max]);
            return NULL;
        }
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    memcpy(c->j, j, sizeof c->j);
    c->rig = rig;
    for (int i = 0; i < 2; ++i) lever_range(&c->j[i], &c->r_min[i], &c->r_max[i]); /* once: 2001 samples */
    c->nx = rig ? NS : NS_FIXED;
    hl_ode_init(&c->st.ode, c->nx + NQ, p[P_solver_rtol], p[P_solver_h_max]);
    c->st.ode.n_err = c->nx;   /* the work integrals ride along, outside the error norm */
    c->st.ode.atol[S_Q1] = c->st.ode.atol[S_Q2] = 1e-9;
    c->st.ode.atol[S_W1] = c->st.ode.atol[S_W2] = 1e-8;
    if (rig) {
        c->st.ode.atol[S_YB] = 1e-9;   /* m */
        c->st.ode.atol[S_VB] = 1e-8;   /* m/s */
        c->st.ode.atol[S_ZT] = 1e-9;   /* m */
        c->st.x[S_YB] = p[P_y_body_start];
        c->st.x[S_VB] = p[P_v_body_start];
    }
    c->st.x[S_Q1] = p[P_q_hip_start];
    c->st.x[S_Q2] = p[P_q_knee_start];
    c->st.x[S_W1] = p[P_dq_hip_start];
    c->st.x[S_W2] = p[P_dq_knee_start];
    double y[NY];
    outputs(c, y);
    c->st.E0 = y[Y_E_total];
    return c;
}


/* outputs from the state; F_body (support rig) enters the holding forces F_hold_*: at t0 the
 * input given here, after a step the one held over it (no direct feedthrough in step mode) */
int hl_outputs(hl_core *c, const double *u, double *y)
{
    if (isfinite(u[U_F_body])) c->F_body = u[U_F_body];
    outputs(c, y);
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    c->F[0] = u[U_F_hip];
    c->F[1] = u[U_F_knee];
    c->F_body = u[U_F_body];
    rc = hl_ode_advance_err(&c->st.ode, c->rig ? rhs_rig : rhs, c, t, h, c->st.x, c->err, sizeof c->err);
    if (rc == HL_ERR_LIMIT) return rc;   /* refused at a bound: the message is the integrator's */
    if (rc && c->rig) {
        snprintf(c->err, sizeof c->err,
                 "solver diverged at t = %.9g s: q_hip = %g rad, q_knee = %g rad, y_body = %g m, v_body = %g m/s "
                 "(non-finite state or step size below 1e-12 s)",
                 t + h, c->st.x[S_Q1], c->st.x[S_Q2], c->st.x[S_YB], c->st.x[S_VB]);
        return HL_ERR_SOLVER;
    }
    if (rc) {
        snprintf(c->err, sizeof c->err,
                 "solver diverged at t = %.9g s: q_hip = %g rad, q_knee = %g rad, dq_hip = %g rad/s, "
                 "dq_knee = %g rad/s (non-finite state or step size below 1e-12 s)",
                 t + h, c->st.x[S_Q1], c->st.x[S_Q2], c->st.x[S_W1], c->st.x[S_W2]);
        return HL_ERR_SOLVER;
    }
    c->st.t = t + h;
    outputs(c, y);
    c->err[0] = '\0';
    return check_energy(c, t + h, y);
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    int rc = hl_ode_check_saved(&c->st.ode, HL_SAVED(buf, ode), HL_SAVED(buf, x), err, errlen);
    if (!rc) rc = hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
    return rc;
}
