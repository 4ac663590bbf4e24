/*
 * butterworth_filter.c -- two-channel digital 3rd-order Butterworth low-pass
 * with the numerical derivative of each filtered signal.
 *
 * Analog prototype H(s) = 1 / ((s/wc + 1)((s/wc)^2 + s/wc + 1)), bilinear
 * transform s = (2/Ts)(z - 1)/(z + 1) with pre-warping wc = (2/Ts) tan(pi fc Ts),
 * so the digital filter is exactly -3 dB at fc.  With K = tan(pi fc Ts):
 *   first-order section  b = K/(1+K) [1, 1],            a = [1, (K-1)/(1+K)]
 *   second-order section b = K^2/D [1, 2, 1],           a = [1, 2(K^2-1)/D, (1-K+K^2)/D],
 *                        D = 1 + K + K^2
 * (their product is scipy.signal.butter(3, fc, fs=1/Ts)), each in transposed
 * direct form II; coefficients computed once at create time.  fc >= 1/(2 Ts)
 * is refused.
 *
 * At each sample k (t_k = t0 + k Ts), inputs held from the start of the
 * communication step, per channel:
 *   y_k   = filter(x_k)
 *   r_k   = (y_k - y_{k-1}) / Ts                           (r_0 = 0)
 *   dy_k  = a dy_{k-1} + (1 - a) r_k,  a = exp(-Ts/T_der)      (dy_k = r_k when T_der = 0)
 * Initial state: at the first sample both sections are put at rest at the
 * first input value x_0 (the steady state of a constant input x_0), so a
 * constant input passes without start-up transient and dy starts at 0.
 * Outputs are held between samples; before the first sample they are the
 * parameters y1_start, y2_start (the signals' expected start values, default 0).
 */
#include "ButterworthFilter_vars.h"
#include "hl_pid.h"   /* hl_sampler: the shared sample clock */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define NCH 2
static const double PI = 3.14159265358979323846;

struct hl_core {
    double p[NP];
    double b0, b1, a1;          /* first-order section  */
    double c0, c1, c2, A1, A2;  /* second-order section */
    double a_der;               /* exp(-Ts/T_der), 0 when T_der = 0 */
    struct {
        hl_sampler clk;
        int primed;             /* state set from the first input */
        double z[NCH];          /* first-order section memory */
        double w1[NCH], w2[NCH];/* second-order section memory */
        double y[NCH], dy[NCH];
    } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

static const int IN[NCH] = {U_x1, U_x2};
static const int OUT_Y[NCH] = {Y_y1, Y_y2};
static const int OUT_DY[NCH] = {Y_dy1, Y_dy2};

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    const double fc = params[P_fc], Ts = params[P_Ts];
    const double f_nyq = 0.5 / Ts;
    if (!(fc < f_nyq)) {
        snprintf(err, errlen, "parameter fc = %g Hz must be below the Nyquist frequency 1/(2 Ts) = %g Hz (Ts = %g s)",
                 fc, f_nyq, Ts);
        return NULL;
    }
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    const double K = tan(PI * fc * Ts);
    c->b0 = K / (1.0 + K);
    c->b1 = c->b0;
    c->a1 = (K - 1.0) / (1.0 + K);
    const double K2 = K * K, D = 1.0 + K + K2;
    c->c0 = K2 / D;
    c->c1 = 2.0 * K2 / D;
    c->c2 = K2 / D;
    c->A1 = 2.0 * (K2 - 1.0) / D;
    c->A2 = (1.0 - K + K2) / D;
    c->a_der = params[P_T_der] > 0.0 ? exp(-Ts / params[P_T_der]) : 0.0;
    /* outputs before the first sample: the signals' expected start values */
    c->st.y[0] = params[P_y1_start];
    c->st.y[1] = params[P_y2_start];
    return c;
}


static void sample(hl_core *c, const double *u)
{
    const double Ts = c->p[P_Ts];
    for (int i = 0; i < NCH; ++i) {
        const double x = u[IN[i]];
        if (!c->st.primed) {   /* at rest at x: the steady state of a constant input x */
            c->st.z[i] = (c->b1 - c->a1) * x;
            c->st.w2[i] = (c->c2 - c->A2) * x;
            c->st.w1[i] = (c->c1 - c->A1) * x + c->st.w2[i];
        }
        const double v = c->b0 * x + c->st.z[i];
        c->st.z[i] = c->b1 * x - c->a1 * v;
        const double y = c->c0 * v + c->st.w1[i];
        c->st.w1[i] = c->c1 * v - c->A1 * y + c->st.w2[i];
        c->st.w2[i] = c->c2 * v - c->A2 * y;
        const double r = c->st.primed ? (y - c->st.y[i]) / Ts : 0.0;
        c->st.dy[i] = c->a_der * c->st.dy[i] + (1.0 - c->a_der) * r;
        c->st.y[i] = y;
    }
    c->st.primed = 1;
}

static void outputs(const hl_core *c, double *y)
{
    for (int i = 0; i < NCH; ++i) {
        y[OUT_Y[i]] = c->st.y[i];
        y[OUT_DY[i]] = c->st.dy[i];
    }
}

HL_OUTPUTS_FROM_STATE

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);
    if (rc) return rc;
    rc = hl_sampler_limit(&c->st.clk, t, h, c->p[P_Ts], c->err, sizeof c->err);
    if (rc) return rc;
    while (hl_sampler_due(&c->st.clk, t, h, c->p[P_Ts])) sample(c, u);
    outputs(c, y);
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_sampler_check_bytes(HL_SAVED(buf, clk), err, errlen);
}
