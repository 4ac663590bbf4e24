/*
 * fmi3Functions.c -- FMI 3.0 co-simulation entry points of a native hydroleg FMU.
 *
 * The same FMI behaviour as fmi2Functions.c (hl_fmi.c does the work) with the
 * FMI 3.0 calls: Float64 / Int32 / Boolean variables, fmi3DoStep's
 * out-arguments, the instantiationToken check, fmi3EnterInitializationMode
 * taking the experiment, the independent variable `time` (value reference
 * nvr, after every table variable).  No event mode, no clocks, no model
 * exchange: those calls return fmi3Error with a log line.  No globals but
 * constant tables.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "hl_fmi.h"

extern const hl_fmi_model HL_FMI_MODEL;
extern const hl_fmi_core_api HL_FMI_CORE;

typedef struct {
    hl_fmi_instance x;
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
} Instance;

#define S_STEP HL_IN_STEP
#define S_GET (HL_IN_INIT | HL_IN_STEP | HL_IN_TERMINATED | HL_IN_ERROR)
#define S_SET (HL_IN_INSTANTIATED | HL_IN_INIT | HL_IN_STEP)
#define TIME_VR ((fmi3ValueReference)HL_FMI_MODEL.nvr)

static const char *const CATEGORIES[] = {"logAll", "logStatusWarning", "logStatusDiscard",
                                         "logStatusError", "logStatusFatal"};

static void logger3(void *env, int status, const char *category, const char *msg)
{
    Instance *s = env;
    if (s->logger) s->logger(s->env, (fmi3Status)status, category, msg);
}

#define BEGIN(fname, mask)                                                    \
    if (!instance) return fmi3Error;                                          \
    Instance *s = (Instance *)instance;                                       \
    hl_fmi_instance *x = &s->x;                                               \
    if (!hl_fmi_allowed(x, fname, mask)) return fmi3Error

#define NOT_NULL(p)                                                           \
    if (!(p)) {                                                               \
        hl_fmi_log(x, HL_FMI_ERROR, "%s: %s: argument %s must not be NULL", HL_FMI_MODEL.name, x->fn, #p); \
        return fmi3Error;                                                     \
    }

/* scalar variables only: one value per value reference */
#define SCALARS(nvr, nv)                                                      \
    if ((nvr) != (nv)) {                                                      \
        hl_fmi_log(x, HL_FMI_ERROR, "%s: %s: %lu values for %lu value references (all variables are scalars)", \
                   HL_FMI_MODEL.name, x->fn, (unsigned long)(nv), (unsigned long)(nvr)); \
        return fmi3Error;                                                     \
    }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resourcePath,
                                         fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
                                         size_t nRequired, fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback update)
{
    (void)name; (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)update;
    const char *why = NULL;
    if (!token || strcmp(token, HL_FMI_MODEL.token) != 0) why = "the instantiationToken does not match this FMU's";
    else if (eventModeUsed) why = "event mode is not supported (hasEventMode is false)";
    if (why) {
        if (logMessage) {
            char msg[512];
            snprintf(msg, sizeof msg, "%s: fmi3InstantiateCoSimulation: %s (expected %s)", HL_FMI_MODEL.name, why,
                     HL_FMI_MODEL.token);
            logMessage(env, fmi3Error, "logStatusError", msg);
        }
        return NULL;
    }
    Instance *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->logger = logMessage;
    s->env = env;
    if (hl_fmi_init(&s->x, &HL_FMI_MODEL, &HL_FMI_CORE, logger3, s, loggingOn) != HL_FMI_OK) {
        free(s);
        return NULL;
    }
    return s;
}

