/*
 * hl_bench.c -- the benchmark's FMI-call floor (ssp/bench.py): n_steps of set-Real + do-step +
 * get-Real on one unit, called from C as hl_master_run calls them (hl_unit_* of hl_master.c),
 * the inputs replayed from a series.  Built apart from the masters' kernel, with it.
 */
#include "hl_master.h"

#include <time.h>

/* Returns the elapsed seconds, or -1 when a call failed.  series: n_rows rows of n_in values. */
double hl_bench_time_unit(hl_unit *u, const double *series, long n_rows, long n_steps, double h)
{
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long k = 0; k < n_steps; ++k) {
        if (u->n_in) {
            const double *row = series + (k % n_rows) * u->n_in;
            for (long i = 0; i < u->n_in; ++i) u->in_buf[i] = row[i];
            if (hl_unit_set_real(u) > 1) return -1.0;
        }
        if (hl_unit_do_step(u, k * h, h) > 1) return -1.0;
        if (u->n_out && hl_unit_get_real(u) > 1) return -1.0;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    return (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
}
