/* hl_fmi.c -- the FMI behaviour of every hydroleg FMU (see hl_fmi.h, README.md). */
#include "hl_fmi.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define ERRLEN 320   /* HL_ERRLEN of hl_core.h */

static const char *const CATEGORY[] = {"logAll", "logStatusWarning", "logStatusDiscard",
                                       "logStatusError", "logStatusFatal"};

/* ------------------------------------------------------------------ messages */
static void vlog(hl_fmi_instance *x, int status, const char *fmt, va_list ap)
{
    if (!x->log || (status < HL_FMI_WARNING && !x->logging_on)) return;
    char msg[1024];
    vsnprintf(msg, sizeof msg, fmt, ap);
    x->log(x->log_env, status, CATEGORY[status < 0 || status > 4 ? 0 : status], msg);
}

void hl_fmi_log(hl_fmi_instance *x, int status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(x, status, fmt, ap);
    va_end(ap);
}

/* an error: logged with fmi2Error / fmi3Error; the instance enters the error state */
int hl_fmi_error(hl_fmi_instance *x, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(x, HL_FMI_ERROR, fmt, ap);
    va_end(ap);
    x->failed = 1;
    return HL_FMI_ERROR;
}

int hl_fmi_unsupported(hl_fmi_instance *x, const char *fn, const char *why)
{
    hl_fmi_log(x, HL_FMI_ERROR, "%s: %s is not supported by this FMU (%s)", x->model->name, fn, why);
    return HL_FMI_ERROR;
}

const char *hl_fmi_mode_name(const hl_fmi_instance *x)
{
    static const char *const NAMES[] = {"the instantiated state (before EnterInitializationMode)",
                                        "initialization mode", "step mode", "the terminated state"};
    return x->failed ? "the error state (after an error: fmi*Reset or fmi*FreeInstance)" : NAMES[x->mode];
}

/* is the call fn allowed in the current state? If not: an error line, and 0 */
int hl_fmi_allowed(hl_fmi_instance *x, const char *fn, unsigned mask)
{
    const unsigned now = x->failed ? HL_IN_ERROR : (1u << x->mode);
    x->fn = fn;
    if (mask & now) return 1;
    hl_fmi_log(x, HL_FMI_ERROR, "%s: %s is not allowed in %s", x->model->name, fn, hl_fmi_mode_name(x));
    return 0;
}

/* ---------------------------------------------------------------- life cycle */
static void load_starts(hl_fmi_instance *x)
{
    const hl_fmi_model *m = x->model;
    for (size_t i = 0; i < m->np; ++i) x->p[i] = m->p_start ? m->p_start[i] : 0.0;
    for (size_t i = 0; i < m->nu; ++i) x->u[i] = m->u_start ? m->u_start[i] : 0.0;
    for (size_t i = 0; i < m->ny; ++i) x->y[i] = 0.0;
}

int hl_fmi_init(hl_fmi_instance *x, const hl_fmi_model *m, const hl_fmi_core_api *api,
                hl_fmi_logger log, void *env, int logging_on)
{
    memset(x, 0, sizeof *x);
    x->model = m;
    x->api = api;
    x->log = log;
    x->log_env = env;
    x->logging_on = logging_on;
    x->owns = 1;
    x->ns = api->state_size ? api->state_size() : 0;
    /* one block: p, u, y, then the provisional-creation key (p and u again) */
    const size_t n = m->np + m->nu + m->ny + m->np + m->nu;
    double *mem = calloc(n ? n : 1, sizeof *mem);
    if (!mem) return HL_FMI_ERROR;
    x->p = mem;
    x->u = x->p + m->np;
    x->y = x->u + m->nu;
    x->init_key = x->y + m->ny;
    load_starts(x);
    return HL_FMI_OK;
}

