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
 * Pure C, no globals, no Python: one call runs steps [k0, k1).  Also the iterative master's
 * macro step (hl_iterate_step) and the adaptive master's communication interval
 * (hl_adaptive_step, Gauss-Seidel or Jacobi passes), over the same Gauss-Seidel / Jacobi pass code.
 */
/*
 * hl_master.c -- the masters' stepping, the one implementation of each (ssp/masters: the Python
 * side sets them up, wires the signals and reports; the numbers are made here).
 *
 * hl_master_run: the fixed-step masters (Jacobi, Gauss-Seidel, multirate): per FMU, gather its
 * inputs from the signal array (Real ones in one fmiSetReal / fmi3SetFloat64, Integer / Boolean
 * ones one at a time), step it, publish its outputs into the signal array; check every Real
 * output for NaN/Inf; copy a row of the recorded signals every `every` steps.  Gauss-Seidel with
 * delay lines: the outputs are copied to signals[hold_off ..] at the start of each step and the
 * delay-line inputs read that copy (their value at t, as in Jacobi).  hl_iterate_step: the
 * iterative master's macro step (rollback, passes, IQN-ILS); hl_adaptive_step / hl_adaptive_run:
 * the adaptive master's communication interval (step doubling, rollback, the step controller).
 * Stops at the first FMI status above Warning or the first non-finite output and says where
 * (hl_fail); ssp/masters/failures.py turns that into a CosimError.  The structures and
 * constants are in hl_master.h, the one source of the Python side too (ssp/kernel/cdecl.py).
 * Pure C, no globals, no Python, no FMI headers: the FMI functions come as pointers
 * (hl_unit, ssp/binding), called with the signatures of the unit's FMI version.
 * Built with -ffp-contract=off: the test oracle (tests/masters/oracle.py) gives the same bits.
 */
#include "hl_master.h"

#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

typedef int (*fmi2_set_real)(void *c, const unsigned *vr, size_t n, const double *v);
typedef int (*fmi2_get_real)(void *c, const unsigned *vr, size_t n, double *v);
typedef int (*fmi2_do_step)(void *c, double t, double h, int no_set_state_prior);
typedef int (*fmi2_set_int)(void *c, const unsigned *vr, size_t n, const int *v);
typedef int (*fmi2_get_int)(void *c, const unsigned *vr, size_t n, int *v);
typedef int (*fmi3_set_f64)(void *c, const unsigned *vr, size_t n, const double *v, size_t nv);
typedef int (*fmi3_get_f64)(void *c, const unsigned *vr, size_t n, double *v, size_t nv);
typedef int (*fmi3_do_step)(void *c, double t, double h, bool no_set_state_prior, bool *event_needed,
                            bool *terminate, bool *early_return, double *last_successful);
typedef int (*fmi3_set_i32)(void *c, const unsigned *vr, size_t n, const int32_t *v, size_t nv);
typedef int (*fmi3_get_i32)(void *c, const unsigned *vr, size_t n, int32_t *v, size_t nv);
typedef int (*fmi3_set_bool)(void *c, const unsigned *vr, size_t n, const bool *v, size_t nv);
typedef int (*fmi3_get_bool)(void *c, const unsigned *vr, size_t n, bool *v, size_t nv);
/* the FMU state calls have the same shape in FMI 2 and 3 */
typedef int (*hl_get_state)(void *c, void **state);
typedef int (*hl_set_state)(void *c, void *state);
typedef int (*hl_free_state)(void *c, void **state);

int hl_unit_set_real(const hl_unit *u)
{
    const size_t n = (size_t)u->n_in;
    return u->version == 3 ? ((fmi3_set_f64)u->set_real)(u->c, u->in_vr, n, u->in_buf, n)
                           : ((fmi2_set_real)u->set_real)(u->c, u->in_vr, n, u->in_buf);
}

int hl_unit_get_real(const hl_unit *u)
{
    const size_t n = (size_t)u->n_out;
    return u->version == 3 ? ((fmi3_get_f64)u->get_real)(u->c, u->out_vr, n, u->out_buf, n)
                           : ((fmi2_get_real)u->get_real)(u->c, u->out_vr, n, u->out_buf);
}

int hl_unit_do_step(const hl_unit *u, double t, double h)
{
    if (u->version != 3) return ((fmi2_do_step)u->do_step)(u->c, t, h, 1);
    bool event_needed = false, terminate = false, early_return = false;
    double last = t;
    return ((fmi3_do_step)u->do_step)(u->c, t, h, true, &event_needed, &terminate, &early_return, &last);
}

