/*
 * hl_fmi.h -- the FMI behaviour of every hydroleg FMU, written once.
 *
 * Pure C99, model-agnostic, no FMI headers: the FMI 2.0 layer
 * (fmi2Functions.c), the FMI 3.0 layer (fmi3Functions.c) and the C fast path
 * of the pythonfmu shim (fmus/shim/fmi2_shim.c) all drive a component core
 * through this one instance type.  What a core is comes in two constant
 * tables: the model (name, token, buffer sizes, the value-reference map,
 * start values) and the core's functions (hl_core.h, linked or resolved with
 * dlsym).  See README.md next to this file for the semantics, the state
 * machine and the serialized FMU state layout.
 *
 * No globals: every piece of run-time data lives in an hl_fmi_instance, so
 * two instances may run in two threads at once.
 */
#ifndef HL_FMI_H
#define HL_FMI_H

#include <stddef.h>
#include <stdint.h>

/* status codes: the numbers of fmi2Status and fmi3Status */
enum { HL_FMI_OK = 0, HL_FMI_WARNING = 1, HL_FMI_DISCARD = 2, HL_FMI_ERROR = 3, HL_FMI_FATAL = 4 };

/* the core's "step done, with a plausibility warning" code (HL_WARN of
 * components/common/hl_core.h): doStep logs the core's message as a warning
 * and returns HL_FMI_WARNING */
#define HL_CORE_WARN 4

/* modes of the state machine; "error" is the failed flag on top of a mode */
typedef enum { HL_MODE_INSTANTIATED = 0, HL_MODE_INIT = 1, HL_MODE_STEP = 2, HL_MODE_TERMINATED = 3 } hl_fmi_mode;

/* bit masks of the modes (and of the error state) for hl_fmi_allowed */
#define HL_IN_INSTANTIATED (1u << HL_MODE_INSTANTIATED)
#define HL_IN_INIT (1u << HL_MODE_INIT)
#define HL_IN_STEP (1u << HL_MODE_STEP)
#define HL_IN_TERMINATED (1u << HL_MODE_TERMINATED)
#define HL_IN_ERROR (1u << 4)
#define HL_IN_ANY (HL_IN_INSTANTIATED | HL_IN_INIT | HL_IN_STEP | HL_IN_TERMINATED | HL_IN_ERROR)

struct hl_core;   /* hl_core.h; opaque here */

/* one value reference: which buffer, which index, which FMI type */
typedef struct {
    const char *name;   /* variable name (NULL: unknown, e.g. in the shim)       */
    char buf;           /* 'p' parameter, 'u' input, 'y' output or calculated,
                           0: not served by this layer                          */
    char type;          /* 'R' Real / Float64, 'I' Integer / Int32, 'B' Boolean */
    unsigned index;     /* index into that buffer                               */
} hl_fmi_var;

/* the functions of one component core (components/common/hl_core.h) */
typedef struct {
    struct hl_core *(*create)(const double *params, char *err, size_t errlen);
    void (*destroy)(struct hl_core *c);
    int (*step)(struct hl_core *c, double t, double h, const double *u, double *y);
    int (*outputs)(struct hl_core *c, const double *u, double *y);
    const char *(*last_error)(const struct hl_core *c);
    int (*check_param)(int index, double value, char *err, size_t errlen);  /* NULL: none */
    size_t (*state_size)(void);                                              /* NULL: no FMU state */
    void (*get_state)(const struct hl_core *c, void *buf);
    void (*set_state)(struct hl_core *c, const void *buf);
    int (*check_inputs)(const double *u, char *err, size_t errlen);          /* NULL: the core's own */
    /* is the core state buf (hl_get_state's bytes) one this core can run?  0, or non-zero
     * with the reason in err (hl_check_state of hl_core.h); the shim resolves it too */
    int (*check_state)(const struct hl_core *c, const void *buf, char *err, size_t errlen);
} hl_fmi_core_api;

