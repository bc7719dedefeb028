/* The damped inverse of the actuation matrix A(q): tau with A tau = v, exact while the smallest
 * singular value s_min >= eps, Nakamura's damping below (softfmu.control.actuation). */
#ifndef SOFTFMU_ACTUATION_H
#define SOFTFMU_ACTUATION_H

/* doubles of work sf_actuation_solve needs for an n x n A */
long long sf_actuation_work(long long n);
/* A row-major n x n, v (n,); writes tau (n,); work: sf_actuation_work(n) doubles.
   returns 0 exact inverse, 1 damped (A treated as singular), -1 invalid input (a non-finite
   entry of A or v, n < 1, eps or mu_max not finite and > 0); tau is not written on -1 */
int sf_actuation_solve(long long n, const double *A, const double *v, double eps, double mu_max,
                       double *tau, double *work);

#endif
