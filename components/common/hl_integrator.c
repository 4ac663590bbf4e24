/* hl_integrator.c -- see hl_integrator.h */
#include "hl_integrator.h"
#include "hl_core.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

void hl_ode_init(hl_ode *o, int n, double rtol, double h_max)
{
    memset(o, 0, sizeof *o);
    o->n = n;
    o->n_err = n;
    o->rtol = rtol;
    for (int i = 0; i < HL_ODE_MAX; ++i) o->atol[i] = 1e-9;
    o->h_max = h_max;
    o->h_min = 1e-12;
    o->h = h_max * 0.1;
}

static int all_finite(const double *x, int n)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(x[i])) return 0;
    return 1;
}

static int advance_rk4(hl_ode *o, hl_rhs f, void *m, double t, double dt, double *x)
{
    const int n = o->n;
    double k1[HL_ODE_MAX], k2[HL_ODE_MAX], k3[HL_ODE_MAX], k4[HL_ODE_MAX], xs[HL_ODE_MAX];
    int steps = (int)ceil(dt / o->h_fixed - 1e-9);   /* <= HL_ODE_MAX_SUBSTEPS: hl_ode_advance_err */
    if (steps < 1) steps = 1;
    const double h = dt / steps;
    for (int s = 0; s < steps; ++s) {
        const double ts = t + s * h;
        f(m, ts, x, k1);
        for (int i = 0; i < n; ++i) xs[i] = x[i] + 0.5 * h * k1[i];
        f(m, ts + 0.5 * h, xs, k2);
        for (int i = 0; i < n; ++i) xs[i] = x[i] + 0.5 * h * k2[i];
        f(m, ts + 0.5 * h, xs, k3);
        for (int i = 0; i < n; ++i) xs[i] = x[i] + h * k3[i];
        f(m, ts + h, xs, k4);
        for (int i = 0; i < n; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        o->n_evals += 4;
        o->n_steps += 1;
        if (!all_finite(x, n)) return HL_ERR_SOLVER;
    }
    return HL_OK;
}

/* The sub-step after an accepted one of size hs with error norm err:
 * hs min(5, 0.9 err^(-1/3)), at most h_max.  Where that reaches h_max anyway
 * (err <= (0.9 hs / h_max)^3 and 5 hs >= h_max: a core whose step h_max
 * bounds, e.g. a valve or the HDU at rest) the pow() is skipped: it was a
 * large part of such a sub-step's cost. */
static double next_step(const hl_ode *o, double hs, double err)
{
    if (5.0 * hs >= o->h_max) {
        const double r = 0.9 * hs / o->h_max;
        if (err <= r * r * r) return o->h_max;
    }
    double fac = err > 1e-10 ? 0.9 * pow(err, -1.0 / 3.0) : 5.0;
    if (fac > 5.0) fac = 5.0;
    return hs * fac;
}

/* The sub-step after a rejected one of size hs: hs clamp(0.9 err^(-1/3), 0.2, 0.9), or hs / 4
 * when the attempt was not finite */
static double after_rejection(hl_ode *o, double hs, double err, int finite)
{
    o->n_rejected += 1;
    double fac = finite ? 0.9 * pow(err, -1.0 / 3.0) : 0.25;
    if (fac < 0.2) fac = 0.2;
    if (fac > 0.9) fac = 0.9;
    return hs * fac;
}

/* ---- ROS34PW2 (Rang & Angermann 2005, BIT 45), in the classical form
 *   (I - h g J) k_i = h f(x + sum_j a_ij k_j) + h J sum_j g_ij k_j,
 *   x_new = x + sum_i b_i k_i, error = sum_i (b_i - bh_i) k_i.
 * a41 = a42 = 0, a43 = 1; b_i = a4i + g4i + (i == 4) g (stiffly accurate). */
#define RW_G 4.3586652150845900e-01
static const double RW_A[4][3] = {{0, 0, 0},
                                  {8.7173304301691801e-01, 0, 0},
                                  {8.4457060015369423e-01, -1.1299064236484185e-01, 0},
                                  {0, 0, 1.0}};
static const double RW_GAM[4][3] = {{0, 0, 0},
                                    {-8.7173304301691801e-01, 0, 0},
                                    {-9.0338057013044082e-01, 5.4180672388095326e-02, 0},
                                    {2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01}};
static const double RW_B[4] = {2.4212380706095346e-01, -1.2232505839045147e+00,
                               1.5452602553351020e+00, 4.3586652150845900e-01};
static const double RW_BH[4] = {3.7810903145819369e-01, -9.6042292212423178e-02,
                                5.0000000000000000e-01, 2.1793326075422950e-01};

/* J[i][j] = d f_i / d x_j by forward differences, step sqrt(eps) max(|x_j|, atol_j / rtol) */
static void fd_jacobian(hl_ode *o, hl_rhs f, void *m, double t, const double *x, const double *f0,
                        double J[HL_ODE_MAX][HL_ODE_MAX])
{
    const int n = o->n;
    double xp[HL_ODE_MAX], fp[HL_ODE_MAX];
    memcpy(xp, x, (size_t)n * sizeof(double));
    for (int j = 0; j < n; ++j) {
        const double d = 1.4901161193847656e-08 * fmax(fabs(x[j]), o->atol[j] / o->rtol);
        xp[j] = x[j] + d;
        f(m, t, xp, fp);
        const double inv = 1.0 / (xp[j] - x[j]);
        for (int i = 0; i < n; ++i) J[i][j] = (fp[i] - f0[i]) * inv;
        xp[j] = x[j];
    }
    o->n_evals += n;
}

/* LU with partial pivoting of W = I - hg J in place; 0 when singular */
static int lu_factor(int n, double hg, double J[HL_ODE_MAX][HL_ODE_MAX], double W[HL_ODE_MAX][HL_ODE_MAX],
                     int *piv)
{
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) W[i][j] = (i == j) - hg * J[i][j];
    for (int k = 0; k < n; ++k) {
        int p = k;
        for (int i = k + 1; i < n; ++i)
            if (fabs(W[i][k]) > fabs(W[p][k])) p = i;
        if (!(W[p][k] != 0.0) || !isfinite(W[p][k])) return 0;
        piv[k] = p;
        if (p != k)
            for (int j = 0; j < n; ++j) { double s = W[k][j]; W[k][j] = W[p][j]; W[p][j] = s; }
        for (int i = k + 1; i < n; ++i) {
            const double l = W[i][k] / W[k][k];
            W[i][k] = l;
            for (int j = k + 1; j < n; ++j) W[i][j] -= l * W[k][j];
        }
    }
    return 1;
}

