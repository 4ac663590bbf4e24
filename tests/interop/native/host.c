/*
 * host.c -- a minimal FMI 2.0 co-simulation importer for the native FMU tests.
 *
 * No Python anywhere: it loads an FMU's binary with dlopen / LoadLibrary,
 * resolves the plain fmi2... names and drives the instance.  Modes:
 *
 *   host run <jobs>        each line of <jobs>: binary guid params scenario out
 *                          (one process for many FMUs: wine / qemu start once)
 *   host threads <jobs>    each job twice at once in two threads -> out.t0, out.t1
 *   host bad <binary> <guid> <param vr> <bad value> <input vr>
 *                          error paths; prints STATUS and LOG lines
 *   host time <binary> <guid> <params> <n>
 *                          instantiate + initialise n times; prints the times
 *
 * params: lines "R|B|I <vr> <value>".  scenario: "<nsteps> <nin> <nout>", a
 * line of input vrs, a line of output vrs, then nsteps lines "t h u1 .. un".
 * out: nsteps + 1 lines of the outputs (%.17g), the first after
 * fmi2ExitInitializationMode.  The resource location passed to fmi2Instantiate is the
 * FMU's resources/ folder beside binaries/ (the pythonfmu FMUs need it).  On Linux the host finally checks
 * /proc/self/maps for libpython (exit code 4 if it is mapped).
 */
#ifdef _WIN32
#include <windows.h>
#else
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <time.h>
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_int;
    fmi2SetBooleanTYPE *set_bool;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    char resources[1200];              /* file:// URI of the FMU's resources/ (from the binary's path) */
} Api;

typedef struct { char type; fmi2ValueReference vr; double value; } Param;

typedef struct {
    int n, nin, nout;
    fmi2ValueReference *in, *out;
    double *rows;                      /* n rows of t, h, u1 .. u_nin */
} Scenario;

typedef struct { const Api *api; const char *guid, *params, *scenario, *out, *name; int rc; } Job;

static void *sym(void *lib, const char *name)
{
#ifdef _WIN32
    FARPROC p = GetProcAddress((HMODULE)lib, name);
    void *v;
    memcpy(&v, &p, sizeof v);
    return v;
#else
    return dlsym(lib, name);
#endif
}

/* <fmu>/binaries/<platform>/<file> -> file://<fmu>/resources (else "file:///": FMUs that need none) */
static void resources_uri(const char *path, char *uri, size_t n)
{
    const char *b = strstr(path, "/binaries/");
    snprintf(uri, n, "file:///");
    if (b && (size_t)(b - path) + 20 < n)   /* "/dir" -> file:///dir, "Z:/dir" (wine) -> file:///Z:/dir */
        snprintf(uri, n, path[0] == '/' ? "file://%.*s/resources" : "file:///%.*s/resources", (int)(b - path), path);
}

static int load(const char *path, Api *a)
{
    resources_uri(path, a->resources, sizeof a->resources);
#ifdef _WIN32
    void *lib = (void *)LoadLibraryA(path);
#else
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
    if (!lib) { fprintf(stderr, "cannot load %s\n", path); return 0; }
#define R(field, name) if (!(a->field = (name##TYPE *)sym(lib, #name))) { fprintf(stderr, "%s: no %s\n", path, #name); return 0; }
    R(instantiate, fmi2Instantiate) R(free_instance, fmi2FreeInstance) R(setup, fmi2SetupExperiment)
    R(enter, fmi2EnterInitializationMode) R(exit_init, fmi2ExitInitializationMode) R(set_real, fmi2SetReal)
    R(get_real, fmi2GetReal) R(set_int, fmi2SetInteger) R(set_bool, fmi2SetBoolean) R(do_step, fmi2DoStep)
    R(terminate, fmi2Terminate)
#undef R
    return 1;
}

/* logger: "LOG <status> <instance> <message>" on the stream in env (stderr if none) */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg, ...)
{
    char buf[4096];
    va_list ap;
    va_start(ap, msg);
    vsnprintf(buf, sizeof buf, msg, ap);
    va_end(ap);
    (void)cat;
    fprintf(env ? (FILE *)env : stderr, "LOG %d %s %s\n", (int)st, name, buf);
    fflush(env ? (FILE *)env : stderr);
}

