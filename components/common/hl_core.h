/*
 * hl_core.h -- the C API every hydroleg component core implements.
 *
 * Pure C: no Python, no FMI. One instance = one heap struct, no globals, so a
 * core can be driven from the shared pythonfmu base slave (ctypes) or from a
 * plain C FMI wrapper alike.  Life cycle:
 *
 *   hl_check_param(i, v)   -> 0 or error text naming the variable and range
 *   hl_create(params)      -> instance (parameters validated, state at t0)
 *   hl_step(c, t, h, u, y) -> advance from t to t+h with inputs u held,
 *                             write outputs y at t+h; non-zero = error
 *   hl_outputs(c, u, y)    -> outputs at the current time for inputs u
 *   hl_state_size / hl_get_state / hl_set_state -> copy and restore the full
 *                             internal state (integrator memory included)
 *   hl_free(c)
 *
 * Status codes returned by hl_step / hl_outputs.  HL_WARN is not an error: the
 * step was taken and its outputs are valid, but the core found something
 * physically implausible (a plausibility check, each reported once per
 * instance); hl_last_error then holds the message, naming the variable, its
 * value and the bound.  The FMI layer logs it as a warning (fmi2Warning).
 */
#ifndef HL_CORE_H
#define HL_CORE_H

#include <stddef.h>

#define HL_OK 0
#define HL_ERR_INPUT 1    /* a non-finite input                              */
#define HL_ERR_SOLVER 2   /* non-finite or non-physical state                */
#define HL_ERR_PARAM 3    /* parameter out of its valid range                */
#define HL_WARN 4         /* step done; a plausibility warning in the message */
#define HL_ERR_LIMIT 5    /* a bound of one step exceeded (sub-steps, sample
                             instants, time resolution: hl_integrator.h,
                             hl_pid.h); nothing advanced past it             */

#define HL_ERRLEN 320

typedef struct {
    const char *name;
    const char *unit;
    double lo, hi;      /* valid range                                      */
    int lo_open, hi_open; /* 1 = bound excluded                             */
} hl_var_info;

typedef struct hl_core hl_core;

/* implemented by every component core */
int hl_num_params(void);
int hl_num_inputs(void);
int hl_num_outputs(void);
int hl_check_param(int index, double value, char *err, size_t errlen);
hl_core *hl_create(const double *params, char *err, size_t errlen);
void hl_free(hl_core *c);
int hl_step(hl_core *c, double t, double h, const double *u, double *y);
int hl_outputs(hl_core *c, const double *u, double *y);
const char *hl_last_error(const hl_core *c);
size_t hl_state_size(void);
/* n steps of size h from t0, inputs u[k*NU .. k*NU+NU-1] held over step k,
 * outputs of the last step in y (offline runs, benchmarks, C drivers) */
int hl_step_series(hl_core *c, double t0, double h, int n, const double *u, double *y);
void hl_get_state(const hl_core *c, void *buf);
void hl_set_state(hl_core *c, const void *buf);
/* Is buf (the bytes hl_get_state writes) a state this instance can run?  The
 * invariants that index arrays or bound loops (the integrator's dimension and
 * method, counters, sample clocks, a line history's count) and the finiteness of
 * the states and step sizes.  0, or HL_ERR_SOLVER with the reason in err.  The
 * FMI layer calls it before every hl_set_state of a state from outside the core
 * (fmi2SetFMUstate, a deserialized state); buf need not be aligned. */
int hl_check_state(const hl_core *c, const void *buf, char *err, size_t errlen);
/* the address in a state buffer (hl_get_state's bytes) of member m of the core's st */
#define HL_SAVED(buf, m) ((const char *)(buf) + (offsetof(hl_core, st.m) - offsetof(hl_core, st)))

/* shared helpers (hl_common.c) */
int hl_range_check(const hl_var_info *info, double value, char *err, size_t errlen);
int hl_check_all(const hl_var_info *info, int n, const double *values, char *err, size_t errlen);
/* every input finite and inside the range its table line declares (default (-inf, inf)) */
int hl_inputs_finite(const hl_var_info *info, int n, const double *u, char *err, size_t errlen);
void hl_format_range(const hl_var_info *info, char *buf, size_t n);
/* n doubles at p (any alignment) all finite?  0, or HL_ERR_SOLVER and "the restored
 * state is invalid: <what> is not finite" in err */