/* the shim: core and buffers belong to the Python slave, the instance only uses them */
void hl_fmi_borrow(hl_fmi_instance *x, const hl_fmi_model *m, const hl_fmi_core_api *api,
                   struct hl_core *core, double *p, double *u, double *y)
{
    x->model = m;
    x->api = api;
    x->core = core;
    x->p = p;
    x->u = u;
    x->y = y;
    x->owns = 0;
    x->mode = HL_MODE_STEP;
    x->failed = 0;
    x->ns = api->state_size ? api->state_size() : 0;
    x->init_key = NULL;
}

static void drop_core(hl_fmi_instance *x)
{
    if (x->owns && x->core) x->api->destroy(x->core);
    x->core = NULL;
    x->init_key_valid = 0;
}

void hl_fmi_release(hl_fmi_instance *x)
{
    while (x->states) hl_fmi_state_free(x->states);   /* the states the importer never freed */
    drop_core(x);
    if (x->owns) free(x->p);
    x->p = x->u = x->y = x->init_key = NULL;
}

void hl_fmi_reset(hl_fmi_instance *x)
{
    drop_core(x);
    load_starts(x);
    x->mode = HL_MODE_INSTANTIATED;
    x->failed = 0;
    x->time = 0.0;
}

const char *hl_fmi_setup_refusal(double start_time, int stop_defined, double stop_time)
{
    if (!(fabs(start_time) <= HL_FMI_TIME_MAX)) return "startTime is not finite or beyond +-1e12 s (HL_FMI_TIME_MAX)";
    if (stop_defined && !(fabs(stop_time) <= HL_FMI_TIME_MAX && stop_time >= start_time))
        return "stopTime is not finite, beyond +-1e12 s (HL_FMI_TIME_MAX) or before startTime";
    return NULL;
}

/* fmi2SetupExperiment / the times of fmi3EnterInitializationMode: finite, stop >= start */
int hl_fmi_setup(hl_fmi_instance *x, double start_time, int stop_defined, double stop_time)
{
    const char *why = hl_fmi_setup_refusal(start_time, stop_defined, stop_time);
    if (why)
        return hl_fmi_error(x, "%s: %s refused: %s (startTime = %g s, stopTime = %g s)", x->model->name,
                            x->fn, why, start_time, stop_defined ? stop_time : NAN);
    x->time = start_time;
    return HL_FMI_OK;
}

int hl_fmi_enter_init(hl_fmi_instance *x, double start_time)
{
    x->time = start_time;
    x->mode = HL_MODE_INIT;
    return HL_FMI_OK;
}

/* a new core from the parameters: NULL and the core's message in err on failure.  With
 * check, an error from its first outputs (a start computed from the inputs that cannot be
 * reached, e.g. the cylinder's init_steady) fails it too; the provisional cores of
 * initialization mode keep it (their inputs may not have settled yet). */
static struct hl_core *create_core(hl_fmi_instance *x, char *err, int check)
{
    drop_core(x);
    err[0] = '\0';
    struct hl_core *c = x->api->create(x->p, err, ERRLEN);
    if (!c) return c;
    const int rc = x->api->outputs(c, x->u, x->y);
    if (check && rc != 0 && rc != HL_CORE_WARN) {
        snprintf(err, ERRLEN, "%s", x->api->last_error(c));
        x->api->destroy(c);
        return NULL;
    }
    return c;
}

/* Outputs in initialization mode (FMI: they must be computable there).  The
 * core is created provisionally from the current parameters and inputs, again
 * only when those changed; exit_init creates it afresh.  An inconsistent
 * parameter set is reported there, not here. */
static void provisional_outputs(hl_fmi_instance *x)
{
    const hl_fmi_model *m = x->model;
    const size_t bp = m->np * sizeof(double), bu = m->nu * sizeof(double);
    if (x->failed || !x->owns) return;
    if (x->init_key_valid && memcmp(x->init_key, x->p, bp) == 0 && memcmp(x->init_key + m->np, x->u, bu) == 0)
        return;
    char err[ERRLEN];
    x->core = create_core(x, err, 0);
    memcpy(x->init_key, x->p, bp);
    memcpy(x->init_key + m->np, x->u, bu);
    x->init_key_valid = 1;
}

