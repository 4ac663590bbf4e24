/*
 * fuzz_host.c -- a seeded random FMI 2.0 call-sequence driver for one native FMU
 * (tests/interop/native/test_native_sanitize.py builds it and the FMU with
 * -fsanitize=address,undefined; issue 32).
 *
 *   fuzz_host <binary> <guid> <spec> <seed> <max sequences> <budget s> [<foreign state> [<dump>]]
 *
 * spec: lines "P <vr> <R|I|B> <start>" (parameters), "U <vr> <start>" (inputs),
 * "Y <vr>" (outputs).  foreign state: the serialized state of another model
 * (refused); dump: where to write a serialized state of this model (for the
 * next model's run).  Each sequence is a life cycle drawn from the seed:
 * Instantiate, parameters (mostly start values, some hostile: inf, nan, 1e300,
 * subnormal, negative), SetupExperiment (some hostile start times), the
 * initialization mode, then 10..60 random calls -- doStep with legal and
 * hostile steps (inf, nan, 1e300, -h, 0, subnormal, at t = 1e15), inputs legal
 * and hostile, outputs, FMU states taken, restored (also into a second
 * instance), serialized, altered (a flipped byte, truncated, another model's)
 * and deserialized, Reset, Terminate, calls in the wrong state -- and
 * FreeInstance, sometimes with states the importer never freed (LeakSanitizer
 * reports them at exit if FreeInstance leaks).  Sequences run until the count
 * or the wall-time budget is reached.
 *
 * Checked besides the sanitizers: a hostile step or start time, an altered or
 * foreign state must give fmi2Error (never OK); a restore of a state in a
 * second instance must give that instance the same outputs bit for bit.
 * Every FMI call runs under alarm(CALL_TIMEOUT_S): a call that does not
 * return is a hang (exit 3).  Prints "SEQUENCES <n> CALLS <n> STEPS_OK <n>
 * REFUSED <n> MAX_CALL_MS <ms>" (doSteps that returned OK or Warning; hostile doSteps
 * refused; the slowest call, named on stderr); exit 0 when
 * nothing failed, 1 on a failed check, 3 on a hang.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "fmi2Functions.h"

#define CALL_TIMEOUT_S 20      /* a single FMI call taking longer is a hang            */
#define MAX_VARS 512
#define MAX_STATES 8           /* FMU states held at once by a sequence               */

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2ResetTYPE *reset;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_int;
    fmi2GetIntegerTYPE *get_int;
    fmi2SetBooleanTYPE *set_bool;
    fmi2GetBooleanTYPE *get_bool;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *ser_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
} Api;

typedef struct { char kind, type; fmi2ValueReference vr; double start; } Var;

typedef struct {
    Api api;
    const char *guid;
    Var v[MAX_VARS];
    int n;
    unsigned char *foreign;
    size_t n_foreign;
    uint64_t rng;
    long calls, steps_ok, refused;   /* FMI calls; doSteps that returned OK / Warning; hostile calls refused */
    int failed;
    double max_call;             /* s: the slowest FMI call, and which */
    const char *slowest;
    int params_set;
    int hostile_steps;   /* this sequence draws hostile steps and inputs too (1 in 3) */   /* this sequence set parameters: another instance (start values) differs */
} Fuzz;

static const char *volatile current_call = "none";

static void on_alarm(int sig)
{
    (void)sig;
    static const char msg[] = "HANG: an FMI call did not return within CALL_TIMEOUT_S: ";
    ssize_t r = write(2, msg, sizeof msg - 1);
    r = write(2, current_call, strlen(current_call));
    r = write(2, "\n", 1);
    (void)r;
    _exit(3);
}

/* every FMI call: under alarm(CALL_TIMEOUT_S), counted; ARM/DISARM for the ones returning a pointer */
#define CALL(f, name, ...) (arm(fz, name), call_done(fz, f(__VA_ARGS__)))
#define ARM(name) arm(fz, name)
#define DISARM() call_done(fz, 0)

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double call_t0;

static void arm(Fuzz *fz, const char *name)
{
    current_call = name;
    fz->calls++;
    call_t0 = now_s();
    alarm(CALL_TIMEOUT_S);
}