static void lu_solve(int n, double W[HL_ODE_MAX][HL_ODE_MAX], const int *piv, double *b)
{
    /* the row interchanges were applied to whole rows (multipliers too): all of them first */
    for (int k = 0; k < n; ++k)
        if (piv[k] != k) { double s = b[k]; b[k] = b[piv[k]]; b[piv[k]] = s; }
    for (int k = 0; k < n; ++k)
        for (int i = k + 1; i < n; ++i) b[i] -= W[i][k] * b[k];
    for (int i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (int j = i + 1; j < n; ++j) s -= W[i][j] * b[j];
        b[i] = s / W[i][i];
    }
}

typedef struct {
    double J[HL_ODE_MAX][HL_ODE_MAX], W[HL_ODE_MAX][HL_ODE_MAX];
    int piv[HL_ODE_MAX];
    double h_lu;             /* the sub-step W was factorised for, 0: none */
} rosw_work;

/* One ROS34PW2 step of hs from x (f0 = f(x)): xn and the error norm (inf when non-finite
 * or W singular) */
static double rosw_step(hl_ode *o, hl_rhs f, void *m, double t, double hs, const double *x,
                        const double *f0, rosw_work *w, double *xn)
{
    const int n = o->n;
    double k[4][HL_ODE_MAX], xs[HL_ODE_MAX], fs[HL_ODE_MAX], gk[HL_ODE_MAX];
    if (w->h_lu != hs) {
        w->h_lu = lu_factor(n, hs * RW_G, w->J, w->W, w->piv) ? hs : 0.0;
        if (w->h_lu == 0.0) return INFINITY;
    }
    for (int s = 0; s < 4; ++s) {
        const double *fx = f0;
        double c = 0.0;
        for (int j = 0; j < s; ++j) c += RW_A[s][j];
        if (s) {
            for (int i = 0; i < n; ++i) {
                double a = x[i];
                for (int j = 0; j < s; ++j) a += RW_A[s][j] * k[j][i];
                xs[i] = a;
            }
            f(m, t + c * hs, xs, fs);
            fx = fs;
        }
        for (int i = 0; i < n; ++i) {
            double g = 0.0;
            for (int j = 0; j < s; ++j) g += RW_GAM[s][j] * k[j][i];
            gk[i] = g;
        }
        for (int i = 0; i < n; ++i) {
            double jg = 0.0;
            if (s)
                for (int j = 0; j < n; ++j) jg += w->J[i][j] * gk[j];
            k[s][i] = hs * (fx[i] + jg);
        }
        lu_solve(n, w->W, w->piv, k[s]);
    }
    o->n_evals += 3;
    double err = 0.0;
    for (int i = 0; i < n; ++i) {
        double a = x[i], e = 0.0;
        for (int s = 0; s < 4; ++s) { a += RW_B[s] * k[s][i]; e += (RW_B[s] - RW_BH[s]) * k[s][i]; }
        xn[i] = a;
        if (!isfinite(a)) return INFINITY;
        if (i >= o->n_err) continue;
        const double r = e / (o->atol[i] + o->rtol * fmax(fabs(x[i]), fabs(a)));
        if (!isfinite(r)) return INFINITY;
        err += r * r;
    }
    return sqrt(err / o->n_err);
}

