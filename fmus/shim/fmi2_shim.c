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
 * C fast path.  The Python slave (fmus/slave_base.py) owns its C core and the
 * core's parameter / input / output buffers; the shim only borrows them, on a
 * lease the slave grants and revokes by calling two functions this library
 * exports (hydroleg_shim_attach / hydroleg_shim_detach, ctypes, below).  The
 * slave grants it when it is initialised (after fmi2ExitInitializationMode,
 * or a restored state), and its one function that frees a core
 * (CCore.free) revokes it first: so the shim never holds a freed core.  The
 * lease names the core library, the hl_core pointer, the three buffers and,
 * per value reference, which buffer and index holds the variable.  Both calls
 * reach the instance whose FMI call is running on this thread (every call
 * into pythonfmu sets it: current_shim), so the slave holds no pointer to the
 * shim either.  While the lease is on, fmi2SetReal on inputs, fmi2GetReal on
 * Real variables and fmi2DoStep go straight to the C core (hl_step) without
 * entering Python: the same memory the Python slave reads and writes, so
 * every other call (parameters, Integer/Boolean, anything the map does not
 * cover) keeps working through pythonfmu.  fmi2GetFMUstate / SetFMUstate (and
 * their serialisation) copy the buffers and the core's state struct in C too
 * while the fast path is on (end of this file).  The shim also drops the
 * lease itself before fmi2Terminate, fmi2Reset and fmi2FreeInstance and after
 * a call that returned fmi2Fatal.  A failing hl_step logs
 * "<Model>: <core's error text>" with fmi2Error, exactly as the Python path.
 * HYDROLEG_NO_FASTPATH=1 in the environment of the process keeps every call
 * in Python (the slave then grants no lease).
 *
 * Process exit.  pythonfmu 0.7.0's library (kept loaded: RTLD_NODELETE below)
 * holds its interpreter state in a global std::shared_ptr and resets it from
 * an ELF destructor (finalizePythonInterpreter).  At exit() the C++ static
 * destructors (__cxa_atexit) run before the ELF destructors (_dl_fini), so
 * the reset wrote into the freed block, once per FMU library (valgrind:
 * invalid read in finalizePythonInterpreter from _dl_fini).  The shim
 * registers an exit handler right after loading the library, which runs
 * before the library's own (exit handlers run last registered first) and
 * calls finalizePythonInterpreter while the pointer is alive; the later
 * destructors then find it empty.  docs/architecture.md, "Ownership and
 * teardown".
 *
 * The fast path's FMI behaviour (get/set by value reference, doStep and its
 * error text, FMU state copies and their "HLFS" serialization) is the shared
 * C layer fmus/fmi/hl_fmi.c, the one the native FMUs are made of: the shim
 * builds an hl_fmi_instance on the slave's buffers and core ("borrowed").
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hl_fmi.h"

typedef int (*hl_count_fn)(void);

typedef struct {
    int on;
    void *lib;                         /* dlopen handle of the core library (RTLD_NOLOAD) */
    hl_fmi_core_api api;               /* resolved with dlsym; create / destroy stay Python's */
    hl_fmi_model model;                /* sizes and the vr map of the lease                 */
    hl_fmi_var *vars;                  /* per value reference: 'p', 'u', 'y' or 0 (not Real) */
    char name[128];
} Fast;

typedef struct {
    void *inner;                       /* pythonfmu's fmi2Component */
    fmi2CallbackFunctions user;        /* the importer's callbacks  */
    fmi2CallbackFunctions mine;        /* what pythonfmu gets       */
    int error;                         /* an error was logged        */
    int user_logging;                  /* importer asked for debug logs */
    char instance[256];
    Fast fast;
    hl_fmi_instance inst;              /* the fast path's instance on the slave's buffers */
} Shim;

#define SHIM_API __attribute__((visibility("default")))

static void *lib_handle = NULL;
/* the instance whose call into pythonfmu runs on this thread (NULL outside one) */
static _Thread_local Shim *current_shim = NULL;

