/*
 * fmi2Functions.c -- FMI 2.0 co-simulation entry points of a native hydroleg FMU.
 *
 * A thin layer: the FMI behaviour (variables, range checks, doStep, the
 * provisional core of initialization mode, FMU state) is hl_fmi.c's; this
 * file maps the FMI 2.0 calls, types and state machine onto it.  The model
 * comes from the generated <Model>_fmi.c (HL_FMI_MODEL, HL_FMI_CORE).  No
 * globals but constant tables: instances are independent (threads).
 * Exported names are the plain fmi2... ones (no FMI2_FUNCTION_PREFIX).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hl_fmi.h"

extern const hl_fmi_model HL_FMI_MODEL;
extern const hl_fmi_core_api HL_FMI_CORE;

typedef struct {
    hl_fmi_instance x;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char name[256];
} Instance;

/* allowed states of each call (FMI 2.0 section 4.2.4, co-simulation) */
#define S_SETUP HL_IN_INSTANTIATED
#define S_EXIT_INIT HL_IN_INIT
#define S_STEP HL_IN_STEP
#define S_GET (HL_IN_INIT | HL_IN_STEP | HL_IN_TERMINATED | HL_IN_ERROR)
#define S_SET (HL_IN_INSTANTIATED | HL_IN_INIT | HL_IN_STEP)

static const char *const CATEGORIES[] = {"logAll", "logStatusWarning", "logStatusDiscard",
                                         "logStatusError", "logStatusFatal"};

/* FMI 2 loggers take a format: hand over the text with '%' doubled */
static void logger2(void *env, int status, const char *category, const char *msg)
{
    Instance *s = env;
    if (!s->logger) return;
    char esc[2048];
    size_t j = 0;
    for (size_t i = 0; msg[i] && j + 2 < sizeof esc; ++i) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = '\0';
    s->logger(s->env, s->name, (fmi2Status)status, category, esc);
}

#define BEGIN(fname, mask)                                                    \
    if (!c) return fmi2Error;                                                 \
    Instance *s = (Instance *)c;                                              \
    hl_fmi_instance *x = &s->x;                                               \
    if (!hl_fmi_allowed(x, fname, mask)) return fmi2Error

