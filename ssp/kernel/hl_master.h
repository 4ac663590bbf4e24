/*
 * hl_master.h -- the masters' C kernel (hl_master.c): its structures, constants and entry points.
 *
 * The one source of them: ssp/kernel/cdecl.py reads this file and builds the ctypes structures
 * and the Python constants from it, so that no layout or constant is written twice.  It accepts
 * what is used here: `#define NAME number`, `enum { NAME = number, ... };` and
 * `typedef struct { type name; ... } name;` whose fields are long, int, double or pointers
 * (`*`, or a `hl_fn`), one or more names per declaration.
 *
 * The FMI functions are called through plain pointers (hl_fn), cast to the signatures of the
 * unit's FMI version (hl_unit.version, 2 or 3): no FMI header is needed.
 */
#ifndef HL_MASTER_H
#define HL_MASTER_H

#include <stddef.h>

typedef void (*hl_fn)(void);   /* an FMI function of the unit's version (hl_master.c casts it) */

/* One FMU instance of a run: its FMI functions, and where its values live in the signal array.
 * The Real values move in one call each way; the Integer / Boolean ones one value at a time. */
typedef struct {
    void *c;                   /* the fmi2Component / fmi3Instance                           */
    long version;              /* 2: FMI 2.0 signatures, 3: FMI 3.0                          */
    hl_fn set_real, do_step, get_real;
    long n_in;
    const unsigned *in_vr;
    const long *in_idx;        /* signal slots feeding each Real input                       */
    double *in_buf;            /* the inputs' own slots in the signal array                  */
    long n_out;
    const unsigned *out_vr;
    double *out_buf;           /* the outputs' slots in the signal array                     */
    long mult;                 /* multirate: steps every mult-th point over mult * h         */
    hl_fn get_state, set_state, free_state;    /* the rollback masters' FMU states          */
    hl_fn set_integer, get_integer, set_boolean, get_boolean;
    long n_vin;                /* connected Integer / Boolean inputs                         */
    const unsigned *vin_vr;
    const long *vin_src;       /* the slot each is fed from                                  */
    const long *vin_slot;      /* its own slot (recorded)                                    */
    const long *vin_bool;      /* 1: Boolean, 0: Integer                                     */
    long n_vout;               /* Integer / Boolean outputs                                  */
    const unsigned *vout_vr;
    const long *vout_slot;
    const long *vout_bool;
} hl_unit;

/* Where a call stopped: hl_fail.function */
enum { FAIL_SET_REAL = 1, FAIL_DO_STEP = 2, FAIL_GET_REAL = 3, FAIL_NON_FINITE = 4,
       FAIL_GET_STATE = 5, FAIL_SET_STATE = 6, FAIL_SET_INTEGER = 7, FAIL_GET_INTEGER = 8,
       FAIL_SET_BOOLEAN = 9, FAIL_GET_BOOLEAN = 10 };

typedef struct {
    long unit;                 /* index into the unit array, -1: none                         */
    int function;              /* FAIL_...                                                    */
    int status;
    long k;                    /* step index                                                  */
    long slot;                 /* FAIL_NON_FINITE: the output's index within the unit;
                                  Integer / Boolean: the value's index within the unit        */
} hl_fail;

/* hl_master_run's modes: the fixed-step masters */
enum { MODE_JACOBI = 0, MODE_GAUSS_SEIDEL = 1, MODE_MULTIRATE = 2 };

/* ----------------------------------------------------------------- the iterative master */
#define HL_MAX_COLUMNS 8       /* capacity of the IQN-ILS least squares                        */
#define HL_IQN_OMEGA0 0.5      /* IQN-ILS: the first update's under-relaxation                */
#define HL_IQN_COLUMNS 4       /* the newest secant pairs kept (<= HL_MAX_COLUMNS)             */
#define HL_IQN_RCOND 1e-10     /* a column is dropped below rcond x the largest R diagonal     */
#define HL_STALL_REL 1e-3      /* a stalled step: within this of the signal ...                */
#define HL_STALL_ITERS 5       /* ... after this many passes without the change halving       */

