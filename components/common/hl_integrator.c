/* hl_integrator.c -- see hl_integrator.h */
#include "hl_integrator.h"
#include "hl_core.h"

#include <math.h>
#include <string.h>

void hl_ode_init(hl_ode *o, int n, double rtol, double h_max)
{
    memset(o, 0, sizeof *o);
    o->n = n;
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
    int steps = (int)ceil(dt / o->h_fixed - 1e-9);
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

int hl_ode_advance(hl_ode *o, hl_rhs f, void *m, double t, double dt, double *x)
{
    if (dt <= 0.0) return HL_OK;
    if (o->h_fixed > 0.0) return advance_rk4(o, f, m, t, dt, x);

    const int n = o->n;
    double k1[HL_ODE_MAX], k2[HL_ODE_MAX], k3[HL_ODE_MAX], k4[HL_ODE_MAX], xn[HL_ODE_MAX];
    const double t_end = t + dt;
    double h = o->h;
    if (!(h > 0.0) || h > o->h_max) h = o->h_max;

    /* inputs may have changed since the last call: no FSAL across calls */
    f(m, t, x, k1);
    o->n_evals += 1;

    while (t < t_end) {
        double remaining = t_end - t;
        int last = 0;
        double hs = h;
        if (hs >= remaining * (1.0 - 1e-12)) { hs = remaining; last = 1; }

        for (int i = 0; i < n; ++i) xn[i] = x[i] + 0.5 * hs * k1[i];
        f(m, t + 0.5 * hs, xn, k2);
        for (int i = 0; i < n; ++i) xn[i] = x[i] + 0.75 * hs * k2[i];
        f(m, t + 0.75 * hs, xn, k3);
        for (int i = 0; i < n; ++i)
            xn[i] = x[i] + hs * (2.0 / 9.0 * k1[i] + 1.0 / 3.0 * k2[i] + 4.0 / 9.0 * k3[i]);
        f(m, t + hs, xn, k4);
        o->n_evals += 3;

        double err = 0.0;
        int finite = 1;
        for (int i = 0; i < n; ++i) {
            const double e = hs * (-5.0 / 72.0 * k1[i] + 1.0 / 12.0 * k2[i] + 1.0 / 9.0 * k3[i] - 1.0 / 8.0 * k4[i]);
            const double sc = o->atol[i] + o->rtol * fmax(fabs(x[i]), fabs(xn[i]));
            const double r = e / sc;
            if (!isfinite(r) || !isfinite(xn[i])) finite = 0;
            err += r * r;
        }
        err = sqrt(err / n);

        if (finite && err <= 1.0) {
            t = last ? t_end : t + hs;
            memcpy(x, xn, (size_t)n * sizeof(double));
            memcpy(k1, k4, (size_t)n * sizeof(double));
            o->n_steps += 1;
            /* a truncated final step says nothing about the step the
             * dynamics allow: keep the previous proposal then */
            if (!last || hs >= h) h = next_step(o, hs, err);
            if (h > o->h_max) h = o->h_max;
        } else {
            o->n_rejected += 1;
            double fac = finite ? 0.9 * pow(err, -1.0 / 3.0) : 0.25;
            if (fac < 0.2) fac = 0.2;
            if (fac > 0.9) fac = 0.9;
            h = hs * fac;
            if (h < o->h_min) return HL_ERR_SOLVER;
        }
    }
    o->h = h;
    return all_finite(x, n) ? HL_OK : HL_ERR_SOLVER;
}