int hl_saved_finite(const void *p, int n, const char *what, char *err, size_t errlen);
/* a plausibility warning, once per instance: when bit `bit` of *warned is not
 * set yet, set it and append the message to buf ("; " between two of one step);
 * returns 1 when it warned.  Start a step with buf[0] = 0. */
int hl_warn_once(unsigned *warned, unsigned bit, char *buf, size_t n, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 5, 6)))
#endif
    ;

/*
 * The part of the API that is the same for every core, written once.  A core
 * defines `struct hl_core` with a POD member `st` (its full state: ODE
 * states, integrator memory, sample-and-hold values) and `char err[HL_ERRLEN]`,
 * includes its generated <Model>_vars.h, then says HL_STANDARD_API.  (A core
 * whose state holds a transmission-line history says HL_STANDARD_API_BUT_STATE
 * and HL_LINE_STATE_COPY(member) instead, hl_line.h: the same, with a state copy
 * that leaves out the history's unused entries.)
 */
#include <stdlib.h>
#include <string.h>
#define HL_STANDARD_API                                                        \
    HL_STANDARD_API_BUT_STATE                                                  \
    void hl_get_state(const hl_core *c, void *buf) { memcpy(buf, &c->st, sizeof c->st); } \
    void hl_set_state(hl_core *c, const void *buf) { memcpy(&c->st, buf, sizeof c->st); }
#define HL_STANDARD_API_BUT_STATE                                              \
    void hl_free(hl_core *c) { free(c); }                                      \
    int hl_num_params(void) { return NP; }                                     \
    int hl_num_inputs(void) { return NU; }                                     \
    int hl_num_outputs(void) { return NY; }                                    \
    int hl_check_param(int i, double v, char *err, size_t errlen)              \
    {                                                                          \
        if (i < 0 || i >= NP) return HL_ERR_PARAM;                             \
        return hl_range_check(&PARAM_INFO[i], v, err, errlen);                 \
    }                                                                          \
    const char *hl_last_error(const hl_core *c) { return c->err; }             \
    size_t hl_state_size(void) { return sizeof(((hl_core *)0)->st); }          \
    int hl_step_series(hl_core *c, double t0, double h, int n, const double *u, double *y) \
    {                                                                          \
        int warn = HL_OK;                                                      \
        for (int k = 0; k < n; ++k) {                                          \
            int rc = hl_step(c, t0 + k * h, h, u + (size_t)k * NU, y);          \
            if (rc == HL_WARN) warn = HL_WARN;                                 \
            else if (rc) return rc;                                            \
        }                                                                      \
        return warn;                                                           \
    }

/* For a core whose outputs depend on its state only: it defines
 * `static void outputs(const hl_core *c, double *y)` and then says this. */
#define HL_OUTPUTS_FROM_STATE                                                  \
    int hl_outputs(hl_core *c, const double *u, double *y)                     \
    {                                                                          \
        (void)u;                                                               \
        outputs(c, y);                                                         \
        return HL_OK;                                                          \
    }

/* For a core whose outputs are an algebraic function of its inputs (no state
 * but the time): it defines `static void compute(const hl_core *c, const
 * double *u, double *y)` and a `st.t` member, then says this. */
#define HL_ALGEBRAIC_STEP                                                      \
    int hl_outputs(hl_core *c, const double *u, double *y)                     \
    {                                                                          \
        compute(c, u, y);                                                      \
        return HL_OK;                                                          \
    }                                                                          \
    int hl_step(hl_core *c, double t, double h, const double *u, double *y)    \
    {                                                                          \
        int rc = hl_inputs_finite(INPUT_INFO, NU, u, c->err, sizeof c->err);   \
        if (rc) return rc;                                                     \
        c->st.t = t + h;                                                       \
        compute(c, u, y);                                                      \
        return HL_OK;                                                          \
    }

#endif
