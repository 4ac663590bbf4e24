/* hl_line.c -- fixed-delay transmission-line history (see hl_line.h). */
#include "hl_line.h"
#include "hl_core.h"

#include <stddef.h>
#include <stdio.h>
#include <string.h>

int hl_line_push(hl_line *l, double T, double t, double cA, double cB)
{
    int n = l->n;
    while (n > 0 && l->t[n - 1] >= t) --n;          /* redone step: replace */
    int drop = 0;                                    /* keep one entry at or before t - T */
    while (drop + 1 < n && l->t[drop + 1] <= t - T) ++drop;
    if (drop > 0) {
        memmove(l->t, l->t + drop, (size_t)(n - drop) * sizeof l->t[0]);
        memmove(l->c[0], l->c[0] + drop, (size_t)(n - drop) * sizeof l->c[0][0]);
        memmove(l->c[1], l->c[1] + drop, (size_t)(n - drop) * sizeof l->c[1][0]);
        n -= drop;
    }
    if (n >= HL_LINE_HIST) { l->n = n; return -1; }
    l->t[n] = t;
    l->c[0][n] = cA;
    l->c[1][n] = cB;
    l->n = n + 1;
    return 0;
}

int hl_line_at(const hl_line *l, double T, double s, double c[2])
{
    const int n = l->n;
    const double ts = s - T;
    if (n == 0 || ts < l->t[0] - 1e-12 * (T > 0.0 ? T : 1.0)) return 1;
    int i = 0;
    while (i + 1 < n && l->t[i + 1] <= ts) ++i;
    if (i + 1 >= n || ts <= l->t[i]) {
        c[0] = l->c[0][i];
        c[1] = l->c[1][i];
        return 0;
    }
    const double w = (ts - l->t[i]) / (l->t[i + 1] - l->t[i]);
    c[0] = l->c[0][i] + (l->c[0][i + 1] - l->c[0][i]) * w;
    c[1] = l->c[1][i] + (l->c[1][i + 1] - l->c[1][i]) * w;
    return 0;
}

void hl_line_state_copy(void *dst, const void *src, size_t size, size_t off)
{
    unsigned char *d = dst;
    const unsigned char *s = src;
    int n;
    memcpy(&n, s + off + offsetof(hl_line, n), sizeof n);
    if (n < 0 || n > HL_LINE_HIST) n = HL_LINE_HIST;
    const size_t head = off + offsetof(hl_line, t), row = HL_LINE_HIST * sizeof(double);
    const size_t used = (size_t)n * sizeof(double), end = off + sizeof(hl_line);
    memcpy(d, s, head);                                   /* the state before the line, n */
    memcpy(d + head, s + head, used);                      /* t */
    const size_t c0 = off + offsetof(hl_line, c);
    memcpy(d + c0, s + c0, used);                          /* c[0] */
    memcpy(d + c0 + row, s + c0 + row, used);              /* c[1] */
    memcpy(d + end, s + end, size - end);                  /* the state after the line */
}

int hl_line_check_saved(const void *p, char *err, size_t errlen)
{
    int n;
    memcpy(&n, (const char *)p + offsetof(hl_line, n), sizeof n);
    if (n < 0 || n > HL_LINE_HIST) {
        if (err) snprintf(err, errlen, "the restored state is invalid: line history count %d outside [0, %d]", n,
                          HL_LINE_HIST);
        return HL_ERR_SOLVER;
    }
    int rc = hl_saved_finite((const char *)p + offsetof(hl_line, t), n, "line time", err, errlen);
    for (int k = 0; k < 2 && !rc; ++k)
        rc = hl_saved_finite((const char *)p + offsetof(hl_line, c) + (size_t)k * HL_LINE_HIST * sizeof(double), n,
                             "line wave", err, errlen);
    return rc;
}