#define INNER(name) ((name##TYPE *)resolve(#name))

typedef void (*finalize_fn)(void);

/* before pythonfmu's own exit handlers (see the top of this file) */
static void finalize_pythonfmu(void)
{
    finalize_fn f = (finalize_fn)dlsym(lib_handle, "finalizePythonInterpreter");
    if (f) f();
}

/* The libpython this FMU was built with (fmus/build.py): its path there, and its soname for
 * the same Python installed elsewhere. */
#ifndef HL_LIBPYTHON
#define HL_LIBPYTHON ""
#endif
#ifndef HL_LIBPYTHON_SONAME
#define HL_LIBPYTHON_SONAME ""
#endif

/* pythonfmu's library is not linked to libpython: it takes Python's symbols from the process.
 * A process without Python (a plain C importer) gets that libpython loaded here, global, and
 * pythonfmu starts the interpreter in it (as an LD_PRELOAD of libpython would). */
static int ensure_libpython(void)
{
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) return 1;    /* a Python process, or an embedding one */
    const char *const names[] = {HL_LIBPYTHON, HL_LIBPYTHON_SONAME};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; ++i)
        if (names[i][0] && dlopen(names[i], RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE)) return 1;
    return 0;
}

static void *resolve(const char *name)
{
    if (!lib_handle) {
        if (!ensure_libpython()) return NULL;
        Dl_info info;
        if (!dladdr((void *)&resolve, &info) || !info.dli_fname) return NULL;
        char path[4096];
        size_t n = strlen(info.dli_fname);
        if (n < 3 || n + 16 > sizeof path) return NULL;
        memcpy(path, info.dli_fname, n - 3); /* strip ".so" */
        strcpy(path + n - 3, "_pythonfmu.so");
        /* never unloaded: pythonfmu's library owns the embedded interpreter
         * state and must outlive every Python object it created; loading and
         * unloading it again and again crashes (FMPy #110) */
        lib_handle = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
        if (!lib_handle) return NULL;
        atexit(finalize_pythonfmu);
    }
    return dlsym(lib_handle, name);
}

/* around every call into pythonfmu: the slave's lease calls find their instance */
static Shim *enter(Shim *s)
{
    Shim *prev = current_shim;
    current_shim = s;
    return prev;
}

static void leave(Shim *prev)
{
    current_shim = prev;
}

/* r = call, with s as this thread's current instance during it */
#define CALL(s, r, call) do { Shim *prev_ = enter(s); (r) = (call); leave(prev_); } while (0)

static void fast_detach(Shim *s)
{
    Fast *f = &s->fast;
    if (f->lib) dlclose(f->lib);
    free(f->vars);
    memset(f, 0, sizeof *f);
    f->model.name = f->name;           /* "" */
    s->inst.model = &f->model;
    s->inst.api = &f->api;
    s->inst.core = NULL;
}

/* the core's functions; state functions only if the core has all of them */
static int resolve_core(Fast *f, void *h)
{
    hl_fmi_core_api *a = &f->api;
    a->step = (int (*)(struct hl_core *, double, double, const double *, double *))dlsym(h, "hl_step");
    a->last_error = (const char *(*)(const struct hl_core *))dlsym(h, "hl_last_error");
    if (!a->step || !a->last_error) return 0;
    hl_count_fn num_p = (hl_count_fn)dlsym(h, "hl_num_params");
    hl_count_fn num_u = (hl_count_fn)dlsym(h, "hl_num_inputs");
    hl_count_fn num_y = (hl_count_fn)dlsym(h, "hl_num_outputs");
    a->state_size = (size_t (*)(void))dlsym(h, "hl_state_size");
    a->get_state = (void (*)(const struct hl_core *, void *))dlsym(h, "hl_get_state");
    a->set_state = (void (*)(struct hl_core *, const void *))dlsym(h, "hl_set_state");
    a->check_state = (int (*)(const struct hl_core *, const void *, char *, size_t))dlsym(h, "hl_check_state");
    if (num_p && num_u && num_y && a->state_size && a->get_state && a->set_state) {
        f->model.np = (size_t)num_p();
        f->model.nu = (size_t)num_u();
        f->model.ny = (size_t)num_y();
    } else {
        a->state_size = NULL;
        a->get_state = NULL;
        a->set_state = NULL;
        a->check_state = NULL;
    }
    return 1;
}

