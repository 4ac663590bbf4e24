/*
 * hl_line.h -- the received end of a lossless transmission line (TLM) with a
 * fixed delay T, for communication steps that vary (adaptive masters).
 *
 * A line of delay T delivers at time s the wave its far end sent at s - T.  The
 * far end's wave reaches this FMU as an input at each communication point t_k
 * (the value sent at t_k); hl_line keeps these (t_k, c_k) over the last T and
 * interpolates them linearly.  Within a step [t, t + H] the waves needed are
 * those sent in [t - T, t + H - T], all known when H <= T; a longer step would
 * need a wave not yet sent and is refused.  Two waves per line end (ports A, B).
 * The history is plain data: it lives in the component's state struct, so
 * fmi2GetFMUstate / SetFMUstate roll it back with the rest.
 *
 * With T = the (fixed) communication step the interpolation gives what the
 * cores' one-step form gives (the wave received a step ago and the one received
 * now); the cores keep that form for T = 0 ("the step is the delay").
 */
#ifndef HL_LINE_H
#define HL_LINE_H

#include <stddef.h>

#define HL_LINE_HIST 128   /* communication points kept: steps down to about T / 127 */

typedef struct {
    int n;                         /* entries held */
    double t[HL_LINE_HIST];        /* times of the communication points, increasing */
    double c[2][HL_LINE_HIST];     /* the waves received there, ports A and B */
} hl_line;

/* record the waves received at time t for a line of delay T; entries no
 * longer needed (older than t - T, one kept before) are dropped; a repeated
 * t (a step redone after a rollback) replaces the last entry.  Returns 0, or
 * -1 when the history is full (more than HL_LINE_HIST - 1 steps within T). */
int hl_line_push(hl_line *l, double T, double t, double cA, double cB);

/* the waves that arrive at time s (sent at s - T).  Returns 1 and leaves c
 * unset when nothing sent that early is known (the line still at rest),
 * 0 otherwise; a time past the last entry holds the last one. */
int hl_line_at(const hl_line *l, double T, double s, double c[2]);

/* Copies a core's state struct (size bytes) holding an hl_line at byte offset off
 * from src to dst, all of it but the line's entries past its count n: those are
 * never read (hl_line_push writes an entry before it counts it), so a restored
 * state steps as the whole copy would, bit for bit, and copying the ~3 KB
 * history costs what its few used entries cost (fmi2GetFMUstate / SetFMUstate
 * of the adaptive master, every macro step).  A count outside [0, HL_LINE_HIST]
 * (a corrupt state) copies them all.  In dst the entries past n keep what they
 * held.  Byte offsets only: src and dst need no alignment. */
void hl_line_state_copy(void *dst, const void *src, size_t size, size_t off);

/* Is a restored line history (the bytes of an hl_line at p, any alignment) one
 * hl_line_at can read: count in [0, HL_LINE_HIST], its entries' times and waves
 * finite?  0, or HL_ERR_SOLVER (hl_core.h) with the reason in err. */
int hl_line_check_saved(const void *p, char *err, size_t errlen);

/* hl_get_state / hl_set_state (hl_core.h) for a core whose st holds an hl_line
 * `member`, after HL_STANDARD_API_BUT_STATE */
#define HL_LINE_STATE_COPY(member)                                             \
    void hl_get_state(const hl_core *c, void *buf)                             \
    {                                                                          \
        hl_line_state_copy(buf, &c->st, sizeof c->st,                          \
                           offsetof(hl_core, st.member) - offsetof(hl_core, st)); \
    }                                                                          \
    void hl_set_state(hl_core *c, const void *buf)                             \
    {                                                                          \
        hl_line_state_copy(&c->st, buf, sizeof c->st,                          \
                           offsetof(hl_core, st.member) - offsetof(hl_core, st)); \
    }

#endif
