/*
 * hl_valve.h -- servo / proportional valve physics shared by the ServoValve
 * and VariableLoadHDU cores (paper 002, Fig. 3 and eq. 2; paper 001, sec. III).
 *
 * Command path:  u [V] --Ka--> i [A] --Kxv--> x_cmd [m], limited to +-xv_max,
 *   optional solenoid lag  di/dt = (Ka u - i) / T_sol   (state i, A; T_sol > 0)
 *     (T_sol = 0: no lag, i = Ka u algebraically, 3 states as before)
 *   first-order stage  Kvf/(s + Kvf)           (state y1, m)
 *   second-order stage w^2/(s^2 + 2 z w s + w^2) (states xv, vv)
 * Flow at the four metering edges of a 4-way spool with overlap (dead band)
 * ov+ = overlap_pos on positive travel and ov- = overlap_neg on negative
 * travel (both 0: critically lapped), sliding-valve / orifice equation,
 * Kd = Cd W sqrt(2/rho):
 *   openings  a+ = max(x - ov+, 0)   (edges P->A and B->T)
 *             a- = max(-x - ov-, 0)  (edges P->B and A->T)
 *   qA = Kd (a+ sq(ps - pA) - a- sq(pA - p0))
 *   qB = Kd (a- sq(ps - pB) - a+ sq(pB - p0))
 * with x = xv limited to +-xv_max and the regularised square root
 * sq(dp) = dp / (dp^2 + dp_lam^2)^(1/4):  laminar (linear in dp) for
 * |dp| << dp_lam, turbulent sqrt(|dp|) sign(dp) for |dp| >> dp_lam, smooth
 * everywhere.  qA, qB are positive INTO the ports.
 *
 * State layout used by hl_valve_derivs: s[0] = y1, s[1] = xv, s[2] = vv and,
 * only when T_sol > 0, s[3] = solenoid current i.  hl_valve_nstates(v) says
 * how many (3 or 4).  With T_sol = 0 and zero overlaps the arithmetic is the
 * one of the critically lapped valve without lag, bit for bit.
 */
#ifndef HL_VALVE_H
#define HL_VALVE_H

typedef struct {
    double Ka, Kxv, Kvf, omega, zeta, xv_max, Kd, ps, p0, dp_lam;
    double T_sol;                   /* solenoid time constant [s], 0 = no lag */
    double overlap_pos, overlap_neg; /* dead band of the metering edges [m]    */
} hl_valve_params;

#define HL_VALVE_NSTATES 3     /* y1, xv, vv (no solenoid lag)           */
#define HL_VALVE_NSTATES_MAX 4 /* y1, xv, vv, i (with solenoid lag)      */

double hl_sqrt_reg(double dp, double dp_lam);
int hl_valve_nstates(const hl_valve_params *v);
void hl_valve_derivs(const hl_valve_params *v, double u, const double *s, double *ds);
/* The spool dynamics as x' = A x + b (hl_integrator.h's hl_lti), exact while the command
 * is inside +-xv_max: with T_sol = 0 always (x_cmd = sat(Ka Kxv u) is held over the step,
 * b carries it); with T_sol > 0 while |Kxv i| <= xv_max (hl_valve_linear_holds: i moves
 * monotonically from i(t) towards Ka u, so its two ends decide).  A is n x n, n =
 * hl_valve_nstates (at most 4); b for the held command u. */
void hl_valve_linear(const hl_valve_params *v, double A[4][4]);
void hl_valve_linear_input(const hl_valve_params *v, double u, double *b);
int hl_valve_linear_holds(const hl_valve_params *v, const double *s_start, const double *s_end);
void hl_valve_flows(const hl_valve_params *v, double xv, double pA, double pB, double *qA, double *qB);
double hl_valve_limit(const hl_valve_params *v, double xv);
/* 1 when the spool command (Ka Kxv u, or Kxv i with the solenoid lag) is at or
 * beyond +-xv_max: the valve is saturated, the controller's command is cut */
int hl_valve_saturated(const hl_valve_params *v, double u, const double *s);
/* TLM port (transmission-line coupling, see components/servo_valve/README.md):
 * the flow q into the line at one port (0 = A, 1 = B) when the port pressure
 * obeys p = c + Zc q; the root of q = q_port(c + Zc q) (unique: the port flow
 * falls with its pressure).  Writes the port pressure to *p. */
double hl_valve_tlm_flow(const hl_valve_params *v, double xv, int port, double c, double Zc, double *p);

/* Steady chamber pressures of a cylinder at rest behind a matched 4-edge valve
 * (components/asymmetric_cylinder/README.md, "Steady start").  The openings of P->A and
 * B->T are equal (a+), so are those of P->B and A->T (a-), whatever the overlaps, and all
 * four edges share Kd and sq(): the valve feeds the piston seal's leakage Q_L (qA = Q_L,
 * qB = -Q_L) only when sq(ps - pA) = sq(pB - p0), i.e. pA + pB = ps + p0.  With the force
 * balance Ap pA - alpha Ap pB = F (no friction at rest):
 *   pA = (F / Ap + alpha (ps + p0)) / (1 + alpha),   pB = ps + p0 - pA.
 * Returns 0, or 1 when pA or pB lies outside [max(p_lo, p0), ps]: the valve cannot hold
 * the force (pA, pB are written either way). */
int hl_valve_steady_chambers(double F, double Ap, double alpha, double ps, double p0, double p_lo,
                             double *pA, double *pB);

/* The spool opening at rest that feeds the flow q into port A (and -q into B: the seal leakage
 * of a cylinder at rest) at port pressure pA: P->A and B->T open for q > 0,
 * xv = overlap_pos + q / (Kd sq(ps - pA)); P->B and A->T for q < 0,
 * xv = -overlap_neg + q / (Kd sq(pA - p0)); 0 for q = 0.  Limited to +-xv_max.  With the
 * steady chambers (hl_valve_steady_chambers) port B then carries exactly -q. */
double hl_valve_hold_opening(const hl_valve_params *v, double q, double pA);

#endif
