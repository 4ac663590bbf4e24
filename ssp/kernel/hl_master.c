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
typedef int (*hl_get_state)(void *c, void **state);   /* fmi2GetFMUstate  */
typedef int (*hl_set_state)(void *c, void *state);    /* fmi2SetFMUstate  */
typedef int (*hl_free_state)(void *c, void **state);  /* fmi2FreeFMUstate */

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
    hl_get_state get_state;    /* the iterative master's rollback (hl_iterate_step) */
    hl_set_state set_state;
    hl_free_state free_state;
} hl_unit;

typedef struct {
    long unit;             /* index into the unit array, -1: none           */
    int function;          /* enum hl_fail_function                          */
    int status;
    long k;                /* step index                                     */
    long slot;             /* for 4: index of the output within the unit     */
} hl_fail;

/* where a run stopped (ssp/kernel/__init__.py: FAIL_SET_REAL ...) */
enum hl_fail_function { FAIL_SET_REAL = 1, FAIL_DO_STEP = 2, FAIL_GET_REAL = 3, FAIL_NON_FINITE = 4,
                        FAIL_GET_STATE = 5, FAIL_SET_STATE = 6 };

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

/* One Gauss-Seidel pass over units first .. n_units - 1: each unit in turn gets its inputs,
 * steps from t over h and publishes its outputs.  Returns 0, or 1 with *fail filled (step
 * index k). */