/* cb: storage that outlives the instance (the FMU may keep the pointer) */
static fmi2Component instantiate(const Api *a, const char *name, const char *guid, FILE *log,
                                 fmi2CallbackFunctions *cb)
{
    const fmi2CallbackFunctions cb0 = {logger, calloc, free, NULL, log};
    *cb = cb0;
    return a->instantiate(name, fmi2CoSimulation, guid, a->resources, cb, fmi2False, fmi2False);
}

static int read_params(const char *path, Param **out)
{
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    int n = 0, cap = 16;
    Param *p = malloc(cap * sizeof *p);
    char t;
    unsigned vr;
    double v;
    while (p && fscanf(f, " %c %u %lf", &t, &vr, &v) == 3) {
        if (n == cap && !(p = realloc(p, (cap *= 2) * sizeof *p))) break;
        p[n].type = t; p[n].vr = vr; p[n].value = v; ++n;
    }
    fclose(f);
    *out = p;
    return p ? n : -1;
}

static int read_scenario(const char *path, Scenario *s)
{
    FILE *f = fopen(path, "r");
    if (!f || fscanf(f, "%d %d %d", &s->n, &s->nin, &s->nout) != 3) { if (f) fclose(f); return 0; }
    s->in = calloc((size_t)s->nin + 1, sizeof *s->in);
    s->out = calloc((size_t)s->nout + 1, sizeof *s->out);
    s->rows = calloc((size_t)s->n * (size_t)(s->nin + 2) + 1, sizeof *s->rows);
    int ok = s->in && s->out && s->rows;
    for (int i = 0; ok && i < s->nin; ++i) ok = fscanf(f, "%u", &s->in[i]) == 1;
    for (int i = 0; ok && i < s->nout; ++i) ok = fscanf(f, "%u", &s->out[i]) == 1;
    for (long i = 0; ok && i < (long)s->n * (s->nin + 2); ++i) ok = fscanf(f, "%lf", &s->rows[i]) == 1;
    fclose(f);
    return ok;
}

static int apply_params(const Api *a, fmi2Component c, const Param *p, int n)
{
    for (int i = 0; i < n; ++i) {
        fmi2Status st;
        if (p[i].type == 'B') {
            fmi2Boolean b = p[i].value != 0.0;
            st = a->set_bool(c, &p[i].vr, 1, &b);
        } else if (p[i].type == 'I') {
            fmi2Integer k = (fmi2Integer)p[i].value;
            st = a->set_int(c, &p[i].vr, 1, &k);
        } else {
            st = a->set_real(c, &p[i].vr, 1, &p[i].value);
        }
        if (st != fmi2OK) return 0;
    }
    return 1;
}

static void write_outputs(FILE *f, const double *y, int n)
{
    for (int i = 0; i < n; ++i) fprintf(f, i ? " %.17g" : "%.17g", y[i]);
    fputc('\n', f);
}

/* one FMU run: parameters, the scenario's inputs, outputs to job->out; 0 = success */
static int run_job(Job *j)
{
    Param *p = NULL;
    Scenario s;
    int np = read_params(j->params, &p);
    if (np < 0 || !read_scenario(j->scenario, &s)) { fprintf(stderr, "%s: cannot read inputs\n", j->name); return 1; }
    FILE *out = fopen(j->out, "w");
    double *y = calloc((size_t)s.nout + 1, sizeof *y);
    fmi2CallbackFunctions cb;
    const Api *a = j->api;
    fmi2Component c = out && y ? instantiate(a, j->name, j->guid, stderr, &cb) : NULL;
    int rc = !c;
    const int w = s.nin + 2;
    if (!rc) rc = a->setup(c, fmi2False, 0.0, s.n ? s.rows[0] : 0.0, fmi2False, 0.0) != fmi2OK
               || a->enter(c) != fmi2OK || !apply_params(a, c, p, np)
               || a->set_real(c, s.in, (size_t)s.nin, s.rows + 2) != fmi2OK || a->exit_init(c) != fmi2OK
               || a->get_real(c, s.out, (size_t)s.nout, y) != fmi2OK;
    if (!rc) write_outputs(out, y, s.nout);
    for (int k = 0; !rc && k < s.n; ++k) {
        const double *row = s.rows + (size_t)k * (size_t)w;
        rc = a->set_real(c, s.in, (size_t)s.nin, row + 2) != fmi2OK || a->do_step(c, row[0], row[1], fmi2True) != fmi2OK
             || a->get_real(c, s.out, (size_t)s.nout, y) != fmi2OK;
        if (!rc) write_outputs(out, y, s.nout);
    }
    if (c) {
        if (!rc) a->terminate(c);
        a->free_instance(c);
    }
    if (out) fclose(out);
    if (rc) fprintf(stderr, "%s: run failed\n", j->name);
    free(y); free(p); free(s.in); free(s.out); free(s.rows);
    return rc;
}

