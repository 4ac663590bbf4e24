/*
 * hl_load.h -- the piston and its load of paper 002, shared by the VariableLoadHDU core
 * (where they are part of one ODE with the chambers) and the VariableLoad core (the same
 * mechanics as an FMU of its own, driven by a cylinder's force).
 *
 *   load (eq. 3-5):  F = K(x) x + B(x) v,  K = K0 + M|x|^3, B = Bp0 + N x^2
 *                    (variable = 1; |x| keeps K >= K0 when the load is pulled),
 *                    K = K0, B = Bp0 (variable = 0)
 *   seal friction:   Ff = F_coulomb tanh(v / v_coulomb) + b_viscous v
 *   end stops:       F_stop = -k_endstop pos - d_endstop v         (pos < 0)
 *                           = -k_endstop (pos - L) - d_endstop v   (pos > L), else 0
 *                    pos = the piston's extension L0 + x, in [0, L] inside the stroke
 * x is the displacement from the contact position (x_F of eq. 3), positive in compression.
 */
#ifndef HL_LOAD_H
#define HL_LOAD_H

typedef struct {
    double K0, M, Bp0, N;
    int variable;                       /* 1: K, B of eq. 4-5; 0: constant K0, Bp0 */
    double F_coulomb, v_coulomb, b_viscous;
    double k_endstop, d_endstop, L;     /* end stops at extension 0 and L          */
} hl_load_params;

/* load stiffness K [N/m] and damping B [N s/m] at displacement x */
void hl_load_law(const hl_load_params *l, double x, double *K, double *B);
/* seal friction at piston speed v (opposes the motion) */
double hl_load_friction(const hl_load_params *l, double v);
/* end-stop force along the extension at extension pos, speed v */
double hl_load_end_stop(const hl_load_params *l, double pos, double v);

#endif
