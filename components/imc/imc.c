/*
 * imc.c -- internal model force controller of paper 000, section 3.2:
 * Q(s) = M(s)^-1 F(s), M(s) = K_m / (tau_m s + 1), F(s) = 1 / (lambda s + 1),
 * sampled at Ts.  The law is components/common/hl_imc.h with eps = 1; the
 * core around it is components/common/hl_imc_core.h (shared with ImprovedIMC).
 */
#include "IMC_vars.h"
#define HL_IMC_EPS(p) 1.0
#include "hl_imc_core.h"