/* the jobs of a job file; each job's Api is loaded from its binary */
static int read_jobs(const char *path, Job **jobs, Api **apis, char ***strings)
{
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    int n = 0;
    char line[5 * 1024];
    *jobs = NULL; *apis = NULL; *strings = NULL;
    while (fgets(line, sizeof line, f)) {
        char lib[1024], guid[128], par[1024], scen[1024], out[1024];
        if (sscanf(line, "%1023s %127s %1023s %1023s %1023s", lib, guid, par, scen, out) != 5) continue;
        *jobs = realloc(*jobs, (size_t)(n + 1) * sizeof **jobs);
        *apis = realloc(*apis, (size_t)(n + 1) * sizeof **apis);
        *strings = realloc(*strings, (size_t)(n + 1) * 5 * sizeof **strings);
        if (!*jobs || !*apis || !*strings || !load(lib, &(*apis)[n])) { fclose(f); return -1; }
        char **st = *strings + 5 * n;
        st[0] = strdup(lib); st[1] = strdup(guid); st[2] = strdup(par); st[3] = strdup(scen); st[4] = strdup(out);
        Job j = {NULL, st[1], st[2], st[3], st[4], st[0], 0};
        (*jobs)[n] = j;
        ++n;
    }
    fclose(f);
    for (int i = 0; i < n; ++i) (*jobs)[i].api = &(*apis)[i];
    return n;
}

static int run_all(const char *jobfile)
{
    Job *jobs; Api *apis; char **strings;
    int n = read_jobs(jobfile, &jobs, &apis, &strings);
    if (n < 0) { fprintf(stderr, "cannot read %s\n", jobfile); return 1; }
    int rc = 0;
    for (int i = 0; i < n; ++i) rc |= run_job(&jobs[i]);
    printf("ran %d jobs\n", n);
    return rc;
}

#ifndef _WIN32
static pthread_barrier_t start_line;

static void *thread_main(void *arg)
{
    Job *j = arg;
    pthread_barrier_wait(&start_line);   /* both instances step at the same time */
    j->rc = run_job(j);
    return NULL;
}

/* each job twice at once: two instances of the same FMU in two threads */
static int run_threads(const char *jobfile)
{
    Job *jobs; Api *apis; char **strings;
    int n = read_jobs(jobfile, &jobs, &apis, &strings), rc = 0;
    if (n < 0) { fprintf(stderr, "cannot read %s\n", jobfile); return 1; }
    for (int i = 0; i < n; ++i) {
        Job pair[2] = {jobs[i], jobs[i]};
        char out[2][1100], name[2][1100];
        pthread_t th[2];
        pthread_barrier_init(&start_line, NULL, 2);
        for (int k = 0; k < 2; ++k) {
            snprintf(out[k], sizeof out[k], "%s.t%d", jobs[i].out, k);
            snprintf(name[k], sizeof name[k], "%s#%d", jobs[i].name, k);
            pair[k].out = out[k];
            pair[k].name = name[k];
            pthread_create(&th[k], NULL, thread_main, &pair[k]);
        }
        for (int k = 0; k < 2; ++k) pthread_join(th[k], NULL);
        pthread_barrier_destroy(&start_line);
        rc |= pair[0].rc | pair[1].rc;
    }
    printf("ran %d jobs in two threads each\n", n);
    return rc;
}
#endif

#define STATUS(what, expr) printf("STATUS %s %d\n", what, (int)(expr)), fflush(stdout)