int hl_fmi_exit_init(hl_fmi_instance *x)
{
    char err[ERRLEN];
    x->core = create_core(x, err, 1);
    if (!x->core) return hl_fmi_error(x, "%s: %s", x->model->name, err);
    x->mode = HL_MODE_STEP;
    return HL_FMI_OK;
}

const char *hl_fmi_step_refusal(double t, double h)
{
    if (!isfinite(t)) return "currentCommunicationPoint is not finite";
    if (!isfinite(h)) return "the communication step size is not finite";
    if (h < 0.0) return "the communication step size is negative";
    if (!(fabs(t) <= HL_FMI_TIME_MAX && t + h <= HL_FMI_TIME_MAX))
        return "the step reaches beyond HL_FMI_TIME_MAX = 1e12 s";
    if (h > 0.0 && h < fabs(t) * HL_FMI_STEP_RESOLUTION)
        return "the communication step size is below the resolution of t (2^-40 |t|)";
    return NULL;
}

/* the bounds of a doStep's times (hl_fmi.h): 0, or an error naming the value */
static int step_refused(hl_fmi_instance *x, double t, double h)
{
    const char *why = hl_fmi_step_refusal(t, h);
    if (!why) return 0;
    hl_fmi_error(x, "%s: doStep refused: %s (currentCommunicationPoint = %.17g s, communicationStepSize = %.17g s)",
                 x->model->name, why, t, h);
    return 1;
}

int hl_fmi_do_step(hl_fmi_instance *x, double t, double h)
{
    char err[ERRLEN];
    if (step_refused(x, t, h)) return HL_FMI_ERROR;
    if (x->api->check_inputs && x->api->check_inputs(x->u, err, sizeof err))
        return hl_fmi_error(x, "%s: %s", x->model->name, err);
    const int rc = x->api->step(x->core, t, h, x->u, x->y);
    if (rc == HL_CORE_WARN) {   /* step done; the core's plausibility warning (hl_core.h) */
        hl_fmi_log(x, HL_FMI_WARNING, "%s: %s", x->model->name, x->api->last_error(x->core));
        x->time = t + h;
        return HL_FMI_WARNING;
    }
    if (rc != 0)
        return hl_fmi_error(x, "%s: %s", x->model->name, x->api->last_error(x->core));
    x->time = t + h;
    return HL_FMI_OK;
}

int hl_fmi_terminate(hl_fmi_instance *x)
{
    drop_core(x);   /* as the pythonfmu slave: the core is freed, the outputs stay readable */
    x->mode = HL_MODE_TERMINATED;
    return HL_FMI_OK;
}

/* ----------------------------------------------------------------- variables */
static const char *type_name(char t)
{
    return t == 'R' ? "Real" : (t == 'I' ? "Integer" : "Boolean");
}

static const hl_fmi_var *lookup(hl_fmi_instance *x, uint32_t vr, char type)
{
    const hl_fmi_model *m = x->model;
    if (vr >= m->nvr || !m->vars[vr].buf) {
        hl_fmi_error(x, "%s: no variable with value reference %u", m->name, (unsigned)vr);
        return NULL;
    }
    const hl_fmi_var *v = &m->vars[vr];
    if (v->type != type) {
        hl_fmi_error(x, "%s: variable %s (value reference %u) is a %s, not a %s", m->name,
                     v->name ? v->name : "?", (unsigned)vr, type_name(v->type), type_name(type));
        return NULL;
    }
    return v;
}

/* every vr is served here as a Real and, with want != 0, lives in that buffer */
int hl_fmi_covers(const hl_fmi_instance *x, const uint32_t vr[], size_t n, char want)
{
    const hl_fmi_model *m = x->model;
    for (size_t i = 0; i < n; ++i) {
        if (vr[i] >= m->nvr) return 0;
        const hl_fmi_var *v = &m->vars[vr[i]];
        if (!v->buf || v->type != 'R' || (want && v->buf != want)) return 0;
    }
    return 1;
}

