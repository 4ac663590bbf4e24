/*
 * load_compensator.c -- G_c(s) of paper 002, eq. 1-2, as a sampled filter.
 *
 * With the practical load G3 = 1/(Bp s + K) and the desired load
 * Gd = 1/(B_pD s + K_D), the piston must move by (G3 - Gd) F more than the
 * force loop commands; the valve supplies that with the flow
 *   q_c = Ap s (G3(s) - Gd(s)) F
 *       = Ap [(B_pD - Bp) s^2 + (K_D - K) s] F / ((Bp s + K)(B_pD s + K_D))
 * (the factor Ap s, displacement -> flow, is implied by eq. 2's wording and
 * needed for its units).  The full form multiplies by the valve inverse
 * (s/Kvf + 1)(s^2/w^2 + 2 z s/w + 1) and, to stay proper, by 1/(tau_f s + 1)^3.
 * The voltage is u_c = q_c / (Ka Kxv Kq) with the flow gain of the valve
 * model at the load pressure pL = F/Ap:  Kq = Kd sqrt((ps - p0 - pL)/2) when
 * the valve command u_in + u_c opens it towards extension (eq. 2's form), and
 * Kd sqrt((ps - p0 + pL)/2) towards retraction when direction_aware is true
 * (the 1/2 comes from the valve's edge equations, hl_valve.h; the drop is
 * floored at 5 % of ps - p0).  The filter is discretised by Tustin at Ts and
 * run as a direct-form-II-transposed difference equation.
 * rigid_load: G3 = 0, q_c = -Ap s F / (B_pD s + K_D) (dynamic pressure feedback).
 */
#include "LoadCompensator_vars.h"
#include "hl_pid.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define MAXN 6

