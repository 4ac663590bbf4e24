/*
 * fmi2_shim.c -- the FMI 2.0 entry points of every hydroleg FMU.
 *
 * pythonfmu's wrapper can only answer fmi2OK, fmi2Discard (do_step returned
 * False) or fmi2Fatal (a Python exception, which also destroys the Python
 * instance).  FMI wants fmi2Error for a bad parameter or input, with the
 * instance still alive.  This shim is the binary the importer loads
 * (binaries/<platform>/<Model>.so); it loads pythonfmu's library, renamed
 * <Model>_pythonfmu.so next to it, forwards every call, and watches the log
 * messages: when the slave logged a message with status >= fmi2Error during
 * a call, the call returns fmi2Error (never less).  pythonfmu forwards log
 * messages only with debug logging on, so the inner instance always has it
 * on; the shim passes warnings and errors to the importer always and the rest
 * only when the importer enabled logging.  The text is handed over already
 * formatted, with '%' doubled, so loggers that format and loggers that do not
 * (fmpy's) both show it right.
 *
 * C fast path.  After fmi2ExitInitializationMode the Python slave (fmus/
 * slave_base.py) announces its C core in a log message of category
 * "hydroleg-fastpath": the core library, the hl_core pointer, the addresses
 * of its parameter / input / output buffers and, per value reference, which
 * buffer and index holds the variable.  From then on fmi2SetReal on inputs,
 * fmi2GetReal on Real variables and fmi2DoStep go straight to the C core
 * (hl_step) without entering Python: the same memory the Python slave reads
 * and writes, so every other call (parameters, Integer/Boolean, anything the
 * map does not cover) keeps working through pythonfmu.  fmi2GetFMUstate /
 * SetFMUstate (and their serialisation) copy the buffers and the core's state
 * struct in C too while the fast path is on (end of this file).  The
 * shim drops the fast path before fmi2Terminate, fmi2Reset and
 * fmi2FreeInstance (the Python side frees or recreates the core there) and
 * when the slave announces "detach".  A failing hl_step logs
 * "<Model>: <core's error text>" with fmi2Error, exactly as the Python path.
 * HYDROLEG_NO_FASTPATH=1 in the environment of the process keeps every call
 * in Python (the slave then announces nothing).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <string.h>

#include "fmi2Functions.h"

typedef int (*hl_step_fn)(void *core, double t, double h, const double *u, double *y);
typedef const char *(*hl_last_error_fn)(const void *core);
typedef int (*hl_count_fn)(void);
typedef size_t (*hl_state_size_fn)(void);
typedef void (*hl_get_state_fn)(const void *core, void *buf);
typedef void (*hl_set_state_fn)(void *core, const void *buf);

typedef struct {
    int on;
    void *lib;                         /* dlopen handle of the core library (RTLD_NOLOAD) */
    void *core;                        /* hl_core *                                        */
    hl_step_fn step;
    hl_last_error_fn last_error;
    hl_get_state_fn get_state;         /* FMU state in C (below): NULL if the core lacks it  */
    hl_set_state_fn set_state;
    size_t np, nu, ny, ns;             /* buffer lengths, core state bytes                  */
    double *p, *u, *y;                 /* the core's buffers, owned by the Python slave     */
    size_t nvr;
    char *sec;                         /* per value reference: 'p', 'u', 'y' or 0 (not Real) */
    unsigned *idx;                     /* index into that buffer                             */
    char model[128];
} Fast;

typedef struct {
    void *inner;                       /* pythonfmu's fmi2Component */
    fmi2CallbackFunctions user;        /* the importer's callbacks  */
    fmi2CallbackFunctions mine;        /* what pythonfmu gets       */
    int error;                         /* an error was logged        */
    int user_logging;                  /* importer asked for debug logs */
    char instance[256];
    Fast fast;
} Shim;

static void *lib_handle = NULL;

#define INNER(name) ((name##TYPE *)resolve(#name))