/* One Integer / Boolean value in, as the Python per-value path sets it: int(value), or
 * 1 for any non-zero value. */
static int set_value(const hl_unit *u, unsigned vr, int boolean, double value)
{
    if (u->version == 3) {
        if (boolean) { const bool b = value != 0.0; return ((fmi3_set_bool)u->set_boolean)(u->c, &vr, 1, &b, 1); }
        const int32_t i = (int32_t)value;
        return ((fmi3_set_i32)u->set_integer)(u->c, &vr, 1, &i, 1);
    }
    const int i = boolean ? value != 0.0 : (int)value;
    return ((fmi2_set_int)(boolean ? u->set_boolean : u->set_integer))(u->c, &vr, 1, &i);
}

static int get_value(const hl_unit *u, unsigned vr, int boolean, double *value)
{
    int st;
    if (u->version == 3) {
        if (boolean) { bool b = false; st = ((fmi3_get_bool)u->get_boolean)(u->c, &vr, 1, &b, 1); *value = b; }
        else { int32_t i = 0; st = ((fmi3_get_i32)u->get_integer)(u->c, &vr, 1, &i, 1); *value = i; }
        return st;
    }
    int i = 0;
    st = ((fmi2_get_int)(boolean ? u->get_boolean : u->get_integer))(u->c, &vr, 1, &i);
    *value = i;
    return st;
}

/* Its inputs from the signal array: the Real ones (0, or the status), then the Integer /
 * Boolean ones (their own slots get the value too); *fn, *bad: which call, which value. */
static int set_inputs(hl_unit *u, double *signals, int *fn, long *bad)
{
    if (u->n_in) {
        for (long i = 0; i < u->n_in; ++i) u->in_buf[i] = signals[u->in_idx[i]];
        const int st = hl_unit_set_real(u);
        if (st > 1) { *fn = FAIL_SET_REAL; return st; }
    }
    for (long i = 0; i < u->n_vin; ++i) {
        const double v = signals[u->vin_src[i]];
        signals[u->vin_slot[i]] = v;
        const int st = set_value(u, u->vin_vr[i], (int)u->vin_bool[i], v);
        if (st > 1) { *fn = u->vin_bool[i] ? FAIL_SET_BOOLEAN : FAIL_SET_INTEGER; *bad = i; return st; }
    }
    return 0;
}

/* Its outputs into the signal array: 0, -1 (a Real one not finite: *bad) or the status of the
 * call *fn. */
static int get_outputs(hl_unit *u, double *signals, int *fn, long *bad)
{
    if (u->n_out) {
        const int st = hl_unit_get_real(u);
        if (st > 1) { *fn = FAIL_GET_REAL; return st; }
        for (long i = 0; i < u->n_out; ++i)
            if (!isfinite(u->out_buf[i])) { *bad = i; return -1; }
    }
    for (long i = 0; i < u->n_vout; ++i) {
        const int st = get_value(u, u->vout_vr[i], (int)u->vout_bool[i], &signals[u->vout_slot[i]]);
        if (st > 1) { *fn = u->vout_bool[i] ? FAIL_GET_BOOLEAN : FAIL_GET_INTEGER; *bad = i; return st; }
    }
    return 0;
}

#define FAIL(ui, fn, st) do { fail->unit = (ui); fail->function = (fn); fail->status = (st); \
                              fail->k = k; return 1; } while (0)

static int out_or_fail(hl_unit *u, double *signals, long ui, long k, hl_fail *fail)
{
    long bad = -1;
    int fn = 0;
    const int st = get_outputs(u, signals, &fn, &bad);
    if (st == -1) { fail->slot = bad; FAIL(ui, FAIL_NON_FINITE, 0); }
    if (st > 1) { fail->slot = bad; FAIL(ui, fn, st); }
    return 0;
}

static int in_or_fail(hl_unit *u, double *signals, long ui, long k, hl_fail *fail)
{
    long bad = -1;
    int fn = 0;
    const int st = set_inputs(u, signals, &fn, &bad);
    if (st > 1) { fail->slot = bad; FAIL(ui, fn, st); }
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
        if (in_or_fail(u, signals, i, k, fail)) return 1;
        const int st = hl_unit_do_step(u, t, h);
        if (st > 1) FAIL(i, FAIL_DO_STEP, st);
        if (out_or_fail(u, signals, i, k, fail)) return 1;
    }
    return 0;
}