/* The step-size loop both adaptive schemes share: sub-steps from t to t + dt with the
 * proposal o->h carried over; trial() tries one of hs from x (xn and the error norm; *finite
 * 0 when a state or the estimate is not finite), accepted() is told of the start and of each
 * accepted sub-step (x already updated; more: whether another sub-step follows). */
typedef double (*hl_trial)(hl_ode *o, void *w, double t, double hs, const double *x, double *xn,
                           int *finite);
typedef void (*hl_accepted)(hl_ode *o, void *w, double t, const double *x, int more);

/* why a drive stopped at a bound: *lim 1 (sub-step cap), 2 (sub-step below the resolution of t) */
static int drive(hl_ode *o, void *w, hl_trial trial, hl_accepted accepted, double t, double dt, double *x,
                 int *lim)
{
    double xn[HL_ODE_MAX];
    const double t_end = t + dt;
    double h = o->h, trials = 0.0;
    if (!(h > 0.0) || h > o->h_max) h = o->h_max;
    accepted(o, w, t, x, 1);   /* inputs may have changed since the last call: no FSAL across calls */
    while (t < t_end) {
        const double remaining = t_end - t;
        int last = 0;
        double hs = h;
        if (hs >= remaining * (1.0 - 1e-12)) { hs = remaining; last = 1; }
        if (++trials > HL_ODE_MAX_SUBSTEPS) { *lim = 1; o->h = h; return HL_ERR_LIMIT; }
        if (!last && !(t + hs > t)) { *lim = 2; o->h = h; return HL_ERR_LIMIT; }
        int finite = 1;
        const double err = trial(o, w, t, hs, x, xn, &finite);
        if (finite && err <= 1.0) {
            t = last ? t_end : t + hs;
            memcpy(x, xn, (size_t)o->n * sizeof(double));
            o->n_steps += 1;
            /* a truncated final step says nothing about the step the
             * dynamics allow: keep the previous proposal then */
            if (!last || hs >= h) h = next_step(o, hs, err);
            if (h > o->h_max) h = o->h_max;
            accepted(o, w, t, x, t < t_end);
        } else {
            h = after_rejection(o, hs, err, finite);
            if (h < o->h_min) return HL_ERR_SOLVER;
        }
    }
    o->h = h;
    return all_finite(x, o->n) ? HL_OK : HL_ERR_SOLVER;
}

typedef struct {
    hl_rhs f;
    void *m;
    double f0[HL_ODE_MAX];   /* f at the current point */
    int jacobian;            /* J taken (once per communication step, at its start) */
    rosw_work rw;
} rosw_ctx;

static double rosw_trial(hl_ode *o, void *w, double t, double hs, const double *x, double *xn, int *finite)
{
    rosw_ctx *r = w;
    const double err = rosw_step(o, r->f, r->m, t, hs, x, r->f0, &r->rw, xn);
    *finite = isfinite(err);
    return err;
}