static fmi3Instance refuse(fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, const char *fn)
{
    if (logMessage) {
        char msg[256];
        snprintf(msg, sizeof msg, "%s: %s: this FMU supports co-simulation only", HL_FMI_MODEL.name, fn);
        logMessage(env, fmi3Error, "logStatusError", msg);
    }
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resourcePath,
                                          fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logMessage)
{
    (void)name; (void)token; (void)resourcePath; (void)visible; (void)loggingOn;
    return refuse(env, logMessage, "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resourcePath,
                                               fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock)
{
    (void)name; (void)token; (void)resourcePath; (void)visible; (void)loggingOn; (void)clockUpdate;
    (void)lock; (void)unlock;
    return refuse(env, logMessage, "fmi3InstantiateScheduledExecution");
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (!instance) return;
    Instance *s = (Instance *)instance;
    hl_fmi_release(&s->x);
    free(s);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[])
{
    BEGIN("fmi3SetDebugLogging", HL_IN_ANY);
    for (size_t i = 0; i < n; ++i) {
        size_t k = 0;
        while (k < 5 && !(categories && categories[i] && strcmp(categories[i], CATEGORIES[k]) == 0)) ++k;
        if (k == 5) {
            hl_fmi_log(x, HL_FMI_ERROR, "%s: fmi3SetDebugLogging: unknown log category %s", HL_FMI_MODEL.name,
                       categories && categories[i] ? categories[i] : "(null)");
            return fmi3Error;
        }
    }
    x->logging_on = on;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean sd, fmi3Float64 t1)
{
    BEGIN("fmi3EnterInitializationMode", HL_IN_INSTANTIATED);
    (void)td; (void)tol;
    const int rc = hl_fmi_setup(x, t0, sd != fmi3False, t1);
    if (rc != HL_FMI_OK) return (fmi3Status)rc;
    return (fmi3Status)hl_fmi_enter_init(x, t0);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN("fmi3ExitInitializationMode", HL_IN_INIT);
    return (fmi3Status)hl_fmi_exit_init(x);
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN("fmi3Terminate", S_STEP);
    return (fmi3Status)hl_fmi_terminate(x);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN("fmi3Reset", HL_IN_ANY);
    hl_fmi_reset(x);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    BEGIN("fmi3DoStep", S_STEP);
    (void)noSetPrior;
    NOT_NULL(eventHandlingNeeded); NOT_NULL(terminateSimulation); NOT_NULL(earlyReturn); NOT_NULL(lastSuccessfulTime);
    const int st = hl_fmi_do_step(x, t, h);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = st <= HL_FMI_WARNING ? x->time : t;
    return (fmi3Status)st;
}

/* ------------------------------------------------------------------ variables */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv)
{
    BEGIN("fmi3GetFloat64", S_GET);
    SCALARS(nvr, nv);
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] == TIME_VR) v[i] = x->time;
        else if (hl_fmi_get_value(x, vr[i], &v[i], 'R') != HL_FMI_OK) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[], size_t nv)
{
    BEGIN("fmi3SetFloat64", S_SET);
    SCALARS(nvr, nv);
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] == TIME_VR)
            return (fmi3Status)hl_fmi_error(x, "%s: variable time is the independent variable and cannot be set",
                                            HL_FMI_MODEL.name);
    }
    return (fmi3Status)hl_fmi_set_reals(x, vr, nvr, v);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nv)
{
    BEGIN("fmi3GetInt32", S_GET);
    SCALARS(nvr, nv);
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < nvr; ++i) {
        double d;
        if (hl_fmi_get_value(x, vr[i], &d, 'I') != HL_FMI_OK) return fmi3Error;
        v[i] = (fmi3Int32)d;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[], size_t nv)
{
    BEGIN("fmi3SetInt32", S_SET);
    SCALARS(nvr, nv);
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < nvr; ++i)
        if (hl_fmi_set_value(x, vr[i], (double)v[i], 'I') != HL_FMI_OK) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean v[], size_t nv)
{
    BEGIN("fmi3GetBoolean", S_GET);
    SCALARS(nvr, nv);
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < nvr; ++i) {
        double d;
        if (hl_fmi_get_value(x, vr[i], &d, 'B') != HL_FMI_OK) return fmi3Error;
        v[i] = d != 0.0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean v[], size_t nv)
{
    BEGIN("fmi3SetBoolean", S_SET);
    SCALARS(nvr, nv);
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < nvr; ++i)
        if (hl_fmi_set_value(x, vr[i], v[i] ? 1.0 : 0.0, 'B') != HL_FMI_OK) return fmi3Error;
    return fmi3OK;
}

/* Generated signatures below name arguments they do not use. */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif

/* types this FMU has no variable of: only the empty call succeeds */
static fmi3Status no_such_type(hl_fmi_instance *x, const char *type, const fmi3ValueReference vr[], size_t nvr)
{
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)hl_fmi_error(x, "%s: %s: no %s variable with value reference %u", HL_FMI_MODEL.name, x->fn,
                                    type, vr ? (unsigned)vr[0] : 0u);
}