/* the constants of one model */
typedef struct {
    const char *name;          /* model identifier, starts every error message     */
    const char *token;         /* FMI 2 GUID / FMI 3 instantiationToken            */
    size_t np, nu, ny;         /* lengths of the parameter, input, output buffers  */
    size_t nvr;                /* value references 0 .. nvr - 1                    */
    const hl_fmi_var *vars;    /* nvr entries                                      */
    const double *p_start;     /* np start values (NULL: zeros)                    */
    const double *u_start;     /* nu start values (NULL: zeros)                    */
} hl_fmi_model;

/* message already formatted; status as above; category e.g. "logStatusError" */
typedef void (*hl_fmi_logger)(void *env, int status, const char *category, const char *message);

struct hl_fmi_state;

typedef struct hl_fmi_instance {
    const hl_fmi_model *model;
    const hl_fmi_core_api *api;
    struct hl_core *core;
    double *p, *u, *y;
    int owns;                  /* 1: buffers and core are this instance's (native);
                                  0: borrowed from the Python slave (the shim)      */
    hl_fmi_mode mode;
    int failed;                /* an error was reported: the FMI "error" state      */
    int logging_on;            /* debug logging: also messages below warning        */
    double time;               /* end of the last doStep (FMI 3 independent variable) */
    size_t ns;                 /* bytes of the core state                           */
    hl_fmi_logger log;
    void *log_env;
    const char *fn;            /* name of the FMI function running (log messages)   */
    double *init_key;          /* p and u at the last provisional creation          */
    int init_key_valid;
    struct hl_fmi_state *states;   /* the FMU states this instance allocated and the
                                      importer has not freed (owns = 1 only): freed by
                                      hl_fmi_release (FMI 2.0: FreeInstance frees them) */
} hl_fmi_instance;

/* an FMU state: the buffers and the core's state struct */
typedef struct hl_fmi_state {
    uint32_t magic;            /* HL_FMI_STATE_MAGIC while alive                    */
    double time;
    size_t np, nu, ny, ns;
    uint64_t name_id;          /* hl_fmi_fnv1a of the model name                    */
    uint64_t token_id;         /* hl_fmi_fnv1a of the GUID / token, 0: not known    */
    hl_fmi_instance *owner;    /* the instance whose list holds it (NULL: none)     */
    struct hl_fmi_state *prev, *next;
    unsigned char data[];      /* p, u, y (doubles), then ns bytes of core state    */
} hl_fmi_state;

#define HL_FMI_STATE_MAGIC 0x53464c48u   /* "HLFS" */
/* the serialized layout (README.md): "HLFS", format version (uint32), np, nu, ny, ns,
 * name id, token id, checksum (uint64 each), then the body */
#define HL_FMI_SER_VERSION 2u
#define HL_FMI_SER_HEADER (4 + 4 + 4 * 8 + 3 * 8)
#define HL_FMI_SER_CHECKSUM_AT (4 + 4 + 4 * 8 + 2 * 8)

/* Bounds of the time arguments (issue 32), so that no call hangs or loses time:
 * start and stop times finite, within +-HL_FMI_TIME_MAX, stop >= start; doStep's
 * currentCommunicationPoint t and step h finite, h >= 0, |t| and t + h within
 * HL_FMI_TIME_MAX, and h = 0 or h >= HL_FMI_STEP_RESOLUTION |t| (2^-40 |t|, ~4096 ulp(t):
 * a step below it would not move t, or move it by a few rounding units).
 * HL_FMI_TIME_MAX = 1e12 s (~31700 years): no simulation's time; at 1e12 s ulp(t) is
 * 1.2e-4 s, the size of the communication steps these models are made for. */
#define HL_FMI_TIME_MAX 1.0e12
#define HL_FMI_STEP_RESOLUTION 9.094947017729282e-13
/* why those bounds refuse a setup's times / a doStep's (NULL: they hold); the one place they
 * are written: hl_fmi_setup and hl_fmi_do_step use them, and the pythonfmu shim for every
 * call it forwards to the Python slave */
