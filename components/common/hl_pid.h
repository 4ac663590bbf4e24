/*
 * hl_pid.h -- the sampled PID of the hydroleg controllers (ForceController, PID).
 *
 * Pure C99, no globals.  Split in three parts so that a core keeps only POD
 * state in its `st` member (see hl_core.h):
 *
 *   hl_pid          constants: gains, limits and the filter coefficients
 *                   computed once by hl_pid_init
 *   hl_pid_state    memory of one controller (integrator, filters, last
 *                   sample): part of the core's `st`
 *   hl_sampler      the sample clock t_k = t0 + k Ts (t0 = start time of the
 *                   first communication step): part of the core's `st`
 *
 * One sample (hl_pid_sample), error e_k given by the caller:
 *
 *   d_k = (Kd/Td_f)(e_k - w_k),  w_{k+1} = a_d w_k + (1 - a_d) e_k,
 *                                a_d = exp(-Ts/Td_f)          (derivative on the error)
 *   d_k = Kd r_k                 (external rate r_k, HL_PID_D_EXTERNAL: e.g. -dq_meas
 *                                for the derivative on the measurement)
 *   v_k = Kp e_k + I_k + d_k
 *   f_k = a_o f_{k-1} + (1 - a_o) v_k,  a_o = exp(-Ts/T_out)   (f_k = v_k if T_out = 0)
 *   u_k = min(max(f_k, u_min), u_max)
 *   I_{k+1} = I_k + Ki Ts e_k, skipped (anti-windup, conditional integration)
 *             when f_k is beyond a limit and e_k pushes it further out
 *
 * i.e. the zero-order-hold discretisation of
 *   C(s) = (Kp + Ki/s + Kd s/(Td_f s + 1)) / (T_out s + 1)
 * (integral: forward Euler = ZOH of Ki/s; filters: exact exponentials).
 *
 * The arithmetic (operation order included) is the one ForceController has
 * always used, so its outputs are bit for bit those of the former inline code.
 */
#ifndef HL_PID_H
#define HL_PID_H

#include <stddef.h>

#define HL_PID_D_ERROR 0     /* derivative of e through the filter Td_f           */
#define HL_PID_D_EXTERNAL 1  /* derivative term Kd r from a rate r given per sample */

typedef struct {
    double Kp, Ki, Kd;   /* gains                                               */
    double Td_f;         /* derivative filter time constant, > 0 (HL_PID_D_ERROR) */
    double T_out;        /* output filter time constant, 0 = none               */
    double u_min, u_max; /* output saturation, u_min < u_max                    */
    double Ts;           /* sample time, > 0                                    */
    int anti_windup;     /* 1 = conditional integration                         */
    int d_mode;          /* HL_PID_D_ERROR or HL_PID_D_EXTERNAL                  */
    /* derived by hl_pid_init */
    double a_d, a_o;     /* exp(-Ts/Td_f), exp(-Ts/T_out) (0 when T_out = 0)     */
} hl_pid;

typedef struct {
    double I;            /* integrator I_k                                      */
    double w;            /* derivative filter memory w_k                        */
    double f;            /* output filter state f_{k-1} (before saturation)     */
    double u;            /* saturated output of the last sample                 */
    double e;            /* error of the last sample                            */
} hl_pid_state;

typedef struct {
    double t0, k;        /* first sample time, samples taken so far             */
    int started;
} hl_sampler;

/* Fill the derived coefficients of p (gains, limits, Ts, modes set by the
 * caller; parameters already validated) and zero the state s (may be NULL). */
void hl_pid_init(hl_pid *p, hl_pid_state *s);

/* One sample with error e (and rate r for HL_PID_D_EXTERNAL; ignored
 * otherwise); returns the saturated output u_k (also in s->u). */
double hl_pid_sample(const hl_pid *p, hl_pid_state *s, double e, double r);

/* The sample clock: call in a loop `while (hl_sampler_due(&c, t, h, Ts)) ...`
 * to take every sample instant t0 + k Ts in [t, t+h) (tolerance 1e-6 Ts); t0
 * is the t of the first call.  Returns 1 (and counts the sample) or 0. */
int hl_sampler_due(hl_sampler *c, double t, double h, double Ts);

/* Bounds of the sample instants of one communication step, so that every doStep returns
 * (issue 32): at most HL_SAMPLER_MAX_PER_STEP instants in [t, t+h) (10^7: ~0.1-1 s of CPU;
 * the shipped systems take 1 per 0.25 ms step), the sample index below 2^52 (above it
 * k + 1 == k in double arithmetic and the clock stops), t, h, Ts finite.  Call before the
 * loop of hl_sampler_due (or of a core's own clock: t0, k, started of its state): 0, or
 * HL_ERR_LIMIT (hl_core.h) with a message naming h, t, Ts and the bound in err. */
#define HL_SAMPLER_MAX_PER_STEP 1.0e7
#define HL_SAMPLER_MAX_INDEX 4503599627370496.0   /* 2^52 */
int hl_sampler_limit(const hl_sampler *c, double t, double h, double Ts, char *err, size_t errlen);
int hl_sample_clock_limit(double t0, double k, int started, double t, double h, double Ts, char *err,
                          size_t errlen);

/* Is a restored sample clock one that can run: t0 finite, k an integer in [0, 2^52),
 * started 0 or 1?  0, or HL_ERR_SOLVER with the reason in err. */
int hl_sampler_check_saved(double t0, double k, int started, char *err, size_t errlen);
/* the same of a clock kept as three members of a core's state (double t0, double k, int
 * started), given their addresses in a saved state (HL_SAVED; unaligned) */
int hl_sampler_check_fields(const void *t0, const void *k, const void *started, char *err, size_t errlen);
/* the same of the bytes of an hl_sampler at p (any alignment) */
int hl_sampler_check_bytes(const void *p, char *err, size_t errlen);

/* The valve dead-band (overlap) inverse, continuous: v + db_pos for v > eps,
 * v - db_neg for v < -eps, straight lines through zero inside |v| <= eps; then
 * clamped to [u_min, u_max].  db_pos = db_neg = 0 gives u = clamp(v). */
double hl_deadband_inverse(double v, double db_pos, double db_neg, double eps, double u_min, double u_max);

/* Its inverse (the steady start of a controller, init_steady): the v whose
 * hl_deadband_inverse is u, for u inside [u_min, u_max]. */
double hl_deadband_uninverse(double u, double db_pos, double db_neg, double eps);

/* A controller at rest with output v (zero error, no derivative): I = f = u = v, limited to
 * [u_min, u_max], so the next sample at zero error repeats v (the steady start). */
void hl_pid_preset(const hl_pid *p, hl_pid_state *s, double v);

#endif
