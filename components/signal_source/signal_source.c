/*
 * signal_source.c -- y(t) = offset + step_height H(t - step_time)
 *                          + ramp_height clamp((t - ramp_start)/ramp_duration, 0, 1)
 *                          + sine_amplitude sin(2 pi f (t - sine_start) + phase) H(t - sine_start)
 * and y = end_value for t >= end_time when end_time > 0.  H(0) = 1.
 * Evaluated at the communication points (t0 at init, t + h after a step).
 */
#include "SignalSource_vars.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

struct hl_core {
    double p[NP];
    struct { double t; } st;
    char err[HL_ERRLEN];
};

HL_STANDARD_API

static double value(const hl_core *c, double t)
{
    const double *p = c->p;
    if (p[P_end_time] > 0.0 && t >= p[P_end_time] - 1e-12) return p[P_end_value];
    double y = p[P_offset];
    if (t >= p[P_step_time] - 1e-12) y += p[P_step_height];
    double r = (t - p[P_ramp_start]) / p[P_ramp_duration];
    r = r < 0.0 ? 0.0 : (r > 1.0 ? 1.0 : r);
    y += p[P_ramp_height] * r;
    if (t >= p[P_sine_start] - 1e-12)
        y += p[P_sine_amplitude] * sin(6.283185307179586476925 * p[P_sine_freq] * (t - p[P_sine_start]) + p[P_sine_phase]);
    return y;
}

hl_core *hl_create(const double *params, char *err, size_t errlen)
{
    if (hl_check_all(PARAM_INFO, NP, params, err, errlen)) return NULL;
    hl_core *c = calloc(1, sizeof *c);
    if (!c) { snprintf(err, errlen, "out of memory"); return NULL; }
    memcpy(c->p, params, sizeof c->p);
    return c;
}


int hl_outputs(hl_core *c, const double *u, double *y)
{
    (void)u;
    y[Y_y] = value(c, c->st.t);
    return HL_OK;
}

int hl_step(hl_core *c, double t, double h, const double *u, double *y)
{
    (void)u;
    c->st.t = t + h;
    y[Y_y] = value(c, c->st.t);
    return HL_OK;
}

/* the restored state's invariants (hl_core.h) */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen)
{
    (void)c;
    return hl_saved_finite(HL_SAVED(buf, t), 1, "t", err, errlen);
}