/* the vr map: buf[vr] is 'p', 'u', 'y' (a Real in that buffer at index[vr]) or 0; NULL if malformed */
static hl_fmi_var *copy_map(size_t nvr, const char *buf, const uint32_t *index, const hl_fmi_model *m)
{
    hl_fmi_var *vars = calloc(nvr ? nvr : 1, sizeof *vars);
    if (!vars) return NULL;
    for (size_t vr = 0; vr < nvr; ++vr) {
        const char c = buf[vr];
        const size_t n = c == 'p' ? m->np : c == 'u' ? m->nu : c == 'y' ? m->ny : 0;
        if (c == 0) continue;
        if (index[vr] >= n) { free(vars); return NULL; }   /* outside its buffer, or an unknown buffer */
        vars[vr].buf = c;
        vars[vr].type = 'R';
        vars[vr].index = index[vr];
    }
    return vars;
}

/* The slave grants the lease (fmus/slave_base.py CCore.lease): its core, buffers and vr map, for
 * the instance whose call is running on this thread.  1: the fast path is on; 0: no instance's
 * call is running, or the core library lacks the count or state functions, or a map index lies
 * outside its buffer (every call then stays in Python). */
SHIM_API int hydroleg_shim_attach(const char *core_lib, const char *model, void *core, double *p, double *u,
                                  double *y, size_t nvr, const char *buf, const uint32_t *index)
{
    Shim *s = current_shim;
    if (!s || !core_lib || !model || !core || !p || !u || !y || !buf || !index) return 0;
    fast_detach(s);
    Fast *f = &s->fast;
    void *h = dlopen(core_lib, RTLD_NOW | RTLD_NOLOAD);   /* the library the slave already loaded */
    if (!h) return 0;
    hl_fmi_var *vars = NULL;
    if (!resolve_core(f, h) || !f->api.state_size || !(vars = copy_map(nvr, buf, index, &f->model))) {
        dlclose(h);
        fast_detach(s);
        return 0;
    }
    snprintf(f->name, sizeof f->name, "%s", model);
    f->lib = h;
    f->vars = vars;
    f->model.nvr = nvr;
    f->model.vars = vars;
    hl_fmi_borrow(&s->inst, &f->model, &f->api, (struct hl_core *)core, p, u, y);
    f->on = 1;
    return 1;
}

/* The slave revokes it before it frees that core (CCore.free); any other core: nothing to do. */
SHIM_API void hydroleg_shim_detach(const void *core)
{
    Shim *s = current_shim;
    if (s && s->fast.on && (const void *)s->inst.core == core) fast_detach(s);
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

/* the shared layer's messages (fast path): already formatted */
static void inst_logger(void *env, int status, const char *category, const char *msg)
{
    Shim *s = env;
    forward_log(s, s->instance, (fmi2Status)status, category, msg);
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
    forward_log(s, instance, status, category, buf);
}

/* what a call into pythonfmu returns: fmi2Error if the slave logged an error; after fmi2Fatal
 * pythonfmu may have dropped the slave, so the lease goes too */
static fmi2Status result(Shim *s, fmi2Status st)
{
    if (st == fmi2Fatal) fast_detach(s);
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
                              "cannot load the pythonfmu library next to this FMU's binary, or the libpython "
                              "it needs (%s, %s): %s", HL_LIBPYTHON, HL_LIBPYTHON_SONAME, dlerror());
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
    s->inst.log = inst_logger;         /* the shim filters by level itself (forward_log) */
    s->inst.log_env = s;
    s->inst.logging_on = 1;
    fast_detach(s);
    CALL(s, s->inner, f(name, type, guid, resources, &s->mine, visible, fmi2True));
    if (!s->inner) { free(s); return NULL; }
    return s;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    Shim *s = c;
    fast_detach(s);
    fmi2FreeInstanceTYPE *f = INNER(fmi2FreeInstance);
    if (f) {
        Shim *prev = enter(s);
        f(s->inner);
        leave(prev);
    }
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
        fmi2Status r_;                                           \
        CALL(s, r_, f args);                                     \
        return result(s, r_);                                    \
    }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    if (!c) return fmi2Error;
    Shim *s = c;
    s->user_logging = on;
    (void)n; (void)cat;  /* the inner instance keeps logging everything; the shim filters */
    return s->error ? fmi2Error : fmi2OK;
}
/* a call the shared layer's time bounds refuse (hl_fmi_setup_refusal, hl_fmi_step_refusal):
 * logged as the native FMUs log it, fmi2Error, pythonfmu not called */