/* the error paths: a bad parameter, a NaN input, doStep before initialisation, a wrong GUID */
static int run_bad(const char *lib, const char *guid, unsigned pvr, double bad, unsigned uvr)
{
    Api a;
    if (!load(lib, &a)) return 1;
    fmi2CallbackFunctions cb;
    fmi2ValueReference vp = pvr, vu = uvr;
    const double nan_ = NAN;
    fmi2Component c = instantiate(&a, "bad_param", guid, stdout, &cb);
    if (!c) return 1;
    STATUS("setup", a.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    STATUS("enter", a.enter(c));
    STATUS("set_bad_param", a.set_real(c, &vp, 1, &bad));
    STATUS("exit_after_bad_param", a.exit_init(c));
    STATUS("step_after_bad_param", a.do_step(c, 0.0, 1e-3, fmi2True));
    a.free_instance(c);
    c = instantiate(&a, "nan_input", guid, stdout, &cb);
    STATUS("setup", a.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    STATUS("enter", a.enter(c));
    STATUS("exit", a.exit_init(c));
    STATUS("step_ok", a.do_step(c, 0.0, 1e-3, fmi2True));
    STATUS("set_nan_input", a.set_real(c, &vu, 1, &nan_));
    STATUS("step_nan_input", a.do_step(c, 1e-3, 1e-3, fmi2True));
    STATUS("step_again", a.do_step(c, 2e-3, 1e-3, fmi2True));
    a.free_instance(c);
    c = instantiate(&a, "early_step", guid, stdout, &cb);
    STATUS("setup", a.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    STATUS("step_before_init", a.do_step(c, 0.0, 1e-3, fmi2True));
    STATUS("enter", a.enter(c));
    STATUS("step_in_init_mode", a.do_step(c, 0.0, 1e-3, fmi2True));
    STATUS("exit", a.exit_init(c));
    STATUS("step_after_init", a.do_step(c, 0.0, 1e-3, fmi2True));
    a.free_instance(c);
    c = instantiate(&a, "wrong_guid", "{not-this-fmu}", stdout, &cb);
    STATUS("instantiate_wrong_guid_is_null", c == NULL);
    return 0;
}

static double now_us(void)
{
#ifdef _WIN32
    LARGE_INTEGER f, t;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&t);
    return 1e6 * (double)t.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
#endif
}

/* instantiate + setup + enter + parameters + exit, n times (the first one apart) */
static int run_time(const char *lib, const char *guid, const char *params, int n)
{
    Api a;
    Param *p = NULL;
    int np = read_params(params, &p);
    if (!load(lib, &a) || np < 0) return 1;
    double first = 0.0, total = 0.0, worst = 0.0;
    for (int i = 0; i < n; ++i) {
        fmi2CallbackFunctions cb;
        const double t0 = now_us();
        fmi2Component c = instantiate(&a, "timed", guid, stderr, &cb);
        int bad = !c || a.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK || a.enter(c) != fmi2OK
                  || !apply_params(&a, c, p, np) || a.exit_init(c) != fmi2OK;
        const double dt = now_us() - t0;
        if (c) a.free_instance(c);
        if (bad) return 1;
        if (i == 0) first = dt; else { total += dt; if (dt > worst) worst = dt; }
    }
    printf("TIME first_us=%.3f mean_us=%.3f max_us=%.3f n=%d\n", first, n > 1 ? total / (n - 1) : first, worst, n);
    free(p);
    return 0;
}

#ifdef __linux__
/* 1 if libpython is mapped into this process */
static int libpython_mapped(void)
{
    FILE *f = fopen("/proc/self/maps", "r");
    char line[4096];
    int found = 0;
    if (!f) return 0;
    while (!found && fgets(line, sizeof line, f)) found = strstr(line, "libpython") != NULL;
    fclose(f);
    return found;
}
#endif

int main(int argc, char **argv)
{
    int rc = 2;
    if (argc == 3 && strcmp(argv[1], "run") == 0) rc = run_all(argv[2]);
#ifndef _WIN32
    else if (argc == 3 && strcmp(argv[1], "threads") == 0) rc = run_threads(argv[2]);
#endif
    else if (argc == 7 && strcmp(argv[1], "bad") == 0)
        rc = run_bad(argv[2], argv[3], (unsigned)atoi(argv[4]), strtod(argv[5], NULL), (unsigned)atoi(argv[6]));
    else if (argc == 6 && strcmp(argv[1], "time") == 0) rc = run_time(argv[2], argv[3], argv[4], atoi(argv[5]));
    else fprintf(stderr, "usage: host run|threads <jobs> | bad <lib> <guid> <pvr> <value> <uvr> | time <lib> <guid> <params> <n>\n");
#ifdef __linux__
    if (libpython_mapped()) { printf("LIBPYTHON mapped\n"); return 4; }
    printf("LIBPYTHON absent\n");
#endif
    return rc;
}
