/*
 * hl_valve.h -- servo valve physics shared by the ServoValve and
 * VariableLoadHDU cores (paper 002, Fig. 3 and eq. 2).
 *
 * Command path:  u [V] --Ka--> i [A] --Kxv--> x_cmd [m], limited to +-xv_max,
 *   first-order stage  Kvf/(s + Kvf)           (state y1, m)
 *   second-order stage w^2/(s^2 + 2 z w s + w^2) (states xv, vv)
 * Flow at the four metering edges of a critically lapped 4-way spool
 * (sliding-valve / orifice equation, Kd = Cd W sqrt(2/rho)):
 *   qA = Kd (xv+ sq(ps - pA) - xv- sq(pA - p0))
 *   qB = Kd (xv- sq(ps - pB) - xv+ sq(pB - p0))
 * with xv+ = max(xv, 0), xv- = max(-xv, 0) (xv limited to +-xv_max) and the
 * regularised square root  sq(dp) = dp / (dp^2 + dp_lam^2)^(1/4):  laminar
 * (linear in dp) for |dp| << dp_lam, turbulent sqrt(|dp|) sign(dp) for
 * |dp| >> dp_lam, smooth everywhere.  qA, qB are positive INTO the ports.
 */
#ifndef HL_VALVE_H
#define HL_VALVE_H

typedef struct {
    double Ka, Kxv, Kvf, omega, zeta, xv_max, Kd, ps, p0, dp_lam;
} hl_valve_params;

#define HL_VALVE_NSTATES 3 /* y1, xv, vv */

double hl_sqrt_reg(double dp, double dp_lam);
void hl_valve_derivs(const hl_valve_params *v, double u, const double *s, double *ds);
void hl_valve_flows(const hl_valve_params *v, double xv, double pA, double pB, double *qA, double *qB);
double hl_valve_limit(const hl_valve_params *v, double xv);

#endif
