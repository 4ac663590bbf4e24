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
 * and writes, so every other call (parameters, FMU state, Integer/Boolean,
 * anything the map does not cover) keeps working through pythonfmu.  The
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

typedef struct {
    int on;
    void *lib;                         /* dlopen handle of the core library (RTLD_NOLOAD) */
    void *core;                        /* hl_core *                                        */
    hl_step_fn step;
    hl_last_error_fn last_error;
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
FWD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *st), (s->inner, st))
FWD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate st), (s->inner, st))
FWD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *st), (s->inner, st))
FWD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate st, size_t *n), (s->inner, st, n))
FWD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n), (s->inner, st, b, n))
FWD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st), (s->inner, b, n, st))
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
    if (fp->on) {
        size_t i = 0;
        for (; i < n; ++i)
            if (vr[i] >= fp->nvr || fp->sec[vr[i]] != 'u') break;
        if (i == n) {   /* inputs only: straight into the core's input buffer */
            for (i = 0; i < n; ++i) fp->u[fp->idx[vr[i]]] = v[i];
            return s->error ? fmi2Error : fmi2OK;
        }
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
    if (fp->on) {
        size_t i = 0;
        for (; i < n; ++i)
            if (vr[i] >= fp->nvr || !fp->sec[vr[i]]) break;
        if (i == n) {
            for (i = 0; i < n; ++i) {
                const unsigned k = fp->idx[vr[i]];
                const char sec = fp->sec[vr[i]];
                v[i] = sec == 'y' ? fp->y[k] : (sec == 'u' ? fp->u[k] : fp->p[k]);
            }
            return s->error ? fmi2Error : fmi2OK;
        }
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