/* One Jacobi pass (multirate: mr, only the units due at step k, each over mult h): every unit
 * gets its inputs, then every unit steps from t, then every unit publishes its outputs.
 * Returns 0, or 1 with *fail filled (step index k; a non-finite output stops at the first). */
static int jacobi_pass(hl_unit *units, long n_units, double *signals, double t, double h, long k, int mr,
                       hl_fail *fail)
{
    for (long i = 0; i < n_units; ++i) {
        hl_unit *u = &units[i];
        if (mr && k % u->mult) continue;
        if (in_or_fail(u, signals, i, k, fail)) return 1;
    }
    for (long i = 0; i < n_units; ++i) {
        hl_unit *u = &units[i];
        if (mr && k % u->mult) continue;
        const int st = hl_unit_do_step(u, t, mr ? u->mult * h : h);
        if (st > 1) FAIL(i, FAIL_DO_STEP, st);
    }
    for (long i = 0; i < n_units; ++i) {
        hl_unit *u = &units[i];
        if (mr && k % u->mult) continue;
        if (out_or_fail(u, signals, i, k, fail)) return 1;
    }
    return 0;
}

/* Communication point k + 1 reached: its row, when it is one (every every-th point). */
static void record_row(const double *signals, double t0, double h, long k, double *rec, long n_cols,
                       const long *perm, long every, long *rows_done)
{
    if ((k + 1) % every) return;
    double *row = rec + ((k + 1) / every) * (n_cols + 1);
    row[0] = t0 + (k + 1) * h;
    for (long j = 0; j < n_cols; ++j) row[1 + j] = signals[perm[j]];
    *rows_done = (k + 1) / every + 1;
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
        } else if (jacobi_pass(units, n_units, signals, t, h, k, mode == MODE_MULTIRATE, fail)) {
            return 1;
        }
        record_row(signals, t0, h, k, rec, n_cols, perm, every, rows_done);
    }
    return 0;
}

/* ------------------------------------------------------------------------------------------
 * The iterative master's macro step (set up by ssp/masters/iterative.py): the same scalar
 * operations in the same order as its Python reference, the test oracle tests/masters/oracle.py
 * (PyIterative._iterate and its accelerator IQNILS), so that both give the same bits (built with
 * -ffp-contract=off).  The names below (IQNILS.update, Iterative._stalled) are the oracle's.
 */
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
    for (long i = 0; i < it->n_o; ++i)
        if (it->o_change[i] != 0.0) return 0;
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
    double *x = it->work, *xt = x + n, *w = xt + n, *o = it->work + (7 + 3 * it->max_columns) * n;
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
    for (long i = 0; i < it->n_o; ++i) o[i] = signals[it->o_slots[i]];   /* plainly: the values at t */
    const long first = it->first < 0 ? 0 : (it->first > n_units ? n_units : it->first);
    for (long u = first; u < n_units; ++u) {
        int st = ((hl_get_state)units[u].get_state)(units[u].c, &it->states[u]);
        if (st > 1) FAIL_STATE(u, FAIL_GET_STATE, st);
    }
    for (long k = 0; k < it->max_iterations; ++k) {
        for (long i = 0; i < n; ++i) signals[it->x_slots[i]] = x[i];
        for (long i = 0; i < it->n_o; ++i) signals[it->o_slots[i]] = o[i];
        it->passes = k + 1;
        if (gauss_seidel_pass(units, k ? first : 0, n_units, signals, t, h, 0, fail)) return 1;
        int converged = 1, finite = 1;
        for (long i = 0; i < n; ++i) {
            xt[i] = signals[it->x_slots[i]];
            it->change[i] = fabs(xt[i] - x[i]) / (it->atol + it->rtol * fabs(xt[i]));
            if (!(it->change[i] <= 1.0)) converged = 0;
            if (!isfinite(it->change[i])) finite = 0;
        }
        for (long i = 0; i < it->n_o; ++i) {
            const double ot = signals[it->o_slots[i]];
            it->o_change[i] = ot == o[i] ? 0.0 : INFINITY;
            if (ot != o[i]) converged = 0;
        }
        if (converged) { it->converged = 1; return 0; }
        if (!finite) return 0;
        if (stalled(it, x, xt, &best, &since_best)) { it->converged = it->stalled = 1; return 0; }
        for (long u = first; u < n_units; ++u) {
            int st = ((hl_set_state)units[u].set_state)(units[u].c, it->states[u]);
            if (st > 1) FAIL_STATE(u, FAIL_SET_STATE, st);
        }
        iqn_update(&q, x, xt, x);
        for (long i = 0; i < it->n_o; ++i) o[i] = signals[it->o_slots[i]];
    }
    return 0;
}