const char *hl_fmi_setup_refusal(double start_time, int stop_defined, double stop_time);
const char *hl_fmi_step_refusal(double t, double h);

/* FNV-1a, 64 bits, of n bytes, continuing from h (start: HL_FMI_FNV_START) */
#define HL_FMI_FNV_START 14695981039346656037ull
uint64_t hl_fmi_fnv1a(uint64_t h, const void *p, size_t n);

/* life cycle */
int hl_fmi_init(hl_fmi_instance *x, const hl_fmi_model *m, const hl_fmi_core_api *api,
                hl_fmi_logger log, void *env, int logging_on);
void hl_fmi_borrow(hl_fmi_instance *x, const hl_fmi_model *m, const hl_fmi_core_api *api,
                   struct hl_core *core, double *p, double *u, double *y);
void hl_fmi_release(hl_fmi_instance *x);
void hl_fmi_reset(hl_fmi_instance *x);
int hl_fmi_setup(hl_fmi_instance *x, double start_time, int stop_defined, double stop_time);
int hl_fmi_enter_init(hl_fmi_instance *x, double start_time);
int hl_fmi_exit_init(hl_fmi_instance *x);
int hl_fmi_do_step(hl_fmi_instance *x, double t, double h);
int hl_fmi_terminate(hl_fmi_instance *x);

/* state machine and messages */
int hl_fmi_allowed(hl_fmi_instance *x, const char *fn, unsigned mask);
const char *hl_fmi_mode_name(const hl_fmi_instance *x);
void hl_fmi_log(hl_fmi_instance *x, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
int hl_fmi_error(hl_fmi_instance *x, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
int hl_fmi_unsupported(hl_fmi_instance *x, const char *fn, const char *why);

/* variables by value reference: type is 'R', 'I' or 'B' (values as doubles) */
int hl_fmi_covers(const hl_fmi_instance *x, const uint32_t vr[], size_t n, char want);
int hl_fmi_set_value(hl_fmi_instance *x, uint32_t vr, double v, char type);
int hl_fmi_get_value(hl_fmi_instance *x, uint32_t vr, double *v, char type);
int hl_fmi_set_reals(hl_fmi_instance *x, const uint32_t vr[], size_t n, const double v[]);
int hl_fmi_get_reals(hl_fmi_instance *x, const uint32_t vr[], size_t n, double v[]);
/* the hot path, one pass over vr each: every vr a Real input of this layer, its value into
 * the input buffer (1), else 0 at the first that is not, nothing reported and the inputs
 * before it written (what a per-value set writes too); in step mode every vr a Real this
 * layer serves read into v (1), else 0, nothing reported and v partly written
 * (hl_fmi_get_reals then reads or reports each) */
int hl_fmi_put_inputs(hl_fmi_instance *x, const uint32_t vr[], size_t n, const double v[]);
int hl_fmi_get_reals_step(const hl_fmi_instance *x, const uint32_t vr[], size_t n, double v[]);

/* FMU state */
hl_fmi_state *hl_fmi_state_get(hl_fmi_instance *x, hl_fmi_state *reuse);
int hl_fmi_state_set(hl_fmi_instance *x, const hl_fmi_state *st);
void hl_fmi_state_free(hl_fmi_state *st);
hl_fmi_state *hl_fmi_state_check(hl_fmi_instance *x, void *st);
size_t hl_fmi_state_serialized_size(const hl_fmi_state *st);
int hl_fmi_state_serialize(hl_fmi_instance *x, const hl_fmi_state *st, unsigned char *buf, size_t n);
hl_fmi_state *hl_fmi_state_deserialize(hl_fmi_instance *x, const unsigned char *buf, size_t n, int match_model);

#endif /* HL_FMI_H */