static int call_done(Fuzz *fz, int rc)   /* the slowest call: MAX_CALL_S in the summary */
{
    alarm(0);
    const double dt = now_s() - call_t0;
    if (dt > fz->max_call) { fz->max_call = dt; fz->slowest = current_call; }
    return rc;
}

static uint64_t next(Fuzz *fz)   /* xorshift64* */
{
    fz->rng ^= fz->rng >> 12; fz->rng ^= fz->rng << 25; fz->rng ^= fz->rng >> 27;
    return fz->rng * 2685821657736338717ull;
}
static int pick(Fuzz *fz, int n) { return (int)(next(fz) % (uint64_t)n); }
static double unit(Fuzz *fz) { return (double)(next(fz) >> 11) / 9007199254740992.0; }

static void fail(Fuzz *fz, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "FAIL: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    fz->failed = 1;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg, ...)
{
    (void)env; (void)name; (void)cat;   /* the messages are the tests' business; FUZZ_VERBOSE=1 shows them */
    static int verbose = -1;
    if (verbose < 0) verbose = getenv("FUZZ_VERBOSE") != NULL;
    if (verbose && st >= fmi2Warning) fprintf(stderr, "LOG %d %s\n", (int)st, msg);
}

static int load(const char *path, Api *a)
{
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "cannot load %s: %s\n", path, dlerror()); return 0; }
#define R(field, name) if (!(a->field = (name##TYPE *)dlsym(lib, #name))) { fprintf(stderr, "no %s\n", #name); return 0; }
    R(instantiate, fmi2Instantiate) R(free_instance, fmi2FreeInstance) R(setup, fmi2SetupExperiment)
    R(enter, fmi2EnterInitializationMode) R(exit_init, fmi2ExitInitializationMode) R(reset, fmi2Reset)
    R(terminate, fmi2Terminate) R(set_real, fmi2SetReal) R(get_real, fmi2GetReal) R(set_int, fmi2SetInteger)
    R(get_int, fmi2GetInteger) R(set_bool, fmi2SetBoolean) R(get_bool, fmi2GetBoolean) R(do_step, fmi2DoStep)
    R(get_state, fmi2GetFMUstate) R(set_state, fmi2SetFMUstate) R(free_state, fmi2FreeFMUstate)
    R(ser_size, fmi2SerializedFMUstateSize) R(serialize, fmi2SerializeFMUstate)
    R(deserialize, fmi2DeSerializeFMUstate)
#undef R
    return 1;
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static double hostile(Fuzz *fz)
{
    static const double V[] = {INFINITY, -INFINITY, NAN, 1e300, -1e300, 4.9406564584124654e-324,
                               -4.9406564584124654e-324, 0.0, 1e15, -1e15, 2.2250738585072014e-308};
    return V[pick(fz, (int)(sizeof V / sizeof V[0]))];
}

/* a communication step: legal mostly, sometimes one that must be refused (*must_fail) */
static double step_size(Fuzz *fz, int *must_fail)
{
    static const double LEGAL[] = {1e-4, 2.5e-4, 1e-3, 5e-4};
    static const double BAD[] = {INFINITY, -INFINITY, NAN, 1e300, 1e30, -1e-3};
    *must_fail = 0;
    const int r = pick(fz, 10);
    if (r < 7 || !fz->hostile_steps) return LEGAL[pick(fz, 4)];
    if (r == 7) return pick(fz, 2) ? 0.0 : 4.9406564584124654e-324;   /* legal at t = 0, refused later */
    *must_fail = 1;
    return BAD[pick(fz, 6)];
}

static const Var *random_var(Fuzz *fz, char kind)
{
    int idx[MAX_VARS], n = 0;
    for (int i = 0; i < fz->n; ++i)
        if (fz->v[i].kind == kind) idx[n++] = i;
    return n ? &fz->v[idx[pick(fz, n)]] : NULL;
}

static void set_var(Fuzz *fz, fmi2Component c, const Var *v, double value)
{
    const Api *a = &fz->api;
    if (v->type == 'R') { CALL(a->set_real, "fmi2SetReal", c, &v->vr, 1, &value); return; }
    if (v->type == 'I') {
        fmi2Integer i = isfinite(value) && fabs(value) < 1e9 ? (fmi2Integer)value : -7;
        CALL(a->set_int, "fmi2SetInteger", c, &v->vr, 1, &i);
        return;
    }
    fmi2Boolean b = value != 0.0;
    CALL(a->set_bool, "fmi2SetBoolean", c, &v->vr, 1, &b);
}