static void *resolve(const char *name)
{
    if (!lib_handle) {
        Dl_info info;
        if (!dladdr((void *)&resolve, &info) || !info.dli_fname) return NULL;
        char path[4096];
        size_t n = strlen(info.dli_fname);
        if (n < 3 || n + 16 > sizeof path) return NULL;
        memcpy(path, info.dli_fname, n - 3); /* strip ".so" */
        strcpy(path + n - 3, "_pythonfmu.so");
        /* never unloaded: pythonfmu's library owns the embedded interpreter
         * state and must outlive every Python object it created */
        lib_handle = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
        if (!lib_handle) return NULL;
    }
    return dlsym(lib_handle, name);
}

static void fast_detach(Shim *s)
{
    Fast *f = &s->fast;
    if (f->lib) dlclose(f->lib);
    free(f->sec);
    free(f->idx);
    memset(f, 0, sizeof *f);
}

/* "attach lib=<path>\ncore=<hex> p=<hex> u=<hex> y=<hex> model=<name> map=<s><i>,<s><i>,..." */
static void fast_attach(Shim *s, const char *msg)
{
    fast_detach(s);
    Fast *f = &s->fast;
    const char *lib = strstr(msg, "lib="), *nl = strchr(msg, '\n');
    const char *core = strstr(msg, "core="), *pp = strstr(msg, " p="), *up = strstr(msg, " u=");
    const char *yp = strstr(msg, " y="), *model = strstr(msg, " model="), *map = strstr(msg, " map=");
    if (!lib || !nl || !core || !pp || !up || !yp || !model || !map || nl < lib) return;
    char path[4096];
    size_t n = (size_t)(nl - lib - 4);
    if (n >= sizeof path) return;
    memcpy(path, lib + 4, n);
    path[n] = '\0';
    void *h = dlopen(path, RTLD_NOW | RTLD_NOLOAD);   /* the library the slave already loaded */
    if (!h) return;
    hl_step_fn step = (hl_step_fn)dlsym(h, "hl_step");
    hl_last_error_fn err = (hl_last_error_fn)dlsym(h, "hl_last_error");
    if (!step || !err) { dlclose(h); return; }
    hl_count_fn num_p = (hl_count_fn)dlsym(h, "hl_num_params");
    hl_count_fn num_u = (hl_count_fn)dlsym(h, "hl_num_inputs");
    hl_count_fn num_y = (hl_count_fn)dlsym(h, "hl_num_outputs");
    hl_state_size_fn ssz = (hl_state_size_fn)dlsym(h, "hl_state_size");
    f->get_state = (hl_get_state_fn)dlsym(h, "hl_get_state");
    f->set_state = (hl_set_state_fn)dlsym(h, "hl_set_state");
    if (num_p && num_u && num_y && ssz && f->get_state && f->set_state) {
        f->np = (size_t)num_p();
        f->nu = (size_t)num_u();
        f->ny = (size_t)num_y();
        f->ns = ssz();
    } else {
        f->get_state = NULL;
        f->set_state = NULL;
    }
    size_t nvr = 1;
    for (const char *q = map + 5; *q && *q != ' '; ++q) nvr += (*q == ',');
    char *sec = calloc(nvr, 1);
    unsigned *idx = calloc(nvr, sizeof *idx);
    if (!sec || !idx) { free(sec); free(idx); dlclose(h); return; }
    const char *q = map + 5;
    for (size_t vr = 0; vr < nvr; ++vr) {
        char c = *q;
        if (c == 'p' || c == 'u' || c == 'y') {
            char *end;
            unsigned long i = strtoul(q + 1, &end, 10);
            sec[vr] = c;
            idx[vr] = (unsigned)i;
            q = end;
        } else if (c == '-') {
            ++q;
        } else {   /* malformed: no fast path */
            free(sec); free(idx); dlclose(h); return;
        }
        if (*q == ',') ++q;
    }
    sscanf(model + 7, "%127s", f->model);
    f->lib = h;
    f->step = step;
    f->last_error = err;
    f->core = (void *)(uintptr_t)strtoull(core + 5, NULL, 16);
    f->p = (double *)(uintptr_t)strtoull(pp + 3, NULL, 16);
    f->u = (double *)(uintptr_t)strtoull(up + 3, NULL, 16);
    f->y = (double *)(uintptr_t)strtoull(yp + 3, NULL, 16);
    f->nvr = nvr;
    f->sec = sec;
    f->idx = idx;
    f->on = f->core && f->p && f->u && f->y;
}