static int gauss_seidel_pass(hl_unit *units, long first, long n_units, double *signals, double t, double h,
                             long k, hl_fail *fail)
{
    for (long i = first; i < n_units; ++i) {
        hl_unit *u = &units[i];
        int st = set_inputs(u, signals);
        if (st > 1) FAIL(i, FAIL_SET_REAL, st);
        st = u->do_step(u->c, t, h, 1);
        if (st > 1) FAIL(i, FAIL_DO_STEP, st);
        if (out_or_fail(u, i, k, fail)) return 1;
    }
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
            if (gauss_seidel_pass(units, 0, n_units, signals, t, h, k, fail)) return 1;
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

/* ------------------------------------------------------------------------------------------
 * The iterative master's macro step (ssp/masters/iterative.py, Iterative._iterate, and its
 * accelerator ssp/masters/iqn_ils.py): the same scalar operations in the same order as the
 * Python reference, so that both give the same bits (built with -ffp-contract=off).
 */
#define HL_MAX_COLUMNS 8     /* capacity of the least squares; iqn_ils.MAX_COLUMNS <= this */

typedef struct {
    long n_x;                /* the iterated values (unknowns x)                          */
    const long *x_slots;     /* their slots in signals (outputs, written over by the pass) */
    double rtol, atol;
    long max_iterations;
    double stall_rel;        /* iterative.STALL_REL, STALL_ITERS                           */
    long stall_iters;
    double omega0, rcond;    /* iqn_ils.OMEGA0, RCOND, MAX_COLUMNS                        */
    long max_columns;
    long first;              /* the first unit that reads an iterated value: the units before it
                                see the same inputs in every pass, so they step once (first pass)
                                and are neither saved nor restored                             */
    double *peak;            /* n_x: largest |value| of each so far, updated               */
    double *x_last;          /* n_x: the values at the last point (first guess), updated   */
    long have_last;          /* x_last holds them (0 before the first step)                */
    void **states;           /* n_units FMU states: NULL at first, overwritten each step    */
    double *work;            /* (7 + 3 max_columns) n_x doubles                            */
    double *change;          /* out, n_x: |xt - x| / (atol + rtol |xt|) of the last pass    */
    long passes;             /* out: passes made                                           */
    int converged;           /* out: 1 converged (or stalled), 0 not                       */
    int stalled;             /* out: accepted as stalled                                   */
    long worst;              /* out, stalled: index of the largest change (first of equals) */
    double c_max;            /* out, stalled: the largest change                           */
} hl_iter;

/* IQN-ILS of one step: the newest max_columns secant pairs in rings V (residuals), W (H(x)). */
typedef struct {
    long n, cap, cols, head, have_prev, scaled;
    double atol, rtol, omega0, rcond;
    double *s, *r, *r_prev, *xt_prev, *b, *V, *W, *Q;
} hl_iqn;

static double dot(const double *a, const double *b, long n)
{
    double s = 0.0;
    for (long i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
}

static double larger(double a, double b) { return a > b ? a : b; }

/* Least squares V alpha = b (b = -r) over the columns newest first: modified Gram-Schmidt,
 * a column dropped when its R diagonal is not above rcond x max(largest kept diagonal, its
 * own norm) (preCICE's QR filter), back substitution.  keep[k]: the ring slot of the k-th
 * kept column.  Returns the number kept. */
static long iqn_solve(hl_iqn *q, double *alpha, long *keep)
{
    const long n = q->n;
    double R[HL_MAX_COLUMNS][HL_MAX_COLUMNS], c[HL_MAX_COLUMNS], rmax = 0.0;
    long K = 0;
    for (long j = 0; j < q->cols; ++j) {
        const long slot = (q->head - 1 - j + q->cap) % q->cap;
        const double *v = q->V + slot * n;
        double *qk = q->Q + K * n;
        const double norm0 = sqrt(dot(v, v, n));
        for (long i = 0; i < n; ++i) qk[i] = v[i];
        for (long k = 0; k < K; ++k) {
            const double *qo = q->Q + k * n;
            const double rk = dot(qo, qk, n);
            for (long i = 0; i < n; ++i) qk[i] = qk[i] - rk * qo[i];
            R[k][K] = rk;
        }
        const double rjj = sqrt(dot(qk, qk, n));
        if (!(rjj > q->rcond * larger(rmax, norm0))) continue;
        rmax = larger(rmax, rjj);
        for (long i = 0; i < n; ++i) qk[i] = qk[i] / rjj;
        R[K][K] = rjj;
        keep[K++] = slot;
    }
    for (long k = 0; k < K; ++k) {
        const double *qk = q->Q + k * n;
        c[k] = dot(qk, q->b, n);
        for (long i = 0; i < n; ++i) q->b[i] = q->b[i] - c[k] * qk[i];
    }
    for (long k = K - 1; k >= 0; --k) {
        double acc = c[k];
        for (long l = k + 1; l < K; ++l) acc = acc - R[k][l] * alpha[l];
        alpha[k] = acc / R[k][k];
    }
    return K;
}

/* The next iterate from x and xt = H(x) (may be x itself): IQNILS.update. */
static void iqn_update(hl_iqn *q, const double *x, const double *xt, double *next)
{
    const long n = q->n;
    if (!q->scaled) {
        for (long i = 0; i < n; ++i) q->s[i] = q->atol + q->rtol * larger(fabs(x[i]), fabs(xt[i]));
        q->scaled = 1;
    }
    for (long i = 0; i < n; ++i) q->r[i] = (xt[i] - x[i]) / q->s[i];
    if (q->have_prev) {
        double *v = q->V + q->head * n, *w = q->W + q->head * n;
        for (long i = 0; i < n; ++i) { v[i] = q->r[i] - q->r_prev[i]; w[i] = xt[i] - q->xt_prev[i]; }
        q->head = (q->head + 1) % q->cap;
        if (q->cols < q->cap) ++q->cols;
    }
    memcpy(q->r_prev, q->r, (size_t)n * sizeof(double));
    memcpy(q->xt_prev, xt, (size_t)n * sizeof(double));
    q->have_prev = 1;
    if (!q->cols) {
        for (long i = 0; i < n; ++i) next[i] = x[i] + q->omega0 * (xt[i] - x[i]);
        return;
    }
    double alpha[HL_MAX_COLUMNS];
    long keep[HL_MAX_COLUMNS];
    for (long i = 0; i < n; ++i) q->b[i] = -q->r[i];
    const long K = iqn_solve(q, alpha, keep);
    for (long i = 0; i < n; ++i) {
        double acc = 0.0;
        for (long k = 0; k < K; ++k) acc = acc + q->W[keep[k] * n + i] * alpha[k];
        next[i] = xt[i] + acc;
    }
}

/* Iterative._stalled: the change has not halved for stall_iters passes and every value agrees
 * with its input to stall_rel of max(|xt|, peak). */
static int stalled(hl_iter *it, const double *x, const double *xt, double *best, long *since_best)
{
    const long n = it->n_x;
    double c_max = n ? it->change[0] : 0.0;
    long worst = 0;
    for (long i = 1; i < n; ++i)
        if (it->change[i] > c_max) { c_max = it->change[i]; worst = i; }
    if (c_max < 0.5 * *best) { *best = c_max; *since_best = 0; }
    else ++*since_best;
    if (*since_best < it->stall_iters) return 0;
    for (long i = 0; i < n; ++i)
        if (!(fabs(xt[i] - x[i]) <= it->stall_rel * larger(fabs(xt[i]), it->peak[i]))) return 0;
    it->worst = worst;
    it->c_max = c_max;
    return 1;
}

#define FAIL_STATE(ui, fn, st) do { fail->unit = (ui); fail->function = (fn); fail->status = (st); \
                                    fail->k = 0; return 1; } while (0)

/* One macro step of the iterative master from t over h: save the states, then passes (the
 * iterate x in its slots, a Gauss-Seidel pass, the change) until converged, non-finite,
 * stalled or max_iterations, restoring the states and updating x by IQN-ILS in between.
 * signals hold the values at t (and the held inputs' copy, set by the caller).  Returns 0
 * with it->passes, converged, stalled, change filled, or 1 with *fail filled. */
int hl_iterate_step(hl_unit *units, long n_units, double *signals, double t, double h,
                    hl_iter *it, hl_fail *fail)
{
    const long n = it->n_x;
    double *x = it->work, *xt = x + n, *w = xt + n;
    hl_iqn q = {n, it->max_columns, 0, 0, 0, 0, it->atol, it->rtol, it->omega0, it->rcond,
                w, w + n, w + 2 * n, w + 3 * n, w + 4 * n, w + 5 * n, w + (5 + it->max_columns) * n,
                w + (5 + 2 * it->max_columns) * n};
    double best = INFINITY;
    long since_best = 0;
    fail->unit = -1;
    it->passes = 0; it->converged = 0; it->stalled = 0; it->worst = -1; it->c_max = 0.0;
    if (q.cap < 1 || q.cap > HL_MAX_COLUMNS) { fail->function = 0; return 1; }
    /* first guess: the linear extrapolation of the values at the last two points */
    for (long i = 0; i < n; ++i) {
        const double x0 = signals[it->x_slots[i]];
        it->peak[i] = larger(it->peak[i], fabs(x0));
        x[i] = it->have_last ? x0 + (x0 - it->x_last[i]) : x0;
        it->x_last[i] = x0;
    }
    it->have_last = 1;
    const long first = it->first < 0 ? 0 : (it->first > n_units ? n_units : it->first);
    for (long u = first; u < n_units; ++u) {
        int st = units[u].get_state(units[u].c, &it->states[u]);
        if (st > 1) FAIL_STATE(u, FAIL_GET_STATE, st);
    }
    for (long k = 0; k < it->max_iterations; ++k) {
        for (long i = 0; i < n; ++i) signals[it->x_slots[i]] = x[i];
        it->passes = k + 1;
        if (gauss_seidel_pass(units, k ? first : 0, n_units, signals, t, h, 0, fail)) return 1;
        int converged = 1, finite = 1;
        for (long i = 0; i < n; ++i) {
            xt[i] = signals[it->x_slots[i]];
            it->change[i] = fabs(xt[i] - x[i]) / (it->atol + it->rtol * fabs(xt[i]));
            if (!(it->change[i] <= 1.0)) converged = 0;
            if (!isfinite(it->change[i])) finite = 0;
        }
        if (converged) { it->converged = 1; return 0; }
        if (!finite) return 0;
        if (stalled(it, x, xt, &best, &since_best)) { it->converged = it->stalled = 1; return 0; }
        for (long u = first; u < n_units; ++u) {
            int st = units[u].set_state(units[u].c, it->states[u]);
            if (st > 1) FAIL_STATE(u, FAIL_SET_STATE, st);
        }
        iqn_update(&q, x, xt, x);
    }
    return 0;
}

/* Frees the states hl_iterate_step kept (fmi2FreeFMUstate); returns the first unit whose
 * call failed, or -1. */
long hl_iterate_free(hl_unit *units, long n_units, void **states)
{
    long bad = -1;
    for (long u = 0; u < n_units; ++u)
        if (states[u]) {
            if (units[u].free_state(units[u].c, &states[u]) > 1 && bad < 0) bad = u;
            states[u] = NULL;
        }
    return bad;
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