static fmi2Status refuse(Shim *s, const char *what, const char *why, const char *fmt, double a, double b)
{
    char buf[512], args[160];
    snprintf(args, sizeof args, fmt, a, b);
    snprintf(buf, sizeof buf, "%s: %s refused: %s (%s)", s->fast.name[0] ? s->fast.name : s->instance, what, why, args);
    forward_log(s, s->instance, fmi2Error, "logStatusError", buf);
    return fmi2Error;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1)
{
    if (!c) return fmi2Error;
    Shim *s = c;
    const char *why = hl_fmi_setup_refusal(t0, sd, t1);
    if (why) return refuse(s, "fmi2SetupExperiment", why, "startTime = %g s, stopTime = %g s", t0, sd ? t1 : NAN);
    fmi2SetupExperimentTYPE *f = INNER(fmi2SetupExperiment);
    if (!f) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, f(s->inner, td, tol, t0, sd, t1));
    return result(s, r_);
}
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
    fmi2Status r_;
    CALL(s, r_, f(s->inner));
    return result(s, r_);
}

/* ------------------------------------------------------------ C fast path */
fmi2Status fmi2Terminate(fmi2Component c)
{
    if (!c) return fmi2Error;
    Shim *s = c;
    fast_detach(s);   /* the slave frees its core now */
    fmi2TerminateTYPE *f = INNER(fmi2Terminate);
    if (!f) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, f(s->inner));
    return result(s, r_);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    if (!c) return fmi2Error;
    Shim *s = c;
    if (s->fast.on && hl_fmi_put_inputs(&s->inst, vr, n, v))   /* inputs only: into the core's input buffer */
        return s->error ? fmi2Error : fmi2OK;
    fmi2SetRealTYPE *f = INNER(fmi2SetReal);
    if (!f) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, f(s->inner, vr, n, v));
    return result(s, r_);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    if (!c) return fmi2Error;
    Shim *s = c;
    if (s->fast.on && hl_fmi_get_reals_step(&s->inst, vr, n, v))   /* step mode: one pass */
        return s->error ? fmi2Error : fmi2OK;
    if (s->fast.on && hl_fmi_covers(&s->inst, vr, n, 0)) {
        hl_fmi_get_reals(&s->inst, vr, n, v);
        return s->error ? fmi2Error : fmi2OK;
    }
    fmi2GetRealTYPE *f = INNER(fmi2GetReal);
    if (!f) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, f(s->inner, vr, n, v));
    return result(s, r_);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean nsp)
{
    if (!c) return fmi2Error;
    Shim *s = c;
    if (s->fast.on) {   /* a failing hl_step: "<Model>: <core's text>", fmi2Error (hl_fmi.c);
                           a plausibility warning: logged, fmi2Warning */
        if (s->error) return fmi2Error;
        const int st = hl_fmi_do_step(&s->inst, t, h);
        return st == HL_FMI_OK ? fmi2OK : st == HL_FMI_WARNING ? fmi2Warning : fmi2Error;
    }
    const char *why = hl_fmi_step_refusal(t, h);   /* the fast path's bounds for the Python slave too */
    if (why) return refuse(s, "doStep", why, "currentCommunicationPoint = %.17g s, communicationStepSize = %.17g s", t, h);
    fmi2DoStepTYPE *f = INNER(fmi2DoStep);
    if (!f) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, f(s->inner, t, h, nsp));
    return result(s, r_);
}