static void forward_log(Shim *s, fmi2String instance, fmi2Status status, fmi2String category, const char *buf)
{
    if (status >= fmi2Error) s->error = 1;
    if (!s->user.logger || (status < fmi2Warning && !s->user_logging)) return;
    char esc[4096];
    size_t j = 0;
    for (size_t i = 0; buf[i] && j + 2 < sizeof esc; ++i) {
        if (buf[i] == '%') esc[j++] = '%';
        esc[j++] = buf[i];
    }
    esc[j] = '\0';
    s->user.logger(s->user.componentEnvironment, instance, status, category, esc);
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    char buf[8192];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    if (category && strcmp(category, "hydroleg-fastpath") == 0) {
        if (strncmp(buf, "attach ", 7) == 0) fast_attach(s, buf + 7);
        else fast_detach(s);
        return;
    }
    forward_log(s, instance, status, category, buf);
}

static fmi2Status result(Shim *s, fmi2Status st)
{
    if (s->error && st < fmi2Error) return fmi2Error;
    return st;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    fmi2InstantiateTYPE *f = INNER(fmi2Instantiate);
    if (!f) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Fatal, "logStatusFatal",
                              "cannot load the pythonfmu library next to this FMU's binary: %s", dlerror());
        return NULL;
    }
    if (!functions) return NULL;
    Shim *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->user = *functions;
    s->mine = *functions;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->user_logging = loggingOn;
    snprintf(s->instance, sizeof s->instance, "%s", name ? name : "");
    s->inner = f(name, type, guid, resources, &s->mine, visible, fmi2True);
    if (!s->inner) { free(s); return NULL; }
    return s;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    Shim *s = c;
    fast_detach(s);
    fmi2FreeInstanceTYPE *f = INNER(fmi2FreeInstance);
    if (f) f(s->inner);
    free(s);
}

/* Forwarders: each one clears nothing, calls pythonfmu, maps the status. */
#define FWD(name, params, args)                                  \
    fmi2Status name params                                       \
    {                                                            \
        if (!c) return fmi2Error;                                \
        Shim *s = c;                                             \
        name##TYPE *f = INNER(name);                             \
        if (!f) return fmi2Error;                                \
        return result(s, f args);                                \
    }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    if (!c) return fmi2Error;
    Shim *s = c;
    s->user_logging = on;
    (void)n; (void)cat;  /* the inner instance keeps logging everything; the shim filters */
    return s->error ? fmi2Error : fmi2OK;
}
FWD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1), (s->inner, td, tol, t0, sd, t1))
FWD(fmi2EnterInitializationMode, (fmi2Component c), (s->inner))
FWD(fmi2ExitInitializationMode, (fmi2Component c), (s->inner))
/* fmi2Terminate: below (C fast path) */
/* fmi2GetReal: below (C fast path) */
FWD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (s->inner, vr, n, v))
FWD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (s->inner, vr, n, v))
FWD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (s->inner, vr, n, v))
/* fmi2SetReal: below (C fast path) */
FWD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (s->inner, vr, n, v))
FWD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (s->inner, vr, n, v))
FWD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (s->inner, vr, n, v))
/* fmi2GetFMUstate ... fmi2DeSerializeFMUstate: below (C fast path) */
FWD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]), (s->inner, u, nu, k, nk, dk, du))
FWD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]), (s->inner, vr, n, o, v))
FWD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]), (s->inner, vr, n, o, v))
/* fmi2DoStep: below (C fast path) */
FWD(fmi2CancelStep, (fmi2Component c), (s->inner))
FWD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (s->inner, k, v))
FWD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (s->inner, k, v))
FWD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (s->inner, k, v))
FWD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (s->inner, k, v))
FWD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (s->inner, k, v))

fmi2Status fmi2Reset(fmi2Component c)
{
    if (!c) return fmi2Error;
    Shim *s = c;
    fast_detach(s);
    fmi2ResetTYPE *f = INNER(fmi2Reset);
    if (!f) return fmi2Error;
    s->error = 0;
    return result(s, f(s->inner));
}