static void set_parameters(Fuzz *fz, fmi2Component c)
{
    for (int i = 0; i < fz->n; ++i) {
        const Var *v = &fz->v[i];
        if (v->kind != 'P') continue;
        const int r = pick(fz, 40);
        if (r == 0) set_var(fz, c, v, hostile(fz));
        else if (r == 1) set_var(fz, c, v, -v->start - 1.0);
        else if (r < 8) set_var(fz, c, v, v->start);
    }
}

static void set_inputs(Fuzz *fz, fmi2Component c, int allow_hostile)
{
    for (int i = 0; i < fz->n; ++i) {
        const Var *v = &fz->v[i];
        if (v->kind != 'U') continue;
        const double legal = v->start + 0.01 * (unit(fz) - 0.5) * (fabs(v->start) + 1.0);
        const double value = allow_hostile && pick(fz, 25) == 0 ? hostile(fz) : legal;
        if (getenv("FUZZ_TRACE") && value != legal) fprintf(stderr, "input %u = %g\n", v->vr, value);
        set_var(fz, c, v, value);
    }
}

static void get_outputs(Fuzz *fz, fmi2Component c, double *y, int *ny)
{
    const Api *a = &fz->api;
    *ny = 0;
    for (int i = 0; i < fz->n; ++i) {
        const Var *v = &fz->v[i];
        if (v->kind != 'Y' || v->type != 'R') continue;
        double d = 0.0;
        if (CALL(a->get_real, "fmi2GetReal", c, &v->vr, 1, &d) != fmi2OK) d = NAN;
        y[(*ny)++] = d;
    }
}

/* ---------------------------------------------------------------- FMU states */
typedef struct { fmi2FMUstate s[MAX_STATES]; int n; } States;

static fmi2Component new_instance(Fuzz *fz, const char *guid)
{
    ARM("fmi2Instantiate");
    fmi2Component c = fz->api.instantiate("fuzz", fmi2CoSimulation, guid, "file:///", &CALLBACKS, fmi2False, fmi2False);
    DISARM();
    return c;
}

/* a serialized copy of st (malloc'd, exactly its size: ASan sees any overread) or NULL */
static unsigned char *serialized(Fuzz *fz, fmi2Component c, fmi2FMUstate st, size_t *n)
{
    const Api *a = &fz->api;
    size_t sz = 0;
    if (CALL(a->ser_size, "fmi2SerializedFMUstateSize", c, st, &sz) != fmi2OK || sz == 0 || sz > (1u << 24)) return NULL;
    unsigned char *b = malloc(sz);
    if (!b || CALL(a->serialize, "fmi2SerializeFMUstate", c, st, (fmi2Byte *)b, sz) != fmi2OK) { free(b); return NULL; }
    *n = sz;
    return b;
}

/* an altered copy of a serialized state: a flipped bit, truncated, or another model's; refused */
static void try_altered(Fuzz *fz, fmi2Component c, const unsigned char *b, size_t n)
{
    const Api *a = &fz->api;
    const int kind = pick(fz, 3);
    const unsigned char *src = kind == 2 && fz->foreign ? fz->foreign : b;
    size_t m = kind == 2 && fz->foreign ? fz->n_foreign : n;
    if (kind == 1) m = (size_t)pick(fz, (int)n);
    unsigned char *bad = malloc(m ? m : 1);
    memcpy(bad, src, m);
    if (kind == 0) bad[pick(fz, (int)m)] ^= (unsigned char)(1u << pick(fz, 8));
    if (kind == 2 && !fz->foreign) bad[0] ^= 1;
    fmi2FMUstate st = NULL;
    if (CALL(a->deserialize, "fmi2DeSerializeFMUstate (altered)", c, (fmi2Byte *)bad, m, &st) <= fmi2Warning) {
        fail(fz, "an altered state (%s, %lu bytes) was accepted", kind == 0 ? "a flipped bit" : kind == 1 ?
             "truncated" : "another model's", (unsigned long)m);
        CALL(a->free_state, "fmi2FreeFMUstate", c, &st);
    }
    free(bad);
}