#define NO_TYPE(fname, mask, type, ...)                                       \
    fmi3Status fname(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, __VA_ARGS__) \
    {                                                                         \
        BEGIN(#fname, mask);                                                  \
        return no_such_type(x, type, vr, nvr);                                \
    }

NO_TYPE(fmi3GetFloat32, S_GET, "Float32", fmi3Float32 v[], size_t nv)
NO_TYPE(fmi3GetInt8, S_GET, "Int8", fmi3Int8 v[], size_t nv)
NO_TYPE(fmi3GetUInt8, S_GET, "UInt8", fmi3UInt8 v[], size_t nv)
NO_TYPE(fmi3GetInt16, S_GET, "Int16", fmi3Int16 v[], size_t nv)
NO_TYPE(fmi3GetUInt16, S_GET, "UInt16", fmi3UInt16 v[], size_t nv)
NO_TYPE(fmi3GetUInt32, S_GET, "UInt32", fmi3UInt32 v[], size_t nv)
NO_TYPE(fmi3GetInt64, S_GET, "Int64", fmi3Int64 v[], size_t nv)
NO_TYPE(fmi3GetUInt64, S_GET, "UInt64", fmi3UInt64 v[], size_t nv)
NO_TYPE(fmi3GetString, S_GET, "String", fmi3String v[], size_t nv)
NO_TYPE(fmi3GetBinary, S_GET, "Binary", size_t sizes[], fmi3Binary v[], size_t nv)
NO_TYPE(fmi3GetClock, S_GET, "Clock", fmi3Clock v[])
NO_TYPE(fmi3SetFloat32, S_SET, "Float32", const fmi3Float32 v[], size_t nv)
NO_TYPE(fmi3SetInt8, S_SET, "Int8", const fmi3Int8 v[], size_t nv)
NO_TYPE(fmi3SetUInt8, S_SET, "UInt8", const fmi3UInt8 v[], size_t nv)
NO_TYPE(fmi3SetInt16, S_SET, "Int16", const fmi3Int16 v[], size_t nv)
NO_TYPE(fmi3SetUInt16, S_SET, "UInt16", const fmi3UInt16 v[], size_t nv)
NO_TYPE(fmi3SetUInt32, S_SET, "UInt32", const fmi3UInt32 v[], size_t nv)
NO_TYPE(fmi3SetInt64, S_SET, "Int64", const fmi3Int64 v[], size_t nv)
NO_TYPE(fmi3SetUInt64, S_SET, "UInt64", const fmi3UInt64 v[], size_t nv)
NO_TYPE(fmi3SetString, S_SET, "String", const fmi3String v[], size_t nv)
NO_TYPE(fmi3SetBinary, S_SET, "Binary", const size_t sizes[], const fmi3Binary v[], size_t nv)
NO_TYPE(fmi3SetClock, S_SET, "Clock", const fmi3Clock v[])

/* ------------------------------------------------------------------ FMU state */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *st)
{
    BEGIN("fmi3GetFMUState", HL_IN_ANY);
    NOT_NULL(st);
    hl_fmi_state *old = NULL;
    if (*st && !(old = hl_fmi_state_check(x, *st))) return fmi3Error;
    hl_fmi_state *now = hl_fmi_state_get(x, old);
    if (!now) return fmi3Error;
    *st = now;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState st)
{
    BEGIN("fmi3SetFMUState", HL_IN_ANY);
    hl_fmi_state *hs = hl_fmi_state_check(x, st);
    if (!hs) return fmi3Error;
    return (fmi3Status)hl_fmi_state_set(x, hs);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *st)
{
    BEGIN("fmi3FreeFMUState", HL_IN_ANY);
    NOT_NULL(st);
    if (!*st) return fmi3OK;
    hl_fmi_state *hs = hl_fmi_state_check(x, *st);
    if (!hs) return fmi3Error;
    hl_fmi_state_free(hs);
    *st = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState st, size_t *n)
{
    BEGIN("fmi3SerializedFMUStateSize", HL_IN_ANY);
    NOT_NULL(n);
    hl_fmi_state *hs = hl_fmi_state_check(x, st);
    if (!hs) return fmi3Error;
    *n = hl_fmi_state_serialized_size(hs);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState st, fmi3Byte b[], size_t n)
{
    BEGIN("fmi3SerializeFMUState", HL_IN_ANY);
    NOT_NULL(b);
    hl_fmi_state *hs = hl_fmi_state_check(x, st);
    if (!hs) return fmi3Error;
    return (fmi3Status)hl_fmi_state_serialize(x, hs, b, n);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte b[], size_t n, fmi3FMUState *st)
{
    BEGIN("fmi3DeserializeFMUState", HL_IN_ANY);
    NOT_NULL(b); NOT_NULL(st);
    hl_fmi_state *hs = hl_fmi_state_deserialize(x, b, n, 1);
    if (!hs) return fmi3Error;
    *st = hs;
    return fmi3OK;
}