/* ------------------------------------------------------------ C fast path */
/* every vr is in the map and, with want != 0, in that buffer ('u') */
static int fast_covers(const Fast *fp, const fmi2ValueReference vr[], size_t n, char want)
{
    for (size_t i = 0; i < n; ++i)
        if (vr[i] >= fp->nvr || !fp->sec[vr[i]] || (want && fp->sec[vr[i]] != want)) return 0;
    return 1;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    if (!c) return fmi2Error;
    Shim *s = c;
    fast_detach(s);   /* the slave frees its core now */
    fmi2TerminateTYPE *f = INNER(fmi2Terminate);
    if (!f) return fmi2Error;
    return result(s, f(s->inner));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    if (!c) return fmi2Error;
    Shim *s = c;
    Fast *fp = &s->fast;
    if (fp->on && fast_covers(fp, vr, n, 'u')) {   /* inputs only: into the core's input buffer */
        for (size_t i = 0; i < n; ++i) fp->u[fp->idx[vr[i]]] = v[i];
        return s->error ? fmi2Error : fmi2OK;
    }
    fmi2SetRealTYPE *f = INNER(fmi2SetReal);
    if (!f) return fmi2Error;
    return result(s, f(s->inner, vr, n, v));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    if (!c) return fmi2Error;
    Shim *s = c;
    Fast *fp = &s->fast;
    if (fp->on && fast_covers(fp, vr, n, 0)) {
        for (size_t i = 0; i < n; ++i) {
            const unsigned k = fp->idx[vr[i]];
            const char sec = fp->sec[vr[i]];
            v[i] = sec == 'y' ? fp->y[k] : (sec == 'u' ? fp->u[k] : fp->p[k]);
        }
        return s->error ? fmi2Error : fmi2OK;
    }
    fmi2GetRealTYPE *f = INNER(fmi2GetReal);
    if (!f) return fmi2Error;
    return result(s, f(s->inner, vr, n, v));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean nsp)
{
    if (!c) return fmi2Error;
    Shim *s = c;
    Fast *fp = &s->fast;
    if (fp->on) {
        if (s->error) return fmi2Error;
        if (fp->step(fp->core, t, h, fp->u, fp->y) == 0) return fmi2OK;
        char msg[1024];
        snprintf(msg, sizeof msg, "%s: %s", fp->model, fp->last_error(fp->core));
        forward_log(s, s->instance, fmi2Error, "logStatusError", msg);
        return fmi2Error;
    }
    fmi2DoStepTYPE *f = INNER(fmi2DoStep);
    if (!f) return fmi2Error;
    return result(s, f(s->inner, t, h, nsp));
}

/* ------------------------------------------------------- FMU state in C
 * While the fast path is on (and no error was logged), the Python slave's
 * FMU state is exactly its parameter, input and output buffers plus the
 * core's state struct (fmus/slave_base.py _get_fmu_state, with
 * initialised = true, failed = false): the shim copies those itself.  Every
 * state the importer holds is a ShimState: either such a copy (fast = 1) or
 * a wrapper of pythonfmu's own state (fast = 0, taken before the fast path
 * was on, or with it off).  A copy restores only while the fast path is on
 * (not after fmi2Reset / fmi2Terminate: fmi2Error with a log line).
 * Serialized: a copy as "HLFS" + sizes + the bytes, pythonfmu's as its own. */
#define SHIM_STATE_MAGIC 0x53464c48u   /* "HLFS" */

typedef struct {
    uint32_t magic;
    int fast;
    void *inner;                       /* pythonfmu's fmi2FMUstate (fast = 0) */
    size_t np, nu, ny, ns;             /* what the copy holds (fast = 1)      */
    unsigned char data[];              /* p, u, y (doubles), core state       */
} ShimState;

static size_t state_bytes(size_t np, size_t nu, size_t ny, size_t ns)
{
    return (np + nu + ny) * sizeof(double) + ns;
}

static int fast_state_ok(const Shim *s)
{
    return s->fast.on && s->fast.get_state && !s->error;
}