static void rosw_accepted(hl_ode *o, void *w, double t, const double *x, int more)
{
    rosw_ctx *r = w;
    if (!more) return;
    r->f(r->m, t, x, r->f0);
    o->n_evals += 1;
    if (!r->jacobian) {   /* a W-method: J once per communication step */
        fd_jacobian(o, r->f, r->m, t, x, r->f0, r->rw.J);
        r->rw.h_lu = 0.0;
        r->jacobian = 1;
    }
}

typedef struct {
    hl_rhs f;
    void *m;
    double k1[HL_ODE_MAX], k4[HL_ODE_MAX];   /* f at the current point; at the trial's end */
    int first;
} bs23_ctx;

/* one Bogacki-Shampine 3(2) trial of hs from x (k1 = f(x)): xn and the RMS error norm over
 * the first n_err states */
static double bs23_trial(hl_ode *o, void *w, double t, double hs, const double *x, double *xn, int *finite)
{
    bs23_ctx *b = w;
    const int n = o->n;
    const double *k1 = b->k1;
    double k2[HL_ODE_MAX], k3[HL_ODE_MAX];
    for (int i = 0; i < n; ++i) xn[i] = x[i] + 0.5 * hs * k1[i];
    b->f(b->m, t + 0.5 * hs, xn, k2);
    for (int i = 0; i < n; ++i) xn[i] = x[i] + 0.75 * hs * k2[i];
    b->f(b->m, t + 0.75 * hs, xn, k3);
    for (int i = 0; i < n; ++i)
        xn[i] = x[i] + hs * (2.0 / 9.0 * k1[i] + 1.0 / 3.0 * k2[i] + 4.0 / 9.0 * k3[i]);
    b->f(b->m, t + hs, xn, b->k4);
    o->n_evals += 3;
    double err = 0.0;
    for (int i = 0; i < n; ++i) {
        if (!isfinite(xn[i])) *finite = 0;
        if (i >= o->n_err) continue;   /* a quadrature: integrated, not controlled */
        const double e = hs * (-5.0 / 72.0 * k1[i] + 1.0 / 12.0 * k2[i] + 1.0 / 9.0 * k3[i] - 1.0 / 8.0 * b->k4[i]);
        const double sc = o->atol[i] + o->rtol * fmax(fabs(x[i]), fabs(xn[i]));
        const double r = e / sc;
        if (!isfinite(r)) *finite = 0;
        err += r * r;
    }
    return sqrt(err / o->n_err);
}

static void bs23_accepted(hl_ode *o, void *w, double t, const double *x, int more)
{
    bs23_ctx *b = w;
    (void)more;
    if (b->first) {          /* the start of the communication step: k1 afresh */
        b->f(b->m, t, x, b->k1);
        o->n_evals += 1;
        b->first = 0;
    } else {
        memcpy(b->k1, b->k4, (size_t)o->n * sizeof(double));   /* first same as last */
    }
}

/* the interval's own bounds (HL_ODE_MAX_SUBSTEPS, the resolution of t): 0 or HL_ERR_LIMIT + err */
static int interval_ok(const hl_ode *o, double t, double dt, char *err, size_t errlen)
{
    const double h_top = o->h_fixed > 0.0 ? o->h_fixed : o->h_max;
    const char *why = NULL;
    if (!(t + dt > t)) why = "the step is below the resolution of t (t + h == t)";
    else if (!(dt / h_top <= HL_ODE_MAX_SUBSTEPS)) why = "it needs more sub-steps than HL_ODE_MAX_SUBSTEPS";
    if (!why) return HL_OK;
    if (err)
        snprintf(err, errlen, "communication step h = %.9g s at t = %.9g s refused: %s (sub-steps of at most "
                 "%.3g s, at most %.0f per step)", dt, t, why, h_top, HL_ODE_MAX_SUBSTEPS);
    return HL_ERR_LIMIT;
}