/* Frees the states hl_iterate_step or hl_adaptive_step kept (fmi2FreeFMUstate); returns the
 * first unit whose call failed, or -1. */
long hl_iterate_free(hl_unit *units, long n_units, void **states)
{
    long bad = -1;
    for (long u = 0; u < n_units; ++u)
        if (states[u]) {
            if (((hl_free_state)units[u].free_state)(units[u].c, &states[u]) > 1 && bad < 0) bad = u;
            states[u] = NULL;
        }
    return bad;
}

/* ------------------------------------------------------------------------------------------
 * The adaptive master's communication interval (set up by ssp/masters/adaptive.py), and its
 * step controller: the Python reference is the test oracle tests/masters/oracle.py (PyAdaptive's
 * do_step, _macro_step, _estimate, and StepController, whose method names the comments below use):
 * the same scalar operations in the same order as the Python reference (pow(err, -0.5) is
 * Python's err ** -0.5, sqrt is math.sqrt; min / max as Python's built-ins: the first
 * argument unless the second is strictly smaller / larger).
 */
/* the step-size grid hmax 2^(-k/4) is hmax AD_ROOTS[k % 4] 2^-(k / 4) */
static const double AD_ROOTS[4] = {1.0, 0.8408964152537145, 0.7071067811865476, 0.5946035575013605};

static double py_min(double a, double b) { return b < a ? b : a; }
static double py_max(double a, double b) { return b > a ? b : a; }

/* StepController.grid_floor: the largest hmax 2^(-k/4) <= h */
static double ctl_grid_floor(const hl_adapt *ad, double h)
{
    long k = 0;
    double g = ad->hmax;
    while (g > h && k < AD_GRID_K_MAX) {
        ++k;
        g = ad->hmax * AD_ROOTS[k % 4] * ldexp(1.0, -(int)(k / 4));
    }
    return g;
}

/* StepController.quantise: the free step for the proposal H (the grid, at least hmin) */
static double ctl_quantise(const hl_adapt *ad, double H)
{
    return ad->grid ? py_max(ad->hmin, ctl_grid_floor(ad, H)) : H;
}

/* StepController.snap: a step to a communication point (or half of what is left) */
static double ctl_snap(const hl_adapt *ad, double h)
{
    if (!ad->grid) return h;
    const double g = ctl_grid_floor(ad, h * (1 + AD_SNAP));
    return g >= h * (1 - AD_SNAP) ? g : h;
}

/* StepController.first: the first H to try with rem left to the next point; *land. */
static double ctl_first(hl_adapt *ad, double rem, int *land)
{
    double hh;
    if (ad->H >= rem - 1e-9 * ad->hmin) { hh = ctl_snap(ad, rem); *land = 1; }
    else if (ad->H > 0.5 * rem) { hh = ctl_snap(ad, 0.5 * rem); *land = 0; }
    else { hh = ctl_quantise(ad, ad->H); *land = 0; }
    ad->prev_err = INFINITY; ad->prev_hh = hh; ad->stalls = 0; ad->h_first = hh;
    return hh;
}

/* StepController.not_falling */
static int ctl_not_falling(hl_adapt *ad, double err, double hh, int finite)
{
    ad->stalls = finite && err >= ad->prev_err * sqrt(hh / ad->prev_hh) ? ad->stalls + 1 : 0;
    return ad->stalls >= 2;
}

/* StepController.reject: the H to try after hh was rejected with err */
static double ctl_reject(hl_adapt *ad, double err, double hh, int finite)
{
    ad->prev_err = err; ad->prev_hh = hh;
    const double f = !finite ? AD_FMIN : py_min(1.0, py_max(AD_FMIN, AD_SAFETY * pow(err, -0.5)));
    ad->H = py_max(ad->hmin, hh * f);
    return ctl_quantise(ad, ad->H);
}

