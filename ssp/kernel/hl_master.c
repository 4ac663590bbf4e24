/*
 * hl_master.c -- the fixed-step hot loop of ssp/master.py in C.
 *
 * Same algorithm, same order of FMI calls and the same arithmetic as the
 * Python loop (Jacobi, Gauss-Seidel, multirate): per FMU, gather its Real
 * inputs from the signal array, fmi2SetReal, fmi2DoStep, fmi2GetReal into the
 * signal array; check every output for NaN/Inf; copy a row of the recorded
 * signals every `every` steps.  Gauss-Seidel with delay lines: the outputs are
 * copied to signals[hold_off ..] at the start of each step and the delay-line
 * inputs read that copy (their value at t, as in Jacobi).  No FMI headers needed: the function pointers
 * are fmpy's, passed in by ssp/kernel/__init__.py.  Stops at the first FMI status
 * above fmi2Warning or the first non-finite output and says where
 * (hl_fail); the Python side turns that into the same CosimError.
 * Pure C, no globals, no Python: one call runs steps [k0, k1).
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

typedef int (*hl_set_real)(void *c, const unsigned *vr, size_t n, const double *v);
typedef int (*hl_do_step)(void *c, double t, double h, int new_step);
typedef int (*hl_get_real)(void *c, const unsigned *vr, size_t n, double *v);

typedef struct {
    void *c;
    hl_set_real set_real;
    hl_do_step do_step;
    hl_get_real get_real;
    long n_in;
    const unsigned *in_vr;
    const long *in_idx;    /* signal slots feeding each input */
    double *in_buf;        /* the inputs' own slots in the signal array */
    long n_out;
    const unsigned *out_vr;
    double *out_buf;       /* the outputs' slots in the signal array */
    long mult;             /* multirate: steps every mult-th point over mult * h */
} hl_unit;

typedef struct {
    long unit;             /* index into the unit array, -1: none           */
    int function;          /* enum hl_fail_function                          */
    int status;
    long k;                /* step index                                     */
    long slot;             /* for 4: index of the output within the unit     */
} hl_fail;

/* where a run stopped (ssp/kernel/__init__.py: FAIL_SET_REAL ...) */
enum hl_fail_function { FAIL_SET_REAL = 1, FAIL_DO_STEP = 2, FAIL_GET_REAL = 3, FAIL_NON_FINITE = 4 };

enum { MODE_JACOBI = 0, MODE_GAUSS_SEIDEL = 1, MODE_MULTIRATE = 2 };

static int set_inputs(hl_unit *u, const double *signals)
{
    if (!u->n_in) return 0;
    for (long i = 0; i < u->n_in; ++i) u->in_buf[i] = signals[u->in_idx[i]];
    return u->set_real(u->c, u->in_vr, (size_t)u->n_in, u->in_buf);
}

static int get_outputs(hl_unit *u, long *bad)
{
    if (!u->n_out) return 0;
    int st = u->get_real(u->c, u->out_vr, (size_t)u->n_out, u->out_buf);
    if (st > 1) return st;
    for (long i = 0; i < u->n_out; ++i)
        if (!isfinite(u->out_buf[i])) { *bad = i; return -1; }
    return 0;
}

#define FAIL(ui, fn, st) do { fail->unit = (ui); fail->function = (fn); fail->status = (st); \
                              fail->k = k; return 1; } while (0)

static int out_or_fail(hl_unit *u, long ui, long k, hl_fail *fail)
{
    long bad = -1;
    int st = get_outputs(u, &bad);
    if (st == -1) { fail->slot = bad; FAIL(ui, FAIL_NON_FINITE, 0); }
    if (st > 1) FAIL(ui, FAIL_GET_REAL, st);
    return 0;
}

/* Runs steps k0 <= k < k1 from t0 + k h.  Returns 0, or 1 with *fail filled.
 * *rows_done = number of recorded rows after the call. */
int hl_master_run(hl_unit *units, long n_units, double *signals, int mode,
                  double t0, double h, long k0, long k1,
                  double *rec, long n_cols, const long *perm, long every, long *rows_done,
                  long hold_off, long n_hold, hl_fail *fail)
{
    fail->unit = -1;
    for (long k = k0; k < k1; ++k) {
        const double t = t0 + k * h;
        if (mode == MODE_GAUSS_SEIDEL) {
            /* delay lines read the outputs of the start of the step: their copy */
            if (n_hold) memcpy(signals + hold_off, signals, (size_t)n_hold * sizeof(double));
            for (long i = 0; i < n_units; ++i) {
                hl_unit *u = &units[i];
                int st = set_inputs(u, signals);
                if (st > 1) FAIL(i, FAIL_SET_REAL, st);
                st = u->do_step(u->c, t, h, 1);
                if (st > 1) FAIL(i, FAIL_DO_STEP, st);
                if (out_or_fail(u, i, k, fail)) return 1;
            }
        } else {
            const int mr = mode == MODE_MULTIRATE;
            for (long i = 0; i < n_units; ++i) {
                hl_unit *u = &units[i];
                if (mr && k % u->mult) continue;
                int st = set_inputs(u, signals);
                if (st > 1) FAIL(i, FAIL_SET_REAL, st);
            }
            for (long i = 0; i < n_units; ++i) {
                hl_unit *u = &units[i];
                if (mr && k % u->mult) continue;
                int st = u->do_step(u->c, t, mr ? u->mult * h : h, 1);
                if (st > 1) FAIL(i, FAIL_DO_STEP, st);
            }
            for (long i = 0; i < n_units; ++i) {
                hl_unit *u = &units[i];
                if (mr && k % u->mult) continue;
                if (out_or_fail(u, i, k, fail)) return 1;
            }
        }
        if ((k + 1) % every == 0) {
            double *row = rec + ((k + 1) / every) * (n_cols + 1);
            row[0] = t0 + (k + 1) * h;
            for (long j = 0; j < n_cols; ++j) row[1 + j] = signals[perm[j]];
            *rows_done = (k + 1) / every + 1;
        }
    }
    return 0;
}

/* Benchmark helper: n_steps of fmi2SetReal + fmi2DoStep + fmi2GetReal on one
 * unit, inputs replayed from series (n_rows rows of n_in values), called from
 * C as hl_master_run calls them.  Returns the elapsed seconds, or -1 when a
 * call failed. */
#include <time.h>

double hl_master_time_unit(hl_unit *u, const double *series, long n_rows, long n_steps, double h)
{
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long k = 0; k < n_steps; ++k) {
        if (u->n_in) {
            const double *row = series + (k % n_rows) * u->n_in;
            for (long i = 0; i < u->n_in; ++i) u->in_buf[i] = row[i];
            if (u->set_real(u->c, u->in_vr, (size_t)u->n_in, u->in_buf) > 1) return -1.0;
        }
        if (u->do_step(u->c, k * h, h, 1) > 1) return -1.0;
        if (u->n_out && u->get_real(u->c, u->out_vr, (size_t)u->n_out, u->out_buf) > 1) return -1.0;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    return (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
}