int hl_ode_advance_err(hl_ode *o, hl_rhs f, void *m, double t, double dt, double *x, char *err, size_t errlen)
{
    if (dt <= 0.0) return HL_OK;
    int rc = interval_ok(o, t, dt, err, errlen), lim = 0;
    if (rc) return rc;
    if (o->h_fixed > 0.0) return advance_rk4(o, f, m, t, dt, x);
    if (o->method == HL_ODE_ROSW) {
        rosw_ctx r = {.f = f, .m = m};
        rc = drive(o, &r, rosw_trial, rosw_accepted, t, dt, x, &lim);
    } else {
        bs23_ctx b = {.f = f, .m = m, .first = 1};
        rc = drive(o, &b, bs23_trial, bs23_accepted, t, dt, x, &lim);
    }
    if (rc == HL_ERR_LIMIT && err)
        snprintf(err, errlen, "communication step h = %.9g s at t = %.9g s refused: %s (%.0f; sub-step %.3g s)", dt,
                 t, lim == 1 ? "the error control needed more sub-steps than HL_ODE_MAX_SUBSTEPS"
                             : "a sub-step fell below the resolution of t", HL_ODE_MAX_SUBSTEPS, o->h);
    return rc;
}

int hl_ode_advance(hl_ode *o, hl_rhs f, void *m, double t, double dt, double *x)
{
    return hl_ode_advance_err(o, f, m, t, dt, x, NULL, 0);
}

static int finite_pos(double v) { return isfinite(v) && v > 0.0; }
static int finite_nonneg(double v) { return isfinite(v) && v >= 0.0; }

int hl_ode_check_saved(const hl_ode *live, const void *saved, const void *saved_x, char *err, size_t errlen)
{
    hl_ode o;
    memcpy(&o, saved, sizeof o);
    const char *why = NULL;
    if (o.n != live->n) why = "its dimension is not the model's";
    else if (o.n_err < 1 || o.n_err > o.n) why = "n_err is out of range";
    else if (o.method != HL_ODE_BS23 && o.method != HL_ODE_ROSW) why = "the method index is out of range";
    else if (!finite_pos(o.rtol) || !finite_pos(o.h_max) || !finite_pos(o.h_min)) why = "rtol, h_max or h_min is not finite and > 0";
    else if (!finite_nonneg(o.h) || !finite_nonneg(o.h_fixed)) why = "h or h_fixed is not finite and >= 0";
    else if (!finite_nonneg(o.n_steps) || !finite_nonneg(o.n_rejected) || !finite_nonneg(o.n_evals)) why = "a statistic is not finite";
    for (int i = 0; !why && i < o.n; ++i) {
        double xi;
        memcpy(&xi, (const char *)saved_x + (size_t)i * sizeof xi, sizeof xi);
        if (!finite_pos(o.atol[i])) why = "an absolute tolerance is not finite and > 0";
        else if (!isfinite(xi)) why = "a state is not finite";
    }
    if (!why) return HL_OK;
    if (err) snprintf(err, errlen, "the restored integrator state is invalid: %s (n = %d, model n = %d)", why, o.n, live->n);
    return HL_ERR_SOLVER;
}

/* ---- exact linear steps (see hl_integrator.h) ---- */

typedef double lti_mat[HL_LTI_MAX][HL_LTI_MAX];

/* Z = X Y over the full HL_LTI_MAX size (a fixed size the compiler unrolls; a smaller
 * system's padding is zero outside the identity, a block of its own that never mixes in) */
static void lti_mul(lti_mat X, lti_mat Y, lti_mat Z)
{
    for (int i = 0; i < HL_LTI_MAX; ++i) {
        double z[HL_LTI_MAX] = {0.0};   /* a row at a time: independent sums, each in k order */
        for (int k = 0; k < HL_LTI_MAX; ++k)
            for (int j = 0; j < HL_LTI_MAX; ++j) z[j] += X[i][k] * Y[k][j];
        for (int j = 0; j < HL_LTI_MAX; ++j) Z[i][j] = z[j];
    }
}

/* Phi = e^(A dt), Gam = int_0^dt e^(A s) ds: for dt / 2^q with |A dt / 2^q|_1 <= 1/2 the
 * Taylor sums Phi = sum X^k / k!, Gam = dt / 2^q sum X^k / (k+1)! (X = A dt / 2^q; 15 terms,
 * truncation below 3e-17), then q doublings Gam(2h) = Gam(h) + Phi(h) Gam(h), Phi(2h) = Phi(h)^2
 * (the top row of Van Loan's exp([[A, I], [0, 0]] dt), at 4 x 4 cost) */