/* serialize a held state, deserialize it (must work), restore it sometimes; then an altered copy */
static void round_trip(Fuzz *fz, fmi2Component c, fmi2FMUstate st)
{
    const Api *a = &fz->api;
    size_t n = 0;
    unsigned char *b = serialized(fz, c, st, &n);
    if (!b) return;
    fmi2FMUstate back = NULL;
    if (CALL(a->deserialize, "fmi2DeSerializeFMUstate", c, (fmi2Byte *)b, n, &back) != fmi2OK)
        fail(fz, "a state this FMU serialized was refused");
    else {
        if (pick(fz, 2)) CALL(a->set_state, "fmi2SetFMUstate (deserialized)", c, back);
        CALL(a->free_state, "fmi2FreeFMUstate", c, &back);
    }
    try_altered(fz, c, b, n);
    free(b);
}

/* a second instance restores c's state: the same step must give the same outputs, bit for bit */
static void other_instance(Fuzz *fz, fmi2Component c, double t)
{
    const Api *a = &fz->api;
    fmi2FMUstate st = NULL;
    if (CALL(a->get_state, "fmi2GetFMUstate", c, &st) != fmi2OK) return;
    fmi2Component d = new_instance(fz, fz->guid);
    if (!d) { fail(fz, "fmi2Instantiate failed"); return; }
    CALL(a->setup, "fmi2SetupExperiment", d, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    CALL(a->enter, "fmi2EnterInitializationMode", d);
    CALL(a->exit_init, "fmi2ExitInitializationMode", d);
    if (CALL(a->set_state, "fmi2SetFMUstate (other instance)", d, st) != fmi2OK) {
        /* with other parameters (a switch: another integrator dimension) refusing is right */
        if (!fz->params_set) fail(fz, "a state of another instance of this model was refused");
    } else {
        static double y1[MAX_VARS], y2[MAX_VARS];
        int n1, n2;
        const int r1 = CALL(a->do_step, "fmi2DoStep", c, t, 2.5e-4, fmi2True);
        const int r2 = CALL(a->do_step, "fmi2DoStep (other instance)", d, t, 2.5e-4, fmi2True);
        get_outputs(fz, c, y1, &n1);
        get_outputs(fz, d, y2, &n2);
        /* OK and Warning alike: a plausibility warning is given once per instance (not state) */
        if (fz->params_set) { /* a restore keeps the live core's parameters: no comparison */ }
        else if ((r1 <= fmi2Warning) != (r2 <= fmi2Warning) || n1 != n2
            || (r1 <= fmi2Warning && memcmp(y1, y2, (size_t)n1 * sizeof *y1) != 0))
            fail(fz, "the other instance continued differently after fmi2SetFMUstate (%d, %d)", r1, r2);
    }
    CALL(a->free_state, "fmi2FreeFMUstate", c, &st);
    ARM("fmi2FreeInstance");
    a->free_instance(d);
    DISARM();
}

static void state_op(Fuzz *fz, fmi2Component c, States *h, double t)
{
    const Api *a = &fz->api;
    const int op = pick(fz, 5), i = h->n ? pick(fz, h->n) : 0;
    if (op == 0 && h->n < MAX_STATES) {
        fmi2FMUstate st = NULL;
        if (CALL(a->get_state, "fmi2GetFMUstate", c, &st) == fmi2OK) h->s[h->n++] = st;
    } else if (op == 1 && h->n) {
        CALL(a->set_state, "fmi2SetFMUstate", c, h->s[i]);
    } else if (op == 2 && h->n) {
        CALL(a->free_state, "fmi2FreeFMUstate", c, &h->s[i]);
        h->s[i] = h->s[--h->n];
    } else if (op == 3 && h->n) {
        round_trip(fz, c, h->s[i]);
    } else if (op == 4) {
        other_instance(fz, c, t);
    }
}

/* --------------------------------------------------------------- sequences */
static void initialise(Fuzz *fz, fmi2Component c, double *t)
{
    const Api *a = &fz->api;
    *t = pick(fz, 3) ? 0.0 : 10.0 * unit(fz);
    const int bad = pick(fz, 12) == 0;
    if (bad) *t = hostile(fz);
    const int rc = CALL(a->setup, "fmi2SetupExperiment", c, fmi2False, 0.0, *t, pick(fz, 2), *t + 1.0);
    if (!isfinite(*t) && rc <= fmi2Warning) fail(fz, "fmi2SetupExperiment accepted startTime = %g", *t);
    if (pick(fz, 20) == 0) CALL(a->exit_init, "fmi2ExitInitializationMode (wrong state)", c);
    CALL(a->enter, "fmi2EnterInitializationMode", c);
    if (pick(fz, 3) == 0) set_inputs(fz, c, fz->hostile_steps);
    CALL(a->exit_init, "fmi2ExitInitializationMode", c);
}

static void step_op(Fuzz *fz, fmi2Component c, double *t)
{
    const Api *a = &fz->api;
    int must_fail = 0;
    double h = step_size(fz, &must_fail), tc = *t;
    if (fz->hostile_steps && pick(fz, 30) == 0) { tc = pick(fz, 2) ? NAN : INFINITY; must_fail = 1; }
    if (pick(fz, 2)) set_inputs(fz, c, fz->hostile_steps);
    if (getenv("FUZZ_TRACE")) fprintf(stderr, "doStep(%.17g, %.17g)\n", tc, h);
    const int rc = CALL(a->do_step, "fmi2DoStep", c, tc, h, fmi2True);
    if (must_fail && rc <= fmi2Warning) fail(fz, "fmi2DoStep(t = %g, h = %g) was accepted", tc, h);
    if (must_fail && rc > fmi2Warning) fz->refused++;
    if (rc <= fmi2Warning) { *t += h; fz->steps_ok++; }
    else if (pick(fz, 2)) { CALL(a->reset, "fmi2Reset", c); initialise(fz, c, t); }   /* an importer's recovery */
}

static void misc_op(Fuzz *fz, fmi2Component c, double *t)
{
    const Api *a = &fz->api;
    const int op = pick(fz, 7);
    if (op == 0) { CALL(a->reset, "fmi2Reset", c); initialise(fz, c, t); }
    else if (op == 1 && pick(fz, 3) == 0) CALL(a->terminate, "fmi2Terminate", c);
    else if (op == 2) CALL(a->enter, "fmi2EnterInitializationMode (wrong state)", c);
    else if (op == 3) CALL(a->setup, "fmi2SetupExperiment (wrong state)", c, fmi2False, 0.0, hostile(fz), fmi2False, 0.0);
    else if (op == 4) {
        fmi2ValueReference vr = (fmi2ValueReference)pick(fz, fz->n + 3);
        fmi2Integer i = 0;
        fmi2Boolean b = 0;
        CALL(a->get_int, "fmi2GetInteger", c, &vr, 1, &i);
        CALL(a->get_bool, "fmi2GetBoolean", c, &vr, 1, &b);
    } else if (op == 5) {
        const Var *v = random_var(fz, 'P');
        if (v) set_var(fz, c, v, pick(fz, 2) ? v->start : hostile(fz));   /* fixed after initialisation */
        fz->params_set = 1;   /* after Reset it is not */
    } else {
        fmi2ValueReference vr = 4000000000u;
        double d = 0.0;
        CALL(a->get_real, "fmi2GetReal (unknown vr)", c, &vr, 1, &d);
    }
}

static void sequence(Fuzz *fz, long k)
{
    const Api *a = &fz->api;
    (void)k;
    if (pick(fz, 25) == 0 && new_instance(fz, "{not-this-fmu}")) fail(fz, "a wrong GUID was accepted");
    fmi2Component c = new_instance(fz, fz->guid);
    if (!c) { fail(fz, "fmi2Instantiate failed"); return; }
    fz->params_set = pick(fz, 4) == 0;
    fz->hostile_steps = pick(fz, 3) == 0;
    if (fz->params_set) set_parameters(fz, c);
    double t = 0.0, y[MAX_VARS];
    int ny;
    initialise(fz, c, &t);
    States held = {{0}, 0};
    const int n_ops = 10 + pick(fz, 50);
    for (int i = 0; i < n_ops; ++i) {
        const int r = pick(fz, 20);
        if (r < 12) step_op(fz, c, &t);
        else if (r < 14) get_outputs(fz, c, y, &ny);
        else if (r < 19) state_op(fz, c, &held, t);
        else misc_op(fz, c, &t);
    }
    if (pick(fz, 2))   /* else FreeInstance frees them (FMI 2.0; LeakSanitizer checks) */
        while (held.n) CALL(a->free_state, "fmi2FreeFMUstate", c, &held.s[--held.n]);
    ARM("fmi2FreeInstance");
    a->free_instance(c);
    DISARM();
}

/* a serialized state of this model into path (another model's run gets it as its foreign state) */
static void dump_state(Fuzz *fz, const char *path)
{
    const Api *a = &fz->api;
    fmi2Component c = new_instance(fz, fz->guid);
    if (!c) return;
    CALL(a->setup, "fmi2SetupExperiment", c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    CALL(a->enter, "fmi2EnterInitializationMode", c);
    CALL(a->exit_init, "fmi2ExitInitializationMode", c);
    CALL(a->do_step, "fmi2DoStep", c, 0.0, 1e-3, fmi2True);
    fmi2FMUstate st = NULL;
    size_t n = 0;
    unsigned char *b = CALL(a->get_state, "fmi2GetFMUstate", c, &st) == fmi2OK ? serialized(fz, c, st, &n) : NULL;
    FILE *f = b ? fopen(path, "wb") : NULL;
    if (f) { fwrite(b, 1, n, f); fclose(f); }
    free(b);
    ARM("fmi2FreeInstance");
    a->free_instance(c);   /* frees st too */
    DISARM();
}

static int read_spec(Fuzz *fz, const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    char kind, type;
    unsigned vr;
    double start;
    char line[256];
    while (fgets(line, sizeof line, f) && fz->n < MAX_VARS) {
        Var *v = &fz->v[fz->n];
        if (sscanf(line, "P %u %c %lf", &vr, &type, &start) == 3) { kind = 'P'; }
        else if (sscanf(line, "U %u %lf", &vr, &start) == 2) { kind = 'U'; type = 'R'; }
        else if (sscanf(line, "Y %u %c", &vr, &type) == 2) { kind = 'Y'; start = 0.0; }
        else continue;
        v->kind = kind; v->type = type; v->vr = vr; v->start = start;
        fz->n++;
    }
    fclose(f);
    return 1;
}

static unsigned char *read_file(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    unsigned char *b = malloc(1 << 20);
    *n = b ? fread(b, 1, 1 << 20, f) : 0;
    fclose(f);
    return b;
}

int main(int argc, char **argv)
{
    if (argc < 7) { fprintf(stderr, "usage: fuzz_host binary guid spec seed max_seq budget_s [foreign [dump]]\n"); return 2; }
    static Fuzz fuzz;
    Fuzz *fz = &fuzz;
    signal(SIGALRM, on_alarm);
    if (!load(argv[1], &fz->api) || !read_spec(fz, argv[3])) return 2;
    fz->guid = argv[2];
    fz->rng = strtoull(argv[4], NULL, 10) * 0x9E3779B97F4A7C15ull + 1;
    const long max_seq = strtol(argv[5], NULL, 10);
    const double budget = strtod(argv[6], NULL);
    if (argc > 7) fz->foreign = read_file(argv[7], &fz->n_foreign);
    struct timespec t0, now;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    long n = 0;
    for (; n < max_seq && !fz->failed; ++n) {
        sequence(fz, n);
        clock_gettime(CLOCK_MONOTONIC, &now);
        if ((double)(now.tv_sec - t0.tv_sec) + 1e-9 * (double)(now.tv_nsec - t0.tv_nsec) > budget) { ++n; break; }
    }
    if (argc > 8 && !fz->failed) dump_state(fz, argv[8]);
    printf("SEQUENCES %ld CALLS %ld STEPS_OK %ld REFUSED %ld MAX_CALL_MS %.0f\n", n, fz->calls, fz->steps_ok,
           fz->refused, 1e3 * fz->max_call);
    fprintf(stderr, "slowest call: %s\n", fz->slowest ? fz->slowest : "-");
    free(fz->foreign);
    return fz->failed ? 1 : 0;
}
