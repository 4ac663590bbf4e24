/*
 * improved_imc.c -- improved internal model force controller of paper 000,
 * section 3.3 (Fig. 7, our reading: README.md): the IMC of section 3.2 behind
 * the reference prefilter G_a2^-1(s) = (lambda s + 1) / (epsilon lambda s + 1).
 * The law is components/common/hl_imc.h; the core around it is
 * components/common/hl_imc_core.h (shared with IMC).
 */
#include "ImprovedIMC_vars.h"
#define HL_IMC_EPS(p) ((p)[P_epsilon])
#include "hl_imc_core.h"