/* ------------------------------------------------------------------ not supported */
#define UNSUPPORTED(fname, why, ...)                                          \
    fmi3Status fname(fmi3Instance instance, __VA_ARGS__)                      \
    {                                                                         \
        BEGIN(#fname, HL_IN_ANY);                                             \
        return (fmi3Status)hl_fmi_unsupported(x, #fname, why);                \
    }
#define UNSUPPORTED0(fname, why)                                              \
    fmi3Status fname(fmi3Instance instance)                                   \
    {                                                                         \
        BEGIN(#fname, HL_IN_ANY);                                             \
        return (fmi3Status)hl_fmi_unsupported(x, #fname, why);                \
    }

#define NO_EVENTS "hasEventMode is false"
#define NO_CLOCKS "the FMU has no clocks"
#define NO_ME "the FMU supports co-simulation only"
#define NO_DER "providesDirectionalDerivatives and providesAdjointDerivatives are false"

UNSUPPORTED0(fmi3EnterEventMode, NO_EVENTS)
UNSUPPORTED0(fmi3EnterStepMode, NO_EVENTS)
UNSUPPORTED0(fmi3EvaluateDiscreteStates, NO_EVENTS)
UNSUPPORTED(fmi3UpdateDiscreteStates, NO_EVENTS, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *c, fmi3Boolean *d,
            fmi3Boolean *e, fmi3Float64 *f)
UNSUPPORTED0(fmi3EnterConfigurationMode, "the FMU has no structural parameters")
UNSUPPORTED0(fmi3ExitConfigurationMode, "the FMU has no structural parameters")
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "providesPerElementDependencies is false; see the ModelStructure",
            fmi3ValueReference vr, size_t *n)
UNSUPPORTED(fmi3GetVariableDependencies, "providesPerElementDependencies is false; see the ModelStructure",
            fmi3ValueReference dep, size_t a[], fmi3ValueReference b[], size_t c[], fmi3DependencyKind d[], size_t n)
UNSUPPORTED(fmi3GetDirectionalDerivative, NO_DER, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],
            size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[], size_t nsens)
UNSUPPORTED(fmi3GetAdjointDerivative, NO_DER, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],
            size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[], size_t nsens)
UNSUPPORTED(fmi3GetOutputDerivatives, "maxOutputDerivativeOrder is 0", const fmi3ValueReference vr[], size_t nvr,
            const fmi3Int32 orders[], fmi3Float64 v[], size_t nv)
UNSUPPORTED(fmi3GetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, fmi3Float64 a[],
            fmi3IntervalQualifier q[])
UNSUPPORTED(fmi3GetIntervalFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, fmi3UInt64 a[],
            fmi3UInt64 b[], fmi3IntervalQualifier q[])
UNSUPPORTED(fmi3GetShiftDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, fmi3Float64 a[])
UNSUPPORTED(fmi3GetShiftFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, fmi3UInt64 a[], fmi3UInt64 b[])
UNSUPPORTED(fmi3SetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, const fmi3Float64 a[])
UNSUPPORTED(fmi3SetIntervalFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 a[],
            const fmi3UInt64 b[])
UNSUPPORTED(fmi3SetShiftDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, const fmi3Float64 a[])
UNSUPPORTED(fmi3SetShiftFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 a[],
            const fmi3UInt64 b[])
UNSUPPORTED(fmi3ActivateModelPartition, NO_CLOCKS, fmi3ValueReference clock, fmi3Float64 t)
UNSUPPORTED0(fmi3EnterContinuousTimeMode, NO_ME)
UNSUPPORTED(fmi3CompletedIntegratorStep, NO_ME, fmi3Boolean nsp, fmi3Boolean *a, fmi3Boolean *b)
UNSUPPORTED(fmi3SetTime, NO_ME, fmi3Float64 t)
UNSUPPORTED(fmi3SetContinuousStates, NO_ME, const fmi3Float64 v[], size_t n)
UNSUPPORTED(fmi3GetContinuousStateDerivatives, NO_ME, fmi3Float64 v[], size_t n)
UNSUPPORTED(fmi3GetEventIndicators, NO_ME, fmi3Float64 v[], size_t n)
UNSUPPORTED(fmi3GetContinuousStates, NO_ME, fmi3Float64 v[], size_t n)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, NO_ME, fmi3Float64 v[], size_t n)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, NO_ME, size_t *n)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, NO_ME, size_t *n)