static int set_parameter(hl_fmi_instance *x, const hl_fmi_var *v, double value)
{
    const hl_fmi_model *m = x->model;
    if (x->mode != HL_MODE_INSTANTIATED && x->mode != HL_MODE_INIT)
        return hl_fmi_error(x, "%s: parameter %s is fixed after initialisation", m->name, v->name);
    char err[ERRLEN];
    if (x->api->check_param && x->api->check_param((int)v->index, value, err, sizeof err))
        return hl_fmi_error(x, "%s: %s", m->name, err);
    x->p[v->index] = value;
    return HL_FMI_OK;
}

int hl_fmi_set_value(hl_fmi_instance *x, uint32_t vr, double value, char type)
{
    const hl_fmi_var *v = lookup(x, vr, type);
    if (!v) return HL_FMI_ERROR;
    switch (v->buf) {
    case 'p': return set_parameter(x, v, value);
    case 'u': x->u[v->index] = value; return HL_FMI_OK;
    default:
        return hl_fmi_error(x, "%s: variable %s is an output and cannot be set", x->model->name, v->name);
    }
}

int hl_fmi_get_value(hl_fmi_instance *x, uint32_t vr, double *value, char type)
{
    const hl_fmi_var *v = lookup(x, vr, type);
    if (!v) return HL_FMI_ERROR;
    if (v->buf == 'y' && (x->mode == HL_MODE_INIT || x->mode == HL_MODE_INSTANTIATED)) provisional_outputs(x);
    *value = v->buf == 'y' ? x->y[v->index] : (v->buf == 'u' ? x->u[v->index] : x->p[v->index]);
    return HL_FMI_OK;
}

/* the hot path: inputs in, outputs out, no conversion */
int hl_fmi_put_inputs(hl_fmi_instance *x, const uint32_t vr[], size_t n, const double v[])
{
    const hl_fmi_model *m = x->model;
    for (size_t i = 0; i < n; ++i) {
        if (vr[i] >= m->nvr) return 0;
        const hl_fmi_var *var = &m->vars[vr[i]];
        if (var->buf != 'u' || var->type != 'R') return 0;
        x->u[var->index] = v[i];
    }
    return 1;
}

int hl_fmi_set_reals(hl_fmi_instance *x, const uint32_t vr[], size_t n, const double v[])
{
    if (x->mode == HL_MODE_STEP && hl_fmi_put_inputs(x, vr, n, v)) return HL_FMI_OK;
    for (size_t i = 0; i < n; ++i)
        if (hl_fmi_set_value(x, vr[i], v[i], 'R') != HL_FMI_OK) return HL_FMI_ERROR;
    return HL_FMI_OK;
}

int hl_fmi_get_reals_step(const hl_fmi_instance *x, const uint32_t vr[], size_t n, double v[])
{
    const hl_fmi_model *m = x->model;
    if (x->mode != HL_MODE_STEP) return 0;
    for (size_t i = 0; i < n; ++i) {
        if (vr[i] >= m->nvr) return 0;
        const hl_fmi_var *var = &m->vars[vr[i]];
        if (var->type != 'R') return 0;
        switch (var->buf) {
        case 'y': v[i] = x->y[var->index]; break;
        case 'u': v[i] = x->u[var->index]; break;
        case 'p': v[i] = x->p[var->index]; break;
        default: return 0;
        }
    }
    return 1;
}

int hl_fmi_get_reals(hl_fmi_instance *x, const uint32_t vr[], size_t n, double v[])
{
    if (hl_fmi_get_reals_step(x, vr, n, v)) return HL_FMI_OK;
    for (size_t i = 0; i < n; ++i)
        if (hl_fmi_get_value(x, vr[i], &v[i], 'R') != HL_FMI_OK) return HL_FMI_ERROR;
    return HL_FMI_OK;
}