static fmi2Status free_inner(Shim *s, ShimState *ss)
{
    if (ss->fast || !ss->inner) return fmi2OK;
    fmi2FreeFMUstateTYPE *f = INNER(fmi2FreeFMUstate);
    if (!f) return fmi2Error;
    fmi2FMUstate in = ss->inner;
    ss->inner = NULL;
    return result(s, f(s->inner, &in));
}

static ShimState *own_state(fmi2FMUstate st)
{
    ShimState *ss = st;
    return ss && ss->magic == SHIM_STATE_MAGIC ? ss : NULL;
}

static void state_error(Shim *s, const char *msg)
{
    forward_log(s, s->instance, fmi2Error, "logStatusError", msg);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    if (!c || !st) return fmi2Error;
    Shim *s = c;
    Fast *f = &s->fast;
    ShimState *old = own_state(*st);
    if (*st && !old) { state_error(s, "fmi2GetFMUstate: the state to overwrite is not one of this FMU's"); return fmi2Error; }
    if (fast_state_ok(s)) {
        const size_t bytes = state_bytes(f->np, f->nu, f->ny, f->ns);
        ShimState *ss = old;
        if (!(ss && ss->fast && ss->np == f->np && ss->nu == f->nu && ss->ny == f->ny && ss->ns == f->ns)) {
            if (ss) { if (free_inner(s, ss) != fmi2OK) return fmi2Error; free(ss); *st = NULL; }
            ss = malloc(sizeof *ss + bytes);
            if (!ss) { state_error(s, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
            ss->magic = SHIM_STATE_MAGIC;
            ss->fast = 1;
            ss->inner = NULL;
            ss->np = f->np; ss->nu = f->nu; ss->ny = f->ny; ss->ns = f->ns;
        }
        unsigned char *d = ss->data;
        memcpy(d, f->p, f->np * sizeof(double)); d += f->np * sizeof(double);
        memcpy(d, f->u, f->nu * sizeof(double)); d += f->nu * sizeof(double);
        memcpy(d, f->y, f->ny * sizeof(double)); d += f->ny * sizeof(double);
        f->get_state(f->core, d);
        *st = ss;
        return fmi2OK;
    }
    fmi2GetFMUstateTYPE *g = INNER(fmi2GetFMUstate);
    if (!g) return fmi2Error;
    ShimState *ss = old;
    if (ss && ss->fast) { free(ss); *st = NULL; ss = NULL; }
    if (!ss) {
        ss = calloc(1, sizeof *ss);
        if (!ss) { state_error(s, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
        ss->magic = SHIM_STATE_MAGIC;
    }
    fmi2Status r = result(s, g(s->inner, &ss->inner));
    if (r > fmi2Warning && !ss->inner) {
        if (ss == old) *st = NULL;
        free(ss);
        return r;
    }
    *st = ss;
    return r;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st)
{
    if (!c) return fmi2Error;
    Shim *s = c;
    Fast *f = &s->fast;
    ShimState *ss = own_state(st);
    if (!ss) { state_error(s, "fmi2SetFMUstate: not a state of this FMU"); return fmi2Error; }
    if (ss->fast) {
        if (!fast_state_ok(s) || ss->np != f->np || ss->nu != f->nu || ss->ny != f->ny || ss->ns != f->ns) {
            if (!s->error)
                state_error(s, "fmi2SetFMUstate: this state was taken while the FMU was initialised; "
                               "it cannot be restored after fmi2Reset or fmi2Terminate");
            return fmi2Error;
        }
        const unsigned char *d = ss->data;
        memcpy(f->p, d, f->np * sizeof(double)); d += f->np * sizeof(double);
        memcpy(f->u, d, f->nu * sizeof(double)); d += f->nu * sizeof(double);
        memcpy(f->y, d, f->ny * sizeof(double)); d += f->ny * sizeof(double);
        f->set_state(f->core, d);
        return fmi2OK;
    }
    fmi2SetFMUstateTYPE *g = INNER(fmi2SetFMUstate);
    if (!g) return fmi2Error;
    return result(s, g(s->inner, ss->inner));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    if (!c || !st) return fmi2Error;
    Shim *s = c;
    if (!*st) return fmi2OK;
    ShimState *ss = own_state(*st);
    if (!ss) { state_error(s, "fmi2FreeFMUstate: not a state of this FMU"); return fmi2Error; }
    fmi2Status r = free_inner(s, ss);
    ss->magic = 0;
    free(ss);
    *st = NULL;
    return r;
}

/* serialized copy: "HLFS", then np, nu, ny, ns as uint64, then the bytes */
#define SER_HEADER (4 + 4 * 8)

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n)
{
    if (!c || !n) return fmi2Error;
    Shim *s = c;
    ShimState *ss = own_state(st);
    if (!ss) { state_error(s, "fmi2SerializedFMUstateSize: not a state of this FMU"); return fmi2Error; }
    if (ss->fast) { *n = SER_HEADER + state_bytes(ss->np, ss->nu, ss->ny, ss->ns); return fmi2OK; }
    fmi2SerializedFMUstateSizeTYPE *g = INNER(fmi2SerializedFMUstateSize);
    if (!g) return fmi2Error;
    return result(s, g(s->inner, ss->inner, n));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n)
{
    if (!c || !b) return fmi2Error;
    Shim *s = c;
    ShimState *ss = own_state(st);
    if (!ss) { state_error(s, "fmi2SerializeFMUstate: not a state of this FMU"); return fmi2Error; }
    if (ss->fast) {
        const size_t bytes = state_bytes(ss->np, ss->nu, ss->ny, ss->ns);
        if (n < SER_HEADER + bytes) { state_error(s, "fmi2SerializeFMUstate: buffer too small"); return fmi2Error; }
        const uint32_t m = SHIM_STATE_MAGIC;
        const uint64_t sz[4] = {ss->np, ss->nu, ss->ny, ss->ns};
        memcpy(b, &m, 4);
        memcpy(b + 4, sz, sizeof sz);
        memcpy(b + SER_HEADER, ss->data, bytes);
        return fmi2OK;
    }
    fmi2SerializeFMUstateTYPE *g = INNER(fmi2SerializeFMUstate);
    if (!g) return fmi2Error;
    return result(s, g(s->inner, ss->inner, b, n));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st)
{
    if (!c || !b || !st) return fmi2Error;
    Shim *s = c;
    uint32_t m = 0;   /* a new state: whatever *st held stays the importer's to free */
    if (n >= 4) memcpy(&m, b, 4);
    if (m == SHIM_STATE_MAGIC) {
        uint64_t sz[4];
        if (n < SER_HEADER) { state_error(s, "fmi2DeSerializeFMUstate: truncated state"); return fmi2Error; }
        memcpy(sz, b + 4, sizeof sz);
        const size_t bytes = state_bytes(sz[0], sz[1], sz[2], sz[3]);
        if (sz[0] > (1u << 20) || sz[1] > (1u << 20) || sz[2] > (1u << 20) || sz[3] > (1u << 28)
            || n != SER_HEADER + bytes) {
            state_error(s, "fmi2DeSerializeFMUstate: malformed state (sizes do not match its length)");
            return fmi2Error;
        }
        ShimState *ss = malloc(sizeof *ss + bytes);
        if (!ss) { state_error(s, "fmi2DeSerializeFMUstate: out of memory"); return fmi2Error; }
        ss->magic = SHIM_STATE_MAGIC;
        ss->fast = 1;
        ss->inner = NULL;
        ss->np = sz[0]; ss->nu = sz[1]; ss->ny = sz[2]; ss->ns = sz[3];
        memcpy(ss->data, b + SER_HEADER, bytes);
        *st = ss;
        return fmi2OK;
    }
    fmi2DeSerializeFMUstateTYPE *g = INNER(fmi2DeSerializeFMUstate);
    if (!g) return fmi2Error;
    ShimState *ss = calloc(1, sizeof *ss);
    if (!ss) { state_error(s, "fmi2DeSerializeFMUstate: out of memory"); return fmi2Error; }
    ss->magic = SHIM_STATE_MAGIC;
    fmi2Status r = result(s, g(s->inner, b, n, &ss->inner));
    if (r > fmi2Warning) { free(ss); return r; }
    *st = ss;
    return r;
}
