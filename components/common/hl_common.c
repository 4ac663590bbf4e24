/* hl_common.c -- range checks and messages shared by every component core. */
#include "hl_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static void fmt_bound(double v, char *buf, size_t n)
{
    if (isinf(v)) snprintf(buf, n, "%sinf", v < 0 ? "-" : "");
    else snprintf(buf, n, "%.6g", v);
}

void hl_format_range(const hl_var_info *info, char *buf, size_t n)
{
    char lo[32], hi[32];
    fmt_bound(info->lo, lo, sizeof lo);
    fmt_bound(info->hi, hi, sizeof hi);
    snprintf(buf, n, "%s%s, %s%s", info->lo_open ? "(" : "[", lo, hi, info->hi_open ? ")" : "]");
}

int hl_range_check(const hl_var_info *info, double v, char *err, size_t errlen)
{
    int ok = isfinite(v);
    if (ok) {
        if (info->lo_open ? !(v > info->lo) : !(v >= info->lo)) ok = 0;
        if (info->hi_open ? !(v < info->hi) : !(v <= info->hi)) ok = 0;
    }
    if (!ok) {
        char range[80];
        hl_format_range(info, range, sizeof range);
        if (err) snprintf(err, errlen, "parameter %s = %.6g %s is outside its valid range %s",
                          info->name, v, info->unit, range);
        return HL_ERR_PARAM;
    }
    return HL_OK;
}

int hl_check_all(const hl_var_info *info, int n, const double *values, char *err, size_t errlen)
{
    for (int i = 0; i < n; ++i) {
        int rc = hl_range_check(&info[i], values[i], err, errlen);
        if (rc) return rc;
    }
    return HL_OK;
}

int hl_inputs_finite(const hl_var_info *info, int n, const double *u, char *err, size_t errlen)
{
    for (int i = 0; i < n; ++i) {
        if (!isfinite(u[i])) {
            char range[80];
            hl_format_range(&info[i], range, sizeof range);
            snprintf(err, errlen, "input %s = %g %s is not finite; valid range %s",
                     info[i].name, u[i], info[i].unit, range);
            return HL_ERR_INPUT;
        }
        if (hl_range_check(&info[i], u[i], NULL, 0)) {   /* a range the table declares (issue 32) */
            char range[80];
            hl_format_range(&info[i], range, sizeof range);
            snprintf(err, errlen, "input %s = %g %s is outside its valid range %s", info[i].name, u[i],
                     info[i].unit, range);
            return HL_ERR_INPUT;
        }
    }
    return HL_OK;
}

int hl_saved_finite(const void *p, int n, const char *what, char *err, size_t errlen)
{
    for (int i = 0; i < n; ++i) {
        double v;
        memcpy(&v, (const char *)p + (size_t)i * sizeof v, sizeof v);
        if (!isfinite(v)) {
            if (err) snprintf(err, errlen, "the restored state is invalid: %s[%d] = %g is not finite", what, i, v);
            return HL_ERR_SOLVER;
        }
    }
    return HL_OK;
}

int hl_warn_once(unsigned *warned, unsigned bit, char *buf, size_t n, const char *fmt, ...)
{
    if (*warned & bit) return 0;
    *warned |= bit;
    size_t used = strlen(buf);
    if (used && used + 2 < n) {
        memcpy(buf + used, "; ", 3);
        used += 2;
    }
    if (used + 1 >= n) return 1;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf + used, n - used, fmt, ap);
    va_end(ap);
    return 1;
}
