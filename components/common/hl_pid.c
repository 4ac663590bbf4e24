/*
 * hl_pid.c -- the sampled PID shared by ForceController and PID; equations in hl_pid.h.
 */
#include "hl_pid.h"
#include "hl_core.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

void hl_pid_init(hl_pid *p, hl_pid_state *s)
{
    p->a_d = p->d_mode == HL_PID_D_ERROR ? exp(-p->Ts / p->Td_f) : 0.0;
    p->a_o = p->T_out > 0.0 ? exp(-p->Ts / p->T_out) : 0.0;
    if (s) memset(s, 0, sizeof *s);
}

double hl_pid_sample(const hl_pid *p, hl_pid_state *s, double e, double r)
{
    /* operation order as in the former ForceController code (bit-for-bit) */
    const double d = p->d_mode == HL_PID_D_ERROR ? p->Kd / p->Td_f * (e - s->w) : p->Kd * r;
    const double v = p->Kp * e + s->I + d;
    const double f = p->a_o * s->f + (1.0 - p->a_o) * v;
    double out = f;
    if (out > p->u_max) out = p->u_max;
    if (out < p->u_min) out = p->u_min;
    const int pushing_out = (f > p->u_max && e > 0.0) || (f < p->u_min && e < 0.0);
    if (!(p->anti_windup && pushing_out)) s->I += p->Ki * p->Ts * e;
    if (p->d_mode == HL_PID_D_ERROR) s->w = p->a_d * s->w + (1.0 - p->a_d) * e;
    s->f = f;
    s->u = out;
    s->e = e;
    return out;
}

int hl_sampler_due(hl_sampler *c, double t, double h, double Ts)
{
    if (!c->started) { c->t0 = t; c->k = 0.0; c->started = 1; }
    if (c->t0 + c->k * Ts < t + h - 1e-6 * Ts) {
        c->k += 1.0;
        return 1;
    }
    return 0;
}

int hl_sample_clock_limit(double t0, double k, int started, double t, double h, double Ts, char *err,
                          size_t errlen)
{
    if (!started) { t0 = t; k = 0.0; }
    /* the instants t0 + k' Ts, k' >= k, below t + h - 1e-6 Ts (hl_sampler_due's test) */
    const double due = ceil((t + h - 1e-6 * Ts - t0) / Ts) - k;
    const char *why = NULL;
    if (!(isfinite(t) && isfinite(h) && isfinite(Ts) && Ts > 0.0)) why = "t, h and Ts must be finite";
    else if (!(due <= HL_SAMPLER_MAX_PER_STEP)) why = "more sample instants than HL_SAMPLER_MAX_PER_STEP = 1e7";
    else if (!(k + (due > 0.0 ? due : 0.0) < HL_SAMPLER_MAX_INDEX)) why = "the sample index would reach 2^52";
    if (!why) return HL_OK;
    if (err)
        snprintf(err, errlen, "communication step h = %.9g s at t = %.9g s refused: %s (Ts = %.9g s, "
                 "%.6g instants due)", h, t, why, Ts, due);
    return HL_ERR_LIMIT;
}

int hl_sampler_limit(const hl_sampler *c, double t, double h, double Ts, char *err, size_t errlen)
{
    return hl_sample_clock_limit(c->t0, c->k, c->started, t, h, Ts, err, errlen);
}

int hl_sampler_check_saved(double t0, double k, int started, char *err, size_t errlen)
{
    if (isfinite(t0) && k >= 0.0 && k < HL_SAMPLER_MAX_INDEX && k == floor(k) && (started == 0 || started == 1))
        return HL_OK;
    if (err) snprintf(err, errlen, "the restored sample clock is invalid (t0 = %g s, k = %g, started = %d)", t0, k, started);
    return HL_ERR_SOLVER;
}

int hl_sampler_check_fields(const void *t0, const void *k, const void *started, char *err, size_t errlen)
{
    double t0v, kv;
    int sv;
    memcpy(&t0v, t0, sizeof t0v);
    memcpy(&kv, k, sizeof kv);
    memcpy(&sv, started, sizeof sv);
    return hl_sampler_check_saved(t0v, kv, sv, err, errlen);
}

int hl_sampler_check_bytes(const void *p, char *err, size_t errlen)
{
    hl_sampler c;
    memcpy(&c, p, sizeof c);
    return hl_sampler_check_saved(c.t0, c.k, c.started, err, errlen);
}

double hl_deadband_inverse(double v, double db_pos, double db_neg, double eps, double u_min, double u_max)
{
    double u;
    if (v > eps) u = v + db_pos;
    else if (v < -eps) u = v - db_neg;
    else if (v >= 0.0) u = v * (1.0 + db_pos / eps);
    else u = v * (1.0 + db_neg / eps);
    if (u > u_max) u = u_max;
    if (u < u_min) u = u_min;
    return u;
}

double hl_deadband_uninverse(double u, double db_pos, double db_neg, double eps)
{
    if (u > eps + db_pos) return u - db_pos;
    if (u < -eps - db_neg) return u + db_neg;
    if (u >= 0.0) return u / (1.0 + db_pos / eps);
    return u / (1.0 + db_neg / eps);
}

void hl_pid_preset(const hl_pid *p, hl_pid_state *s, double v)
{
    if (v > p->u_max) v = p->u_max;
    if (v < p->u_min) v = p->u_min;
    s->I = s->f = s->u = v;
    s->e = 0.0;
}
