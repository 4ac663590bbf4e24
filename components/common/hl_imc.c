/* hl_imc.c -- see hl_imc.h */
#include "hl_imc.h"

#include <math.h>
#include <string.h>

void hl_imc_init(hl_imc *p, hl_imc_state *s)
{
    p->a_m = exp(-p->Ts / p->tau);
    p->a_l = exp(-p->Ts / p->lambda);
    p->a_e = p->eps < 1.0 ? exp(-p->Ts / (p->eps * p->lambda)) : 0.0;
    if (s) memset(s, 0, sizeof *s);
}

double hl_imc_sample(const hl_imc *p, hl_imc_state *s, double r, double y)
{
    if (!s->started) {
        s->x = r;
    }
    double re = r;
    if (p->eps < 1.0) {
        s->x = p->a_e * s->x + (1.0 - p->a_e) * r;
        re = r / p->eps + (1.0 - 1.0 / p->eps) * s->x;
    }
    const double d = y - s->m;
    if (!s->started) {
        s->w = re - d;
        s->started = 1.0;
    }
    s->w = p->a_l * s->w + (1.0 - p->a_l) * (re - d);
    double u = (s->w - p->a_m * s->m) / (p->K * (1.0 - p->a_m));
    if (u > p->u_max) u = p->u_max;
    if (u < p->u_min) u = p->u_min;
    s->m = p->a_m * s->m + p->K * (1.0 - p->a_m) * u;
    s->u = u;
    s->d = d;
    s->r_eff = re;
    return u;
}