typedef struct {
    long n_x;                  /* the iterated Real values (unknowns x)                        */
    const long *x_slots;       /* their slots in signals (outputs, written over by the pass)  */
    long n_o;                  /* the iterated Integer / Boolean values (iterated plainly)     */
    const long *o_slots;
    double rtol, atol;
    long max_iterations;
    double stall_rel;
    long stall_iters;
    double omega0, rcond;
    long max_columns;
    long first;                /* the first unit that reads an iterated value: the units before
                                  it see the same inputs in every pass, so they step once (first
                                  pass) and are neither saved nor restored                    */
    double *peak;              /* n_x: largest |value| of each so far, updated                */
    double *x_last;            /* n_x: the values at the last point (first guess), updated    */
    long have_last;            /* x_last holds them (0 before the first step)                 */
    void **states;             /* n_units FMU states: NULL at first, overwritten each step     */
    double *work;              /* (7 + 3 max_columns) n_x + n_o doubles                       */
    double *change;            /* out, n_x: |xt - x| / (atol + rtol |xt|) of the last pass     */
    double *o_change;          /* out, n_o: 0 where the value repeated, inf where it changed   */
    long passes;               /* out: passes made                                            */
    int converged;             /* out: 1 converged (or stalled), 0 not                        */
    int stalled;               /* out: accepted as stalled                                    */
    long worst;                /* out, stalled: index of the largest change (first of equals)  */
    double c_max;              /* out, stalled: the largest change                            */
} hl_iter;

/* ------------------------------------------------------------------ the adaptive master */
#define AD_SAFETY 0.9          /* the controller: H_new = H clamp(SAFETY err^-1/2, FMIN, FMAX) */
#define AD_FMIN 0.2
#define AD_FMAX 2.0
#define AD_GRID_K_MAX 256      /* the step-size grid hmax 2^(-k/4), k <= GRID_K_MAX            */
#define AD_SNAP 1e-9           /* relative: a landing step within this of a grid size is it    */

enum { AD_OK = 0, AD_FAIL_FMI = 1, AD_NONFINITE_AT_MIN = 2 };

typedef struct {
    long n_err;                /* the coupling signals (connected Real outputs)               */
    const long *err_slots;     /* their slots in signals                                      */
    long n_out;                /* the out region: signals[0 .. n_out)                         */
    int gauss_seidel;          /* the passes: 1 Gauss-Seidel (the units in their order, each
                                  with its predecessors' new outputs), 0 Jacobi               */
    int grid;                  /* the steps quantised (1) or not (0)                          */
    long hold_off, n_hold;     /* Gauss-Seidel: the delay lines' copy of the outputs at the
                                  start of each pass, signals[hold_off ..] (n_hold 0: none)   */
    double rtol, atol, hmin, hmax;
    double *peak;              /* n_err: largest |y| at accepted points so far, updated        */
    double *y_t;               /* n_out: the out region at the start of a macro step (work)   */
    double *y_big;             /* n_err: the big step's values (work)                          */
    double *e;                 /* n_err: the errors of the last estimate (work)                */
    void **states;             /* n_units FMU states: NULL at first, overwritten each step     */
    long *limiting;            /* n_err: how often each had the largest error (err > 1)        */
    long *first_seen;          /* n_err: the order in which each was first counted, -1: never  */
    long n_seen;
    double H, prev_err, prev_hh, h_first;      /* the controller: the proposal, carried over */
    long stalls;
    long accepted, rejected, forced, stalled, do_steps;     /* statistics, cumulative         */
    double h_min, h_max;
    int status;                /* out: AD_OK, AD_FAIL_FMI (*fail), AD_NONFINITE_AT_MIN          */
    double fail_t, fail_h;     /* out: the failing pass's t and h (states: the step's t); at
                                  min: the macro step's t and H                              */
} hl_adapt;

/* ------------------------------------------------------------------------ entry points */
int hl_master_run(hl_unit *units, long n_units, double *signals, int mode, double t0, double h, long k0,
                  long k1, double *rec, long n_cols, const long *perm, long every, long *rows_done,
                  long hold_off, long n_hold, hl_fail *fail);
int hl_iterate_step(hl_unit *units, long n_units, double *signals, double t, double h, hl_iter *it,
                    hl_fail *fail);
long hl_iterate_free(hl_unit *units, long n_units, void **states);
int hl_adaptive_step(hl_unit *units, long n_units, double *signals, double t, double t_next, hl_adapt *ad,
                     hl_fail *fail);
int hl_adaptive_run(hl_unit *units, long n_units, double *signals, double t0, double h, long k0, long k1,
                    hl_adapt *ad, hl_fail *fail, double *rec, long n_cols, const long *perm, long every,
                    long *rows_done, long *k_done);

/* The unit's FMI calls, in its version's signatures (hl_master.c; also the benchmark's). */
int hl_unit_set_real(const hl_unit *u);
int hl_unit_do_step(const hl_unit *u, double t, double h);
int hl_unit_get_real(const hl_unit *u);

#endif