/* StepController.accept: the proposal after hh was accepted with err */
static void ctl_accept(hl_adapt *ad, double err, double hh, int land)
{
    const double f = err == 0.0 ? AD_FMAX : py_min(AD_FMAX, py_max(AD_FMIN, AD_SAFETY * pow(err, -0.5)));
    double H_new = py_min(ad->hmax, py_max(ad->hmin, hh * f));
    if (land && hh < ad->H && err <= 1.0) H_new = py_max(H_new, ad->H);
    else if (err > 1.0) H_new = py_min(ad->hmax, py_max(ad->h_first, AD_FMAX * hh));
    ad->H = H_new;
}

/* One pass of the estimate from t over h, Gauss-Seidel (as the Gauss-Seidel master's step: the
 * delay lines' copy of the outputs at t, then the units in turn; it stops after the first unit
 * with a non-finite output) or Jacobi: 0 (*ok: all outputs finite), or 1 with *fail filled. */
static int ad_pass(hl_unit *units, long n_units, double *signals, double t, double h, hl_adapt *ad,
                   int *ok, hl_fail *fail)
{
    ad->do_steps += n_units;
    *ok = 1;
    int failed;
    if (ad->gauss_seidel) {
        if (ad->n_hold) memcpy(signals + ad->hold_off, signals, (size_t)ad->n_hold * sizeof(double));
        failed = gauss_seidel_pass(units, 0, n_units, signals, t, h, 0, fail);
    } else {
        failed = jacobi_pass(units, n_units, signals, t, h, 0, 0, fail);
    }
    if (!failed) return 0;
    if (fail->function == FAIL_NON_FINITE) { fail->unit = -1; *ok = 0; return 0; }
    ad->fail_t = t; ad->fail_h = h; ad->status = AD_FAIL_FMI;
    return 1;
}

static int ad_states(hl_unit *units, long n_units, hl_adapt *ad, int save, double t, hl_fail *fail)
{
    for (long u = 0; u < n_units; ++u) {
        int st = save ? ((hl_get_state)units[u].get_state)(units[u].c, &ad->states[u])
                       : ((hl_set_state)units[u].set_state)(units[u].c, ad->states[u]);
        if (st > 1) {
            fail->unit = u; fail->function = save ? FAIL_GET_STATE : FAIL_SET_STATE; fail->status = st; fail->k = 0;
            ad->fail_t = t; ad->fail_h = 0.0; ad->status = AD_FAIL_FMI;
            return 1;
        }
    }
    return 0;
}

/* Adaptive._estimate: step doubling from the states at t.  A non-finite output in any of the
 * three passes makes the estimate non-finite (*finite 0, *err inf, *have_e 0) and skips the
 * passes after it (the signals keep that pass's outputs).  Otherwise *err and ad->e, and
 * *finite = err is finite; the signals hold the outputs after the half steps. */
static int ad_estimate(hl_unit *units, long n_units, double *signals, double t, double hh, hl_adapt *ad,
                       double *err, int *finite, int *have_e, hl_fail *fail)
{
    const long n = ad->n_err;
    int ok;
    *err = INFINITY; *finite = 0; *have_e = 0;
    if (ad_pass(units, n_units, signals, t, hh, ad, &ok, fail)) return 1;
    if (!ok) return 0;
    for (long i = 0; i < n; ++i) ad->y_big[i] = signals[ad->err_slots[i]];
    if (ad_states(units, n_units, ad, 0, t, fail)) return 1;
    memcpy(signals, ad->y_t, (size_t)ad->n_out * sizeof(double));
    const double half = 0.5 * hh;
    if (ad_pass(units, n_units, signals, t, half, ad, &ok, fail)) return 1;
    if (!ok) return 0;
    if (ad_pass(units, n_units, signals, t + half, hh - half, ad, &ok, fail)) return 1;
    if (!ok) return 0;
    double e_max = 0.0;
    for (long i = 0; i < n; ++i) {
        const double y = signals[ad->err_slots[i]];
        const double ei = fabs(ad->y_big[i] - y) / (ad->atol + ad->rtol * py_max(fabs(y), ad->peak[i]));
        ad->e[i] = ei;
        if (i == 0 || (!isnan(e_max) && (isnan(ei) || ei > e_max))) e_max = ei;   /* numpy's max */
    }
    *err = e_max;
    *have_e = n > 0;
    *finite = isfinite(e_max);
    return 0;
}