struct hl_core {
    double p[NP];
    int n;                      /* filter order */
    double b[MAXN + 1], a[MAXN + 1];  /* z^-1 coefficients, a[0] = 1 */
    struct {
        double t0, k;
        int started;
        double z[MAXN];         /* DF-II-T state */
        double q, uc, Kq;
    } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

/* r = a * b (polynomials, ascending powers) */
static int poly_mul(const double *a, int na, const double *b, int nb, double *r)
{
    for (int i = 0; i < na + nb - 1; ++i) r[i] = 0.0;
    for (int i = 0; i < na; ++i)
        for (int j = 0; j < nb; ++j) r[i + j] += a[i] * b[j];
    return na + nb - 1;
}

/* Tustin: sum_k c_k s^k, s = K (z-1)/(z+1), times (z+1)^n -> polynomial in z
 * (ascending powers of z), n = degree. */
static void tustin(const double *c, int n, double K, double *out)
{
    for (int i = 0; i <= n; ++i) out[i] = 0.0;
    for (int k = 0; k <= n; ++k) {
        double poly[MAXN + 1] = {1.0}, tmp[MAXN + 1];
        int np = 1;
        const double zm1[2] = {-1.0, 1.0}, zp1[2] = {1.0, 1.0};
        for (int i = 0; i < k; ++i) { np = poly_mul(poly, np, zm1, 2, tmp); memcpy(poly, tmp, sizeof(double) * np); }
        for (int i = 0; i < n - k; ++i) { np = poly_mul(poly, np, zp1, 2, tmp); memcpy(poly, tmp, sizeof(double) * np); }
        const double w = c[k] * pow(K, k);
        for (int i = 0; i < np; ++i) out[i] += w * poly[i];
    }
}

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    if (!(params[P_ps] > params[P_p0])) {
        snprintf(err, errlen, "parameter ps = %g Pa must be above p0 = %g Pa", params[P_ps], params[P_p0]);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    const double *p = params;
    double num[MAXN + 1] = {0}, den[MAXN + 1] = {0}, tmp[MAXN + 1];
    /* ascending powers of s */
    int nn = 3, nd = 3;
    if (p[P_rigid_load] != 0.0) {   /* G3 = 0: q_c = -Ap s Gd F */
        num[0] = 0.0; num[1] = -p[P_Ap];
        den[0] = p[P_K_D]; den[1] = p[P_B_pD];
        nn = nd = 2;
    } else {
        num[0] = 0.0; num[1] = p[P_Ap] * (p[P_K_D] - p[P_K]); num[2] = p[P_Ap] * (p[P_B_pD] - p[P_Bp]);
        den[0] = p[P_K] * p[P_K_D]; den[1] = p[P_Bp] * p[P_K_D] + p[P_K] * p[P_B_pD]; den[2] = p[P_Bp] * p[P_B_pD];
    }
    if (p[P_full_form] != 0.0) {
        const double v1[2] = {1.0, 1.0 / p[P_Kvf]};
        const double w = p[P_omega_mf], z = p[P_zeta_mf];
        const double v2[3] = {1.0, 2.0 * z / w, 1.0 / (w * w)};
        const double f1[2] = {1.0, p[P_tau_f]};
        nn = poly_mul(num, nn, v1, 2, tmp); memcpy(num, tmp, sizeof(double) * nn);
        nn = poly_mul(num, nn, v2, 3, tmp); memcpy(num, tmp, sizeof(double) * nn);
        for (int i = 0; i < 3; ++i) { nd = poly_mul(den, nd, f1, 2, tmp); memcpy(den, tmp, sizeof(double) * nd); }
    }
    const int n = nd - 1;           /* nn <= nd by construction */
    double nz[MAXN + 1], dz[MAXN + 1];
    tustin(num, n, 2.0 / p[P_Ts], nz);
    tustin(den, n, 2.0 / p[P_Ts], dz);
    /* ascending powers of z -> coefficients of z^-i: index i <-> z^(n-i) */
    const double a0 = dz[n];
    if (!(fabs(a0) > 0.0) || !isfinite(a0)) {
        snprintf(err, errlen, "compensator filter is degenerate for these loads");
        free(c);
        return NULL;
    }
    for (int i = 0; i <= n; ++i) { c->b[i] = nz[n - i] / a0; c->a[i] = dz[n - i] / a0; }
    c->n = n;
    c->st.Kq = p[P_Kd] * sqrt((p[P_ps] - p[P_p0]) / 2.0);
    return c;
}


static double flow_gain(const hl_core *c, double F, int extending)
{
    const double *p = c->p;
    const double pL = F / p[P_Ap];
    double drop = p[P_ps] - p[P_p0] + (extending ? -pL : pL);
    const double drop_min = 0.05 * (p[P_ps] - p[P_p0]);
    if (drop < drop_min) drop = drop_min;
    return p[P_Kd] * sqrt(drop / 2.0);
}

static void sample(hl_core *c, double F, double u_in)
{
    const double *p = c->p;
    /* DF-II-T: y = b0 x + z0; z_i = b_{i+1} x - a_{i+1} y + z_{i+1} */
    const double q = c->b[0] * F + c->st.z[0];
    for (int i = 0; i < c->n; ++i)
        c->st.z[i] = c->b[i + 1] * F - c->a[i + 1] * q + (i + 1 < c->n ? c->st.z[i + 1] : 0.0);
    const double k_u = p[P_Ka] * p[P_Kxv];
    double Kq = flow_gain(c, F, 1);
    if (p[P_direction_aware] != 0.0 && u_in + q / (k_u * Kq) < 0.0) {
        /* the valve opens towards retraction: P->B and A->T edges, whose
         * drops are (ps - p0 + pL)/2 */
        Kq = flow_gain(c, F, 0);
    }
    c->st.Kq = Kq;
    c->st.q = q;
    c->st.uc = p[P_enabled] != 0.0 ? q / (k_u * Kq) : 0.0;
}

static void outputs(const hl_core *c, const double *u, double *y)
{
    y[Y_u_c] = c->st.uc;
    y[Y_u_out] = u[U_u_in] + c->st.uc;
    y[Y_q_c] = c->st.q;
    y[Y_Kq] = c->st.Kq;
}

int hl_outputs(hl_core *c, const double *u, double *y)
{
    outputs(c, u, y);
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    const double Ts = c->p[P_Ts];
    rc = hl_sample_clock_limit(c->st.t0, c->st.k, c->st.started, t, h, Ts, c->err, sizeof c->err);
    if (rc) return rc;
    if (!c->st.started) { c->st.t0 = t; c->st.k = 0.0; c->st.started = 1; }
    while (c->st.t0 + c->st.k * Ts < t + h - 1e-6 * Ts) {
        sample(c, u[U_F_meas], u[U_u_in]);
        c->st.k += 1.0;
    }
    outputs(c, u, y);
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_sampler_check_fields(HL_SAVED(buf, t0), HL_SAVED(buf, k), HL_SAVED(buf, started), err, errlen);
}