/* ------------------------------------------------------- FMU state in C
 * While the fast path is on (and no error was logged), the Python slave's
 * FMU state is exactly its parameter, input and output buffers plus the
 * core's state struct (fmus/slave_base.py _get_fmu_state, with
 * initialised = true, failed = false): the shared layer copies those
 * (hl_fmi_state_get / _set).  Every state the importer holds is a ShimState:
 * either such a copy (fast = 1) or a wrapper of pythonfmu's own state
 * (fast = 0, taken before the fast path was on, or with it off).  A copy
 * restores only while the fast path is on (not after fmi2Reset /
 * fmi2Terminate: fmi2Error with a log line).  Serialized: a copy in the
 * shared layer's "HLFS" layout, pythonfmu's as its own. */
#define SHIM_STATE_MAGIC 0x4d494853u   /* "SHIM" */

typedef struct {
    uint32_t magic;
    int fast;
    void *inner;                       /* pythonfmu's fmi2FMUstate (fast = 0) */
    hl_fmi_state *copy;                /* the shared layer's copy (fast = 1)  */
} ShimState;

static int fast_state_ok(const Shim *s)
{
    return s->fast.on && s->fast.api.get_state && !s->error;
}

static fmi2Status free_inner(Shim *s, ShimState *ss)
{
    if (ss->fast || !ss->inner) return fmi2OK;
    fmi2FreeFMUstateTYPE *f = INNER(fmi2FreeFMUstate);
    if (!f) return fmi2Error;
    fmi2FMUstate in = ss->inner;
    ss->inner = NULL;
    fmi2Status r_;
    CALL(s, r_, f(s->inner, &in));
    return result(s, r_);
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

static ShimState *new_state(Shim *s, int fast)
{
    ShimState *ss = calloc(1, sizeof *ss);
    if (!ss) { state_error(s, "fmi2GetFMUstate: out of memory"); return NULL; }
    ss->magic = SHIM_STATE_MAGIC;
    ss->fast = fast;
    return ss;
}

static fmi2Status get_fast_state(Shim *s, ShimState *old, fmi2FMUstate *st)
{
    ShimState *ss = old;
    if (ss && !ss->fast) {   /* pythonfmu's state in it so far: becomes a copy */
        if (free_inner(s, ss) != fmi2OK) return fmi2Error;
        ss->fast = 1;
    }
    if (!ss && !(ss = new_state(s, 1))) return fmi2Error;
    s->inst.fn = "fmi2GetFMUstate";
    hl_fmi_state *copy = hl_fmi_state_get(&s->inst, ss->copy);
    if (!copy) {
        if (ss != old) free(ss);
        return fmi2Error;
    }
    ss->copy = copy;
    *st = ss;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    if (!c || !st) return fmi2Error;
    Shim *s = c;
    ShimState *old = own_state(*st);
    if (*st && !old) { state_error(s, "fmi2GetFMUstate: the state to overwrite is not one of this FMU's"); return fmi2Error; }
    if (fast_state_ok(s)) return get_fast_state(s, old, st);
    fmi2GetFMUstateTYPE *g = INNER(fmi2GetFMUstate);
    if (!g) return fmi2Error;
    ShimState *ss = old;
    if (ss && ss->fast) { hl_fmi_state_free(ss->copy); ss->copy = NULL; ss->fast = 0; }
    if (!ss && !(ss = new_state(s, 0))) return fmi2Error;
    fmi2Status r;
    CALL(s, r, g(s->inner, &ss->inner));
    r = result(s, r);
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
    ShimState *ss = own_state(st);
    if (!ss) { state_error(s, "fmi2SetFMUstate: not a state of this FMU"); return fmi2Error; }
    if (ss->fast) {
        if (!fast_state_ok(s)) {
            if (!s->error)
                state_error(s, "fmi2SetFMUstate: this state was taken while the FMU was initialised; "
                               "it cannot be restored after fmi2Reset or fmi2Terminate");
            return fmi2Error;
        }
        s->inst.fn = "fmi2SetFMUstate";
        return hl_fmi_state_set(&s->inst, ss->copy) == HL_FMI_OK ? fmi2OK : fmi2Error;
    }
    fmi2SetFMUstateTYPE *g = INNER(fmi2SetFMUstate);
    if (!g) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, g(s->inner, ss->inner));
    return result(s, r_);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    if (!c || !st) return fmi2Error;
    Shim *s = c;
    if (!*st) return fmi2OK;
    ShimState *ss = own_state(*st);
    if (!ss) { state_error(s, "fmi2FreeFMUstate: not a state of this FMU"); return fmi2Error; }
    fmi2Status r = free_inner(s, ss);
    hl_fmi_state_free(ss->copy);
    ss->magic = 0;
    free(ss);
    *st = NULL;
    return r;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n)
{
    if (!c || !n) return fmi2Error;
    Shim *s = c;
    ShimState *ss = own_state(st);
    if (!ss) { state_error(s, "fmi2SerializedFMUstateSize: not a state of this FMU"); return fmi2Error; }
    if (ss->fast) { *n = hl_fmi_state_serialized_size(ss->copy); return fmi2OK; }
    fmi2SerializedFMUstateSizeTYPE *g = INNER(fmi2SerializedFMUstateSize);
    if (!g) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, g(s->inner, ss->inner, n));
    return result(s, r_);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n)
{
    if (!c || !b) return fmi2Error;
    Shim *s = c;
    ShimState *ss = own_state(st);
    if (!ss) { state_error(s, "fmi2SerializeFMUstate: not a state of this FMU"); return fmi2Error; }
    if (ss->fast) {
        s->inst.fn = "fmi2SerializeFMUstate";
        return hl_fmi_state_serialize(&s->inst, ss->copy, (unsigned char *)b, n) == HL_FMI_OK ? fmi2OK : fmi2Error;
    }
    fmi2SerializeFMUstateTYPE *g = INNER(fmi2SerializeFMUstate);
    if (!g) return fmi2Error;
    fmi2Status r_;
    CALL(s, r_, g(s->inner, ss->inner, b, n));
    return result(s, r_);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st)
{
    if (!c || !b || !st) return fmi2Error;
    Shim *s = c;
    uint32_t m = 0;   /* a new state: whatever *st held stays the importer's to free */
    if (n >= 4) memcpy(&m, b, 4);
    if (m == HL_FMI_STATE_MAGIC) {   /* a copy; its sizes are checked against the model when restored */
        s->inst.fn = "fmi2DeSerializeFMUstate";
        hl_fmi_state *copy = hl_fmi_state_deserialize(&s->inst, (const unsigned char *)b, n, 0);
        if (!copy) return fmi2Error;
        ShimState *ss = new_state(s, 1);
        if (!ss) { hl_fmi_state_free(copy); return fmi2Error; }
        ss->copy = copy;
        *st = ss;
        return fmi2OK;
    }
    fmi2DeSerializeFMUstateTYPE *g = INNER(fmi2DeSerializeFMUstate);
    if (!g) return fmi2Error;
    ShimState *ss = new_state(s, 0);
    if (!ss) return fmi2Error;
    fmi2Status r;
    CALL(s, r, g(s->inner, b, n, &ss->inner));
    r = result(s, r);
    if (r > fmi2Warning) { free(ss); return r; }
    *st = ss;
    return r;
}