/* The limiting signal of an estimate with err > 1 (Adaptive._macro_step: the first largest
 * error, or the first non-finite one), counted. */
static void ad_count_limiting(hl_adapt *ad, double err, int finite)
{
    long worst = 0;
    while (worst < ad->n_err - 1 && (finite ? ad->e[worst] != err : isfinite(ad->e[worst]))) ++worst;
    if (ad->first_seen[worst] < 0) ad->first_seen[worst] = ad->n_seen++;
    ++ad->limiting[worst];
}

/* Adaptive._macro_step: one accepted macro step from *t towards t_next (*t then where it ended,
 * *landed whether at t_next).  Returns 0, or 1 with ad->status (and *fail) set. */
static int ad_macro_step(hl_unit *units, long n_units, double *signals, double *t, double t_next, hl_adapt *ad,
                         int *landed, hl_fail *fail)
{
    int land, finite, have_e;
    double err, hh = ctl_first(ad, t_next - *t, &land);
    memcpy(ad->y_t, signals, (size_t)ad->n_out * sizeof(double));
    if (ad_states(units, n_units, ad, 1, *t, fail)) return 1;
    for (;;) {
        if (ad_estimate(units, n_units, signals, *t, hh, ad, &err, &finite, &have_e, fail)) return 1;
        const int at_min = hh <= ad->hmin * (1 + 1e-9);
        const int stalled = ctl_not_falling(ad, err, hh, finite);
        if (err > 1.0 && have_e) ad_count_limiting(ad, err, finite);
        if (finite && (err <= 1.0 || at_min || stalled)) {
            if (err > 1.0) { if (at_min) ++ad->forced; else ++ad->stalled; }
            break;
        }
        if (!finite && at_min) {
            ad->status = AD_NONFINITE_AT_MIN; ad->fail_t = *t; ad->fail_h = hh;
            return 1;
        }
        ++ad->rejected;
        if (ad_states(units, n_units, ad, 0, *t, fail)) return 1;
        memcpy(signals, ad->y_t, (size_t)ad->n_out * sizeof(double));
        hh = ctl_reject(ad, err, hh, finite);
        land = 0;
    }
    ++ad->accepted;
    ad->h_min = py_min(ad->h_min, hh);
    ad->h_max = py_max(ad->h_max, hh);
    for (long i = 0; i < ad->n_err; ++i) ad->peak[i] = py_max(ad->peak[i], fabs(signals[ad->err_slots[i]]));
    ctl_accept(ad, err, hh, land);
    *landed = land;
    *t = land ? t_next : *t + hh;
    return 0;
}

/* Adaptive.do_step: the macro steps from communication point t to the next one, t_next.  The
 * states are kept between steps (fmi2GetFMUstate overwrites them; hl_iterate_free frees them).
 * Returns 0, or 1 with ad->status: AD_FAIL_FMI (*fail filled, ad->fail_t, fail_h: the failing
 * call's pass) or AD_NONFINITE_AT_MIN (ad->fail_t, fail_h: the macro step; the signals hold the
 * pass with the non-finite output). */
int hl_adaptive_step(hl_unit *units, long n_units, double *signals, double t, double t_next, hl_adapt *ad,
                     hl_fail *fail)
{
    int landed = 0;
    fail->unit = -1;
    ad->status = AD_OK;
    while (!landed)
        if (ad_macro_step(units, n_units, signals, &t, t_next, ad, &landed, fail)) return 1;
    return 0;
}

/* Adaptive.advance: communication points k0 + 1 .. k1, each interval [t0 + k h, t0 + (k + 1) h]
 * by hl_adaptive_step and its row recorded as hl_master_run records it.  Returns 0, or 1 with
 * ad->status and *fail as hl_adaptive_step's; *k_done: the points reached. */
int hl_adaptive_run(hl_unit *units, long n_units, double *signals, double t0, double h, long k0, long k1,
                    hl_adapt *ad, hl_fail *fail, double *rec, long n_cols, const long *perm, long every,
                    long *rows_done, long *k_done)
{
    for (long k = k0; k < k1; ++k) {
        *k_done = k;
        if (hl_adaptive_step(units, n_units, signals, t0 + k * h, t0 + (k + 1) * h, ad, fail)) return 1;
        record_row(signals, t0, h, k, rec, n_cols, perm, every, rows_done);
    }
    *k_done = k1;
    return 0;
}
