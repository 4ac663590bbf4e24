/*
 * hl_imc.h -- the sampled internal model controller of paper 000 (sections
 * 3.2, 3.3) for a first-order plant model, shared by the IMC and ImprovedIMC
 * cores.  Pure C99, no globals; constants in hl_imc, memory in hl_imc_state
 * (part of a core's POD `st`).
 *
 * Model M(s) = K / (tau s + 1), filter F(s) = 1 / (lambda s + 1) (eq. 10),
 * Q(s) = M(s)^-1 F(s) (eq. 9); improved IMC (Fig. 7, our reading): the
 * reference first passes G_a2^-1(s) = (lambda s + 1) / (eps lambda s + 1),
 * the inverse of the filter made proper by eps in (0, 1], so that with a
 * perfect model the reference reaches the output through 1 / (eps lambda s + 1)
 * instead of F(s); eps = 1 is the plain IMC.  Sampled at Ts, exact
 * exponentials, the model's delay-free inverse one sample ahead:
 *
 *   a_m = exp(-Ts/tau), a_l = exp(-Ts/lambda), a_e = exp(-Ts/(eps lambda))
 *   x_k  = a_e x_{k-1} + (1 - a_e) r_k             (prefilter state)
 *   r'_k = r_k / eps + (1 - 1/eps) x_k             (= r_k when eps = 1)
 *   d_k  = y_k - m_k                               (model error: disturbance, mismatch)
 *   w_k  = a_l w_{k-1} + (1 - a_l) (r'_k - d_k)    (F applied to the corrected target)
 *   u_k  = clamp((w_k - a_m m_k) / (K (1 - a_m)), u_min, u_max)
 *   m_{k+1} = a_m m_k + K (1 - a_m) u_k             (internal model, with the applied u)
 *
 * With a perfect model and no disturbance, y_{k+1} = w_k: the output follows
 * the filtered reference one sample later, the IMC's "filter dynamics only".
 * The first sample initialises x = r and w = r' - d (no kick at start).
 */
#ifndef HL_IMC_H
#define HL_IMC_H

typedef struct {
    double K, tau, lambda, eps, Ts, u_min, u_max;
    double a_m, a_l, a_e;   /* derived by hl_imc_init */
} hl_imc;

typedef struct {
    double m;      /* internal model output m_k            */
    double x;      /* prefilter state                      */
    double w;      /* filter state                         */
    double u;      /* last output                          */
    double d;      /* last model error                     */
    double r_eff;  /* last r'_k                            */
    double started;
} hl_imc_state;

void hl_imc_init(hl_imc *p, hl_imc_state *s);
double hl_imc_sample(const hl_imc *p, hl_imc_state *s, double r, double y);

#endif