/* ----------------------------------------------------------------- FMU state
 * A state is the parameter, input and output buffers plus the core's state
 * struct.  It can be taken while the instance is initialised (step mode, no
 * error) and restored in any state but the error state after a failed
 * creation: a terminated or reset instance gets its core back (created from
 * the restored parameters).  Before a restore the core checks the state's
 * invariants (hl_check_state).  A native instance keeps the states it allocated
 * in a list and frees those the importer did not at hl_fmi_release.  The
 * serialized layout (README.md): "HLFS", version, np, nu, ny, ns, the model's
 * name id and token id, a checksum of the rest, then p, u, y and the core. */
/* %lu, not %zu: the Windows C runtime's printf lacks %zu */
#define SIZES(a, b, c, d) (unsigned long)(a), (unsigned long)(b), (unsigned long)(c), (unsigned long)(d)
#define MAX_VARS (1u << 20)        /* np, nu, ny of a deserialized state at most          */
#define MAX_CORE_STATE (1u << 28)  /* ns at most (bytes)                                   */

uint64_t hl_fmi_fnv1a(uint64_t h, const void *p, size_t n)
{
    const unsigned char *b = p;
    for (size_t i = 0; i < n; ++i) { h ^= b[i]; h *= 1099511628211ull; }
    return h;
}

static uint64_t text_id(const char *s)
{
    return s && *s ? hl_fmi_fnv1a(HL_FMI_FNV_START, s, strlen(s)) : 0;
}

static size_t state_bytes(size_t np, size_t nu, size_t ny, size_t ns)
{
    return (np + nu + ny) * sizeof(double) + ns;
}

static int same_shape(const hl_fmi_instance *x, const hl_fmi_state *st)
{
    const hl_fmi_model *m = x->model;
    return st->np == m->np && st->nu == m->nu && st->ny == m->ny && st->ns == x->ns;
}

/* a new state of these sizes, zeros (parts a core does not copy), in x's list when x owns its core */
static hl_fmi_state *state_new(hl_fmi_instance *x, size_t np, size_t nu, size_t ny, size_t ns)
{
    hl_fmi_state *st = calloc(1, sizeof *st + state_bytes(np, nu, ny, ns));
    if (!st) { hl_fmi_log(x, HL_FMI_ERROR, "%s: out of memory", x->fn); return NULL; }
    st->magic = HL_FMI_STATE_MAGIC;
    st->np = np; st->nu = nu; st->ny = ny; st->ns = ns;
    st->time = NAN;
    if (x->owns) {
        st->owner = x;
        st->next = x->states;
        if (x->states) x->states->prev = st;
        x->states = st;
    }
    return st;
}

hl_fmi_state *hl_fmi_state_check(hl_fmi_instance *x, void *st)
{
    hl_fmi_state *s = st;
    if (s && s->magic == HL_FMI_STATE_MAGIC) return s;
    hl_fmi_log(x, HL_FMI_ERROR, "%s: not a state of this FMU", x->fn);
    return NULL;
}

hl_fmi_state *hl_fmi_state_get(hl_fmi_instance *x, hl_fmi_state *reuse)
{
    const hl_fmi_model *m = x->model;
    if (x->mode != HL_MODE_STEP || x->failed || !x->core || !x->api->get_state) {
        hl_fmi_log(x, HL_FMI_ERROR, "%s: the FMU state can be taken only while the FMU is initialised "
                   "(after ExitInitializationMode, before Terminate, no error)", x->fn);
        return NULL;
    }
    hl_fmi_state *st = reuse;
    if (!(st && same_shape(x, st))) {
        st = state_new(x, m->np, m->nu, m->ny, x->ns);
        if (!st) return NULL;
        hl_fmi_state_free(reuse);
    }
    unsigned char *d = st->data;
    memcpy(d, x->p, m->np * sizeof(double)); d += m->np * sizeof(double);
    memcpy(d, x->u, m->nu * sizeof(double)); d += m->nu * sizeof(double);
    memcpy(d, x->y, m->ny * sizeof(double)); d += m->ny * sizeof(double);
    x->api->get_state(x->core, d);
    st->time = x->time;
    st->name_id = text_id(m->name);
    st->token_id = text_id(m->token);
    return st;
}

