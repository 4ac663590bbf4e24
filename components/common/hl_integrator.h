/*
 * hl_integrator.h -- the one ODE integrator shared by every component core.
 *
 * Sub-steps inside a communication step [t, t+dt] with inputs held.
 * Default scheme: Bogacki-Shampine 3(2), explicit, embedded error estimate,
 * FSAL, adaptive sub-step bounded by h_max and carried over from one
 * communication step to the next (it is part of the saved state).
 * Optional: classical RK4 with a fixed sub-step (h_fixed > 0).
 * Optional (method = HL_ODE_ROSW): the linearly implicit Rosenbrock-W method
 * ROS34PW2 (Rang & Angermann 2005): 4 stages, order 3 with an embedded order-2
 * estimate, L-stable and stiffly accurate, order 3 with any approximation W of
 * the Jacobian.  W = I - h gamma J with J by forward differences once per
 * communication step (at its start, inputs held), LU-factorised anew for each
 * sub-step size.  For cores whose sub-step the explicit scheme holds at its
 * stability limit (the HDU's load damper on the piston mass): the step is
 * then set by accuracy alone.  Same error norm and step-size law as BS23
 * (error O(h^3) in both).
 *
 * Why this scheme for hydraulics: the HDU's fastest eigenvalues (damper on
 * the piston mass, B/m_t ~ 4e4..9e4 1/s; hydraulic resonance ~4e3 rad/s;
 * valve 1.3e3 rad/s) make a fixed explicit step either unstable or wasteful.
 * With error control an instability can never go unnoticed: a growing mode
 * makes the local error estimate exceed the tolerance and the step is
 * rejected and shrunk, so the sub-step settles just inside the stability
 * region (|lambda h| ~ 2.5 for BS23) where the problem is stiff and is set by
 * accuracy (rtol, atol) and h_max where it is not.  See
 * components/common/README.md for the measured step counts.
 */
#ifndef HL_INTEGRATOR_H
#define HL_INTEGRATOR_H

#include <stddef.h>

#define HL_ODE_MAX 24

enum { HL_ODE_BS23 = 0, HL_ODE_ROSW = 1 };

typedef void (*hl_rhs)(void *model, double t, const double *x, double *dx);

typedef struct {
    /* settings */
    int n;                   /* number of states                          */
    double rtol;             /* relative tolerance                        */
    double atol[HL_ODE_MAX]; /* absolute tolerance per state (its scale)  */
    double h_max;            /* largest sub-step [s]                      */
    double h_min;            /* smallest sub-step before giving up [s]    */
    double h_fixed;          /* > 0: fixed-step RK4 with this sub-step    */
    int method;              /* HL_ODE_BS23 (default) or HL_ODE_ROSW      */
    int n_err;               /* states in the error norm: the first n_err
                                (hl_ode_init: all n); the ones after them are
                                quadratures (e.g. work integrals): integrated
                                with the same stages, not step-controlled, so
                                they leave the other states' steps unchanged */
    /* memory (saved with the state) */
    double h;                /* next proposed sub-step [s]                */
    double n_steps, n_rejected, n_evals;  /* statistics (doubles: POD state); n_evals
                                             counts the Jacobian's evaluations too */
} hl_ode;

void hl_ode_init(hl_ode *o, int n, double rtol, double h_max);

/* Bounds of one communication step, so that every call returns (issue 32):
 *   HL_ODE_MAX_SUBSTEPS  sub-step trials (accepted and rejected) per call.  The sub-step
 *                        is at most h_max (RK4: h_fixed), so an interval dt needs at least
 *                        dt / h_max of them: an interval that needs more is refused before
 *                        the first, and a call that reaches the cap while the error control
 *                        shrinks the sub-step stops there.  10^6 is 25 s of simulated time
 *                        in one doStep at the most sub-steps measured (~40 per ms: the
 *                        HDU on its stiff load, components/common/README.md) and ~0.2-1 s
 *                        of CPU (2-3 s under AddressSanitizer); 10^7 took 20 s and more
 *                        under ASan for VariableLoad pushed with F_piston = -1e15 N.
 *   resolution           an interval or a sub-step that does not move t (t + dt == t,
 *                        t + hs == t: below the resolution of t) is refused.
 * Both return HL_ERR_LIMIT (hl_core.h) with the reason in err. */
#define HL_ODE_MAX_SUBSTEPS 1.0e6

/* Advance x from t to t+dt. Returns 0, HL_ERR_SOLVER when the state becomes non-finite or
 * the step size falls below h_min, or HL_ERR_LIMIT (above; err, when not NULL, says why:
 * a message naming t, dt and the bound). */
int hl_ode_advance(hl_ode *o, hl_rhs f, void *model, double t, double dt, double *x);
int hl_ode_advance_err(hl_ode *o, hl_rhs f, void *model, double t, double dt, double *x,
                       char *err, size_t errlen);

/* Is a restored integrator memory (bytes `saved` of an hl_ode, states `saved_x`, n doubles)
 * one this live integrator `live` can run?  Its dimension equals live->n, n_err in [1, n],
 * the method one of HL_ODE_*, tolerances, h_max, h_min finite and > 0, h and h_fixed finite
 * and >= 0, statistics finite, every state finite.  0, or HL_ERR_SOLVER with the reason in
 * err.  (The settings may differ from live's: a state of another instance of the model.) */
int hl_ode_check_saved(const hl_ode *live, const void *saved, const void *saved_x, char *err,
                       size_t errlen);

/* ---- Exact steps of a linear time-invariant part x' = A x + b, b held over the step.
 * x(t + dt) = Phi x(t) + Gam b, Phi = e^(A dt), Gam = int_0^dt e^(A s) ds (the top row of
 * Van Loan's exp([[A, I], [0, 0]] dt)), by scaling and squaring: Taylor sums of both at
 * dt / 2^q (1-norm of A dt / 2^q <= 1/2, 15 terms: truncation below 3e-17), then q doublings
 * Gam(2h) = Gam(h) + Phi(h) Gam(h), Phi(2h) = Phi(h)^2.  A step size not cached costs
 * about 25 n x n products (1.2 us at n = 4); a cached one an n x 2n product.  No step-size
 * control, no stability limit: exact for any dt up to rounding.  For cores with linear
 * sub-dynamics under a held input (the valve spool); the (Phi, Gam) pairs of the last
 * HL_LTI_CACHE step sizes are kept, so a fixed communication step computes them once.
 * The cache is a function of (A, dt) alone: it is not FMU state. */
#define HL_LTI_MAX 4
#define HL_LTI_CACHE 8

typedef struct {
    int n;
    double A[HL_LTI_MAX][HL_LTI_MAX];
    int next;                                  /* cache slot to fill next */
    struct {
        double dt;                             /* 0: empty */
        double Phi[HL_LTI_MAX][HL_LTI_MAX], Gam[HL_LTI_MAX][HL_LTI_MAX];
    } c[HL_LTI_CACHE];
} hl_lti;

void hl_lti_init(hl_lti *l, int n, double A[HL_LTI_MAX][HL_LTI_MAX]);
/* x <- Phi(dt) x + Gam(dt) b (dt > 0) */
void hl_lti_step(hl_lti *l, double dt, const double *b, double *x);

#endif
