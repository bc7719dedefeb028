/* The discrete LQR gain of a continuous linear model sampled with zero-order hold
 * (softfmu.control.baselines.LQR): ZOH by the matrix exponential, the DARE by the
 * structure-preserving doubling algorithm, K = (R + Bd' P Bd)^-1 Bd' P Ad.  See lqr.c. */
#ifndef SOFTFMU_LQR_H
#define SOFTFMU_LQR_H

/* doubles of work sf_dlqr_gain needs */
long long sf_dlqr_work(long long nx, long long nu);
/* F (nx x nx), G (nx x nu) row-major: xdot = F x + G u; h > 0 the sampling step;
   Q (nx x nx, symmetric >= 0), R (nu x nu, symmetric > 0) row-major; writes K (nu x nx)
   row-major, u = -K x.  Returns 0 ok, nonzero failure, K then unspecified:
   1 invalid input (sizes, h, a non-finite entry), 2 singular matrix (Pade denominator, R,
   I + G H in the doubling, R + Bd' P Bd), 3 doubling not converged or no stabilizing solution */
int sf_dlqr_gain(long long nx, long long nu, const double *F, const double *G, double h,
                 const double *Q, const double *R, double *K, double *work);

#endif