#define NOT_NULL(p)                                                           \
    if (!(p)) {                                                               \
        hl_fmi_log(x, HL_FMI_ERROR, "%s: %s: argument %s must not be NULL", HL_FMI_MODEL.name, x->fn, #p); \
        return fmi2Error;                                                     \
    }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)resources; (void)visible;
    if (!functions) return NULL;
    const char *why = NULL;
    if (type != fmi2CoSimulation) why = "this FMU supports co-simulation only";
    else if (!guid || strcmp(guid, HL_FMI_MODEL.token) != 0) why = "the GUID does not match this FMU's";
    if (why) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name ? name : "", fmi2Error, "logStatusError",
                              "%s: fmi2Instantiate: %s (expected GUID %s)", HL_FMI_MODEL.name, why, HL_FMI_MODEL.token);
        return NULL;
    }
    Instance *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->logger = functions->logger;
    s->env = functions->componentEnvironment;
    snprintf(s->name, sizeof s->name, "%s", name ? name : "");
    if (hl_fmi_init(&s->x, &HL_FMI_MODEL, &HL_FMI_CORE, logger2, s, loggingOn) != HL_FMI_OK) {
        free(s);
        return NULL;
    }
    return s;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    Instance *s = (Instance *)c;
    hl_fmi_release(&s->x);
    free(s);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    BEGIN("fmi2SetDebugLogging", HL_IN_ANY);
    for (size_t i = 0; i < n; ++i) {
        size_t k = 0;
        while (k < 5 && !(categories && categories[i] && strcmp(categories[i], CATEGORIES[k]) == 0)) ++k;
        if (k == 5) {
            hl_fmi_log(x, HL_FMI_ERROR, "%s: fmi2SetDebugLogging: unknown log category %s", HL_FMI_MODEL.name,
                       categories && categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    x->logging_on = on != fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1)
{
    BEGIN("fmi2SetupExperiment", S_SETUP);
    (void)td; (void)tol;
    return (fmi2Status)hl_fmi_setup(x, t0, sd != fmi2False, t1);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN("fmi2EnterInitializationMode", HL_IN_INSTANTIATED);
    return (fmi2Status)hl_fmi_enter_init(x, x->time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN("fmi2ExitInitializationMode", S_EXIT_INIT);
    return (fmi2Status)hl_fmi_exit_init(x);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN("fmi2Terminate", S_STEP);
    return (fmi2Status)hl_fmi_terminate(x);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN("fmi2Reset", HL_IN_ANY);
    hl_fmi_reset(x);
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    BEGIN("fmi2DoStep", S_STEP);
    (void)noSetPrior;
    return (fmi2Status)hl_fmi_do_step(x, t, h);
}

/* ------------------------------------------------------------------ variables */
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    BEGIN("fmi2SetReal", S_SET);
    if (n == 0) return fmi2OK;
    NOT_NULL(vr); NOT_NULL(v);
    return (fmi2Status)hl_fmi_set_reals(x, vr, n, v);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    BEGIN("fmi2GetReal", S_GET);
    if (n == 0) return fmi2OK;
    NOT_NULL(vr); NOT_NULL(v);
    return (fmi2Status)hl_fmi_get_reals(x, vr, n, v);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    BEGIN("fmi2SetInteger", S_SET);
    if (n == 0) return fmi2OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < n; ++i)
        if (hl_fmi_set_value(x, vr[i], (double)v[i], 'I') != HL_FMI_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    BEGIN("fmi2GetInteger", S_GET);
    if (n == 0) return fmi2OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < n; ++i) {
        double d;
        if (hl_fmi_get_value(x, vr[i], &d, 'I') != HL_FMI_OK) return fmi2Error;
        v[i] = (fmi2Integer)d;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    BEGIN("fmi2SetBoolean", S_SET);
    if (n == 0) return fmi2OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < n; ++i)
        if (hl_fmi_set_value(x, vr[i], v[i] ? 1.0 : 0.0, 'B') != HL_FMI_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    BEGIN("fmi2GetBoolean", S_GET);
    if (n == 0) return fmi2OK;
    NOT_NULL(vr); NOT_NULL(v);
    for (size_t i = 0; i < n; ++i) {
        double d;
        if (hl_fmi_get_value(x, vr[i], &d, 'B') != HL_FMI_OK) return fmi2Error;
        v[i] = d != 0.0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

/* no String variables: any value reference is unknown */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    BEGIN("fmi2GetString", S_GET);
    (void)v;
    if (n == 0) return fmi2OK;
    NOT_NULL(vr);
    return (fmi2Status)hl_fmi_error(x, "%s: no String variable with value reference %u", HL_FMI_MODEL.name, (unsigned)vr[0]);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    BEGIN("fmi2SetString", S_SET);
    (void)v;
    if (n == 0) return fmi2OK;
    NOT_NULL(vr);
    return (fmi2Status)hl_fmi_error(x, "%s: no String variable with value reference %u", HL_FMI_MODEL.name, (unsigned)vr[0]);
}

/* ------------------------------------------------------------------ FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    BEGIN("fmi2GetFMUstate", HL_IN_ANY);
    NOT_NULL(st);
    hl_fmi_state *old = NULL;
    if (*st && !(old = hl_fmi_state_check(x, *st))) return fmi2Error;
    hl_fmi_state *now = hl_fmi_state_get(x, old);
    if (!now) return fmi2Error;
    *st = now;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st)
{
    BEGIN("fmi2SetFMUstate", HL_IN_ANY);
    hl_fmi_state *hs = hl_fmi_state_check(x, st);
    if (!hs) return fmi2Error;
    return (fmi2Status)hl_fmi_state_set(x, hs);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    BEGIN("fmi2FreeFMUstate", HL_IN_ANY);
    NOT_NULL(st);
    if (!*st) return fmi2OK;
    hl_fmi_state *hs = hl_fmi_state_check(x, *st);
    if (!hs) return fmi2Error;
    hl_fmi_state_free(hs);
    *st = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n)
{
    BEGIN("fmi2SerializedFMUstateSize", HL_IN_ANY);
    NOT_NULL(n);
    hl_fmi_state *hs = hl_fmi_state_check(x, st);
    if (!hs) return fmi2Error;
    *n = hl_fmi_state_serialized_size(hs);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n)
{
    BEGIN("fmi2SerializeFMUstate", HL_IN_ANY);
    NOT_NULL(b);
    hl_fmi_state *hs = hl_fmi_state_check(x, st);
    if (!hs) return fmi2Error;
    return (fmi2Status)hl_fmi_state_serialize(x, hs, (unsigned char *)b, n);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st)
{
    BEGIN("fmi2DeSerializeFMUstate", HL_IN_ANY);
    NOT_NULL(b); NOT_NULL(st);
    hl_fmi_state *hs = hl_fmi_state_deserialize(x, (const unsigned char *)b, n, 1);
    if (!hs) return fmi2Error;
    *st = hs;   /* a new state: whatever *st held stays the importer's to free */
    return fmi2OK;
}

/* ------------------------------------------------------------------ status */
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    BEGIN("fmi2GetRealStatus", S_STEP | HL_IN_TERMINATED | HL_IN_ERROR);
    NOT_NULL(v);
    if (k != fmi2LastSuccessfulTime)
        return (fmi2Status)hl_fmi_unsupported(x, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime");
    *v = x->time;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    BEGIN("fmi2GetBooleanStatus", S_STEP | HL_IN_TERMINATED | HL_IN_ERROR);
    NOT_NULL(v);
    if (k != fmi2Terminated)
        return (fmi2Status)hl_fmi_unsupported(x, "fmi2GetBooleanStatus", "only fmi2Terminated");
    *v = fmi2False;   /* the FMU never asks to end the simulation */
    return fmi2OK;
}

/* ------------------------------------------------------------------ not supported */
#define UNSUPPORTED(fname, why, params, uses)                                 \
    fmi2Status fname params                                                   \
    {                                                                         \
        BEGIN(#fname, HL_IN_ANY);                                             \
        uses;                                                                 \
        return (fmi2Status)hl_fmi_unsupported(x, #fname, why);                \
    }

UNSUPPORTED(fmi2GetDirectionalDerivative, "providesDirectionalDerivative is false",
            (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference k[], size_t nk,
             const fmi2Real dk[], fmi2Real du[]), ((void)u, (void)nu, (void)k, (void)nk, (void)dk, (void)du))
UNSUPPORTED(fmi2SetRealInputDerivatives, "canInterpolateInputs is false",
            (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]),
            ((void)vr, (void)n, (void)o, (void)v))
UNSUPPORTED(fmi2GetRealOutputDerivatives, "maxOutputDerivativeOrder is 0",
            (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]),
            ((void)vr, (void)n, (void)o, (void)v))
UNSUPPORTED(fmi2CancelStep, "fmi2DoStep never returns fmi2Pending", (fmi2Component c), (void)0)
UNSUPPORTED(fmi2GetStatus, "fmi2DoStep never returns fmi2Pending",
            (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), ((void)k, (void)v))
UNSUPPORTED(fmi2GetIntegerStatus, "no Integer status is defined",
            (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), ((void)k, (void)v))
UNSUPPORTED(fmi2GetStringStatus, "fmi2DoStep never returns fmi2Pending",
            (fmi2Component c, const fmi2StatusKind k, fmi2String *v), ((void)k, (void)v))
