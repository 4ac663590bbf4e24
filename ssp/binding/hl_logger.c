/*
 * hl_logger.c -- the variadic FMI 2.0 logger of ssp/binding (a ctypes callback cannot be
 * variadic).
 *
 * hl_fmi2_logger is the fmi2CallbackLogger every FMI 2.0 instance of ours is given; its
 * componentEnvironment points to that instance's own hl_log_env (one per instance, owned by
 * the Python Instance, ssp/binding/instance.py).  It formats the message with vsnprintf and
 * hands (componentEnvironment, instanceName, status, category, the formatted message) to the
 * env's forward function, a plain (non-variadic) ctypes callback.  No globals.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef void (*hl_log_forward)(void *env, const char *instance_name, int status, const char *category,
                               const char *message);

typedef struct {
    hl_log_forward forward;    /* NULL: the message is dropped */
} hl_log_env;

#define HL_LOG_STACK 1024

void hl_fmi2_logger(void *env, const char *instance_name, int status, const char *category,
                    const char *message, ...)
{
    hl_log_env *e = env;
    if (!e || !e->forward) return;
    if (!message) {
        e->forward(env, instance_name, status, category, "");
        return;
    }
    char stack[HL_LOG_STACK];
    va_list ap, again;
    va_start(ap, message);
    va_copy(again, ap);
    const int n = vsnprintf(stack, sizeof stack, message, ap);
    va_end(ap);
    if (n < 0) {                       /* a bad format: forward the text itself */
        va_end(again);
        e->forward(env, instance_name, status, category, message);
        return;
    }
    char *heap = NULL;
    if ((size_t)n >= sizeof stack && (heap = malloc((size_t)n + 1)) != NULL)
        vsnprintf(heap, (size_t)n + 1, message, again);   /* longer than the stack buffer */
    va_end(again);
    e->forward(env, instance_name, status, category, heap ? heap : stack);   /* truncated if no memory */
    free(heap);
}