static void lti_pair(lti_mat A, double dt, lti_mat Phi, lti_mat Gam, lti_mat Phi_half, lti_mat Gam_half,
                     int *have_half)
{
    const int n = HL_LTI_MAX;
    double norm = 0.0;
    for (int j = 0; j < n; ++j) {
        double s = 0.0;
        for (int i = 0; i < n; ++i) s += fabs(A[i][j]) * dt;
        if (s > norm) norm = s;
    }
    int q = 0;
    double hs = dt;
    while (norm > 0.5 && q < 60) { norm *= 0.5; hs *= 0.5; ++q; }
    lti_mat X, T, P;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) { X[i][j] = A[i][j] * hs; T[i][j] = Phi[i][j] = Gam[i][j] = (i == j); }
    static const double INV_FACT[17] = {   /* 1 / k! */
        1.0, 1.0, 1.0 / 2, 1.0 / 6, 1.0 / 24, 1.0 / 120, 1.0 / 720, 1.0 / 5040, 1.0 / 40320,
        1.0 / 362880, 1.0 / 3628800, 1.0 / 39916800, 1.0 / 479001600, 1.0 / 6227020800.0,
        1.0 / 87178291200.0, 1.0 / 1307674368000.0, 1.0 / 20922789888000.0};
    for (int k = 1; k <= 15; ++k) {            /* T = X^k */
        lti_mul(T, X, P);
        memcpy(T, P, sizeof(lti_mat));
        for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j) { Phi[i][j] += INV_FACT[k] * T[i][j]; Gam[i][j] += INV_FACT[k + 1] * T[i][j]; }
    }
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) Gam[i][j] *= hs;
    *have_half = q >= 1;
    for (int r = 0; r < q; ++r) {
        if (r == q - 1) {   /* the pair of dt / 2, bit for bit as computed afresh (below) */
            memcpy(Phi_half, Phi, sizeof(lti_mat));
            memcpy(Gam_half, Gam, sizeof(lti_mat));
        }
        lti_mul(Phi, Gam, P);
        for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j) Gam[i][j] += P[i][j];
        lti_mul(Phi, Phi, P);
        memcpy(Phi, P, sizeof(lti_mat));
    }
}

void hl_lti_init(hl_lti *l, int n, double A[HL_LTI_MAX][HL_LTI_MAX])
{
    memset(l, 0, sizeof *l);
    l->n = n;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) l->A[i][j] = A[i][j];
}

static int lti_find(const hl_lti *l, double dt)
{
    for (int k = 0; k < HL_LTI_CACHE; ++k)
        if (l->c[k].dt == dt) return k;
    return -1;
}

/* The pair of dt, from the cache or computed.  Computing it passes through the pair of
 * dt / 2 when it needs q >= 1 doublings: the 1-norm of A dt / 2 is exactly half that of
 * A dt (scaling by 2 is exact), so dt / 2 scales to the same base step with q - 1 doublings,
 * the same operations.  That pair is kept too: the adaptive master's half steps find it. */
static int lti_slot(hl_lti *l, double dt)
{
    int k = lti_find(l, dt);
    if (k >= 0) return k;
    lti_mat Ph, Gh;
    int half = 0;
    k = l->next;
    lti_pair(l->A, dt, l->c[k].Phi, l->c[k].Gam, Ph, Gh, &half);
    l->c[k].dt = dt;
    l->next = (k + 1) % HL_LTI_CACHE;
    if (half && lti_find(l, 0.5 * dt) < 0) {
        const int j = l->next;
        memcpy(l->c[j].Phi, Ph, sizeof Ph);
        memcpy(l->c[j].Gam, Gh, sizeof Gh);
        l->c[j].dt = 0.5 * dt;
        l->next = (j + 1) % HL_LTI_CACHE;
    }
    return k;
}

void hl_lti_step(hl_lti *l, double dt, const double *b, double *x)
{
    const int k = lti_slot(l, dt), n = l->n;
    double xn[HL_LTI_MAX];
    for (int i = 0; i < n; ++i) {
        double s = 0.0;
        for (int j = 0; j < n; ++j) s += l->c[k].Phi[i][j] * x[j] + l->c[k].Gam[i][j] * b[j];
        xn[i] = s;
    }
    memcpy(x, xn, (size_t)n * sizeof(double));
}