/* the state's identity and sizes against this instance: NULL if it fits, else why */
static const char *foreign(const hl_fmi_instance *x, const hl_fmi_state *st)
{
    const uint64_t name = text_id(x->model->name), token = text_id(x->model->token);
    if (name && st->name_id && st->name_id != name) return "it is a state of another model";
    if (token && st->token_id && st->token_id != token) return "it is a state of another build of this model (GUID)";
    if (!same_shape(x, st) || !x->api->set_state) return "its sizes are not this model's";
    return NULL;
}

/* the core's and the integrator's invariants of the state's core part: 0 if they hold */
static int core_state_refused(hl_fmi_instance *x, const unsigned char *core_part)
{
    char err[ERRLEN];
    if (!x->api->check_state || x->api->check_state(x->core, core_part, err, sizeof err) == 0) return 0;
    hl_fmi_log(x, HL_FMI_ERROR, "%s: %s: state refused: %s", x->fn, x->model->name, err);
    return 1;
}

int hl_fmi_state_set(hl_fmi_instance *x, const hl_fmi_state *st)
{
    const hl_fmi_model *m = x->model;
    const char *why = foreign(x, st);
    if (why || (!isnan(st->time) && !isfinite(st->time))) {
        hl_fmi_log(x, HL_FMI_ERROR, "%s: the state does not fit this model: %s (%lu, %lu, %lu, %lu bytes "
                   "instead of %lu, %lu, %lu, %lu)", x->fn, why ? why : "its time is not finite",
                   SIZES(st->np, st->nu, st->ny, st->ns), SIZES(m->np, m->nu, m->ny, x->ns));
        return HL_FMI_ERROR;
    }
    const size_t bp = m->np * sizeof(double);
    const unsigned char *d = st->data, *core_part = d + state_bytes(m->np, m->nu, m->ny, 0);
    if (x->core && core_state_refused(x, core_part)) return HL_FMI_ERROR;
    if (!x->core) {   /* terminated, reset or never initialised: a core from the restored parameters */
        char err[ERRLEN];
        if (x->init_key) memcpy(x->init_key, x->p, bp);   /* to put back if the state is refused */
        memcpy(x->p, d, bp);
        x->core = create_core(x, err, 0);
        if (!x->core) return hl_fmi_error(x, "%s: %s: %s", x->fn, m->name, err);
        if (core_state_refused(x, core_part)) {
            drop_core(x);
            if (x->init_key) memcpy(x->p, x->init_key, bp);
            return HL_FMI_ERROR;
        }
    }
    memcpy(x->p, d, bp); d += bp;
    memcpy(x->u, d, m->nu * sizeof(double)); d += m->nu * sizeof(double);
    memcpy(x->y, d, m->ny * sizeof(double));
    x->api->set_state(x->core, core_part);
    if (!isnan(st->time)) x->time = st->time;
    x->mode = HL_MODE_STEP;
    x->failed = 0;
    x->init_key_valid = 0;
    return HL_FMI_OK;
}

void hl_fmi_state_free(hl_fmi_state *st)
{
    if (!st) return;
    if (st->owner) {   /* out of its instance's list */
        if (st->prev) st->prev->next = st->next;
        else st->owner->states = st->next;
        if (st->next) st->next->prev = st->prev;
    }
    st->magic = 0;
    free(st);
}

size_t hl_fmi_state_serialized_size(const hl_fmi_state *st)
{
    return HL_FMI_SER_HEADER + state_bytes(st->np, st->nu, st->ny, st->ns);
}

/* the checksum of a serialized state: FNV-1a over every byte but the checksum's own */
static uint64_t ser_checksum(const unsigned char *buf, size_t n)
{
    const uint64_t h = hl_fmi_fnv1a(HL_FMI_FNV_START, buf, HL_FMI_SER_CHECKSUM_AT);
    return hl_fmi_fnv1a(h, buf + HL_FMI_SER_HEADER, n - HL_FMI_SER_HEADER);
}

int hl_fmi_state_serialize(hl_fmi_instance *x, const hl_fmi_state *st, unsigned char *buf, size_t n)
{
    const size_t bytes = state_bytes(st->np, st->nu, st->ny, st->ns);
    if (n < HL_FMI_SER_HEADER + bytes) {
        hl_fmi_log(x, HL_FMI_ERROR, "%s: buffer too small", x->fn);
        return HL_FMI_ERROR;
    }
    const uint32_t head[2] = {HL_FMI_STATE_MAGIC, HL_FMI_SER_VERSION};
    const uint64_t sz[6] = {st->np, st->nu, st->ny, st->ns, st->name_id, st->token_id};
    memcpy(buf, head, sizeof head);
    memcpy(buf + sizeof head, sz, sizeof sz);
    memcpy(buf + HL_FMI_SER_HEADER, st->data, bytes);
    const uint64_t sum = ser_checksum(buf, HL_FMI_SER_HEADER + bytes);
    memcpy(buf + HL_FMI_SER_CHECKSUM_AT, &sum, sizeof sum);
    return HL_FMI_OK;
}

/* why a serialized state is refused before anything is allocated: NULL if its header holds */
static const char *ser_refused(const unsigned char *buf, size_t n, uint64_t sz[6])
{
    uint32_t head[2] = {0, 0};
    uint64_t sum;
    if (n >= sizeof head) memcpy(head, buf, sizeof head);
    if (head[0] != HL_FMI_STATE_MAGIC) return "not a serialized state of a hydroleg FMU";
    if (n < HL_FMI_SER_HEADER) return "malformed state (truncated header)";
    if (head[1] != HL_FMI_SER_VERSION) return "serialized by another version of the state format";
    memcpy(sz, buf + 8, 6 * sizeof *sz);
    memcpy(&sum, buf + HL_FMI_SER_CHECKSUM_AT, sizeof sum);
    if (sz[0] > MAX_VARS || sz[1] > MAX_VARS || sz[2] > MAX_VARS || sz[3] > MAX_CORE_STATE
        || n != HL_FMI_SER_HEADER + state_bytes(sz[0], sz[1], sz[2], sz[3]))
        return "malformed state (sizes do not match its length)";
    if (sum != ser_checksum(buf, n)) return "damaged state (checksum mismatch)";
    return NULL;
}

/* match_model: identity and sizes must be this model's (0: checked later, when restored) */
hl_fmi_state *hl_fmi_state_deserialize(hl_fmi_instance *x, const unsigned char *buf, size_t n, int match_model)
{
    uint64_t sz[6];
    const char *why = ser_refused(buf, n, sz);
    if (why) {
        hl_fmi_log(x, HL_FMI_ERROR, "%s: %s", x->fn, why);
        return NULL;
    }
    hl_fmi_state *st = state_new(x, sz[0], sz[1], sz[2], sz[3]);
    if (!st) return NULL;
    st->name_id = sz[4];
    st->token_id = sz[5];   /* the time is not serialized: it is the importer's (NAN) */
    memcpy(st->data, buf + HL_FMI_SER_HEADER, n - HL_FMI_SER_HEADER);
    if (match_model && (why = foreign(x, st))) {
        hl_fmi_log(x, HL_FMI_ERROR, "%s: the serialized state is not one of model %s: %s (%lu, %lu, %lu, %lu bytes "
                   "instead of %lu, %lu, %lu, %lu)", x->fn, x->model->name, why, SIZES(st->np, st->nu, st->ny, st->ns),
                   SIZES(x->model->np, x->model->nu, x->model->ny, x->ns));
        hl_fmi_state_free(st);
        return NULL;
    }
    return st;
}
