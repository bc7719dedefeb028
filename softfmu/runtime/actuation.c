/* The damped inverse of A (actuation.h), the algorithm of softfmu.control.actuation:
 *
 *   tau = V diag(s_i / (s_i^2 + mu_i^2)) U^T v,  mu_i^2 = mu_max^2 (1 - (s_i/eps)^2) for s_i < eps,
 *                                                 0 otherwise,
 *
 * i.e. A^-1 v exactly while s_min >= eps.  n = 1: a = A[0], tau = v/a for |a| >= eps, else
 * v a / (a^2 + mu^2).  n > 1, fast path: Gaussian elimination with partial pivoting gives the
 * solution and |det A|; s_min >= |det A| / (||A||_F^2 / (n-1))^((n-1)/2) (AM-GM on the other
 * singular values), so when that bound is >= eps the LU solution is returned.  Otherwise a
 * one-sided (Hestenes) Jacobi SVD: column rotations of W = A until its columns are orthogonal,
 * W = U S, the rotations accumulated in V; then tau = sum_i V_i (w_i . v) / (s_i^2 + mu_i^2),
 * which needs no division by a zero singular value (an exactly singular A gives w_i = 0).
 *
 * Work: 2 n^2 + n doubles (LU copy / W, V, the right-hand side).
 */
#include "actuation.h"

#include <float.h>
#include <math.h>

long long sf_actuation_work(long long n)
{
    return n < 1 ? 0 : 2 * n * n + n;
}

/* Gaussian elimination with partial pivoting on LU (n x n, row-major, overwritten) and b
   (overwritten by the solution); returns |det| or 0 when a pivot is exactly 0 */
static double lu_solve(long long n, double *LU, double *b)
{
    double det = 1.0;
    for (long long k = 0; k < n; k++) {
        long long p = k;
        double big = fabs(LU[k * n + k]);
        for (long long i = k + 1; i < n; i++)
            if (fabs(LU[i * n + k]) > big) {
                big = fabs(LU[i * n + k]);
                p = i;
            }
        if (big == 0.0)
            return 0.0;
        if (p != k) {
            for (long long j = 0; j < n; j++) {
                double t = LU[k * n + j];
                LU[k * n + j] = LU[p * n + j];
                LU[p * n + j] = t;
            }
            double t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
        const double piv = LU[k * n + k];
        det *= big;
        for (long long i = k + 1; i < n; i++) {
            const double l = LU[i * n + k] / piv;
            LU[i * n + k] = l;
            for (long long j = k + 1; j < n; j++)
                LU[i * n + j] -= l * LU[k * n + j];
            b[i] -= l * b[k];
        }
    }
    for (long long i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (long long j = i + 1; j < n; j++)
            s -= LU[i * n + j] * b[j];
        b[i] = s / LU[i * n + i];
    }
    return det;
}

static double dot(long long n, const double *a, const double *b)
{
    double s = 0.0;
    for (long long i = 0; i < n; i++)
        s += a[i] * b[i];
    return s;
}

/* one-sided Jacobi: W (n columns of n, column-major) orthogonalised in place, V (same layout)
   the accumulated rotations; stops when every pair is orthogonal to working precision */
static void jacobi_svd(long long n, double *W, double *V)
{
    for (long long j = 0; j < n; j++)
        for (long long i = 0; i < n; i++)
            V[j * n + i] = i == j ? 1.0 : 0.0;
    const double tol = (double)n * DBL_EPSILON;
    for (int sweep = 0; sweep < 80; sweep++) {
        int rotated = 0;
        for (long long p = 0; p < n - 1; p++)
            for (long long q = p + 1; q < n; q++) {
                double *wp = W + p * n, *wq = W + q * n;
                const double a = dot(n, wp, wp), b = dot(n, wq, wq), g = dot(n, wp, wq);
                if (g == 0.0 || fabs(g) <= tol * sqrt(a) * sqrt(b))
                    continue;
                rotated = 1;
                const double zeta = (b - a) / (2.0 * g);
                const double t = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                const double c = 1.0 / sqrt(1.0 + t * t), s = c * t;
                double *vp = V + p * n, *vq = V + q * n;
                for (long long i = 0; i < n; i++) {
                    const double x = wp[i], y = wq[i];
                    wp[i] = c * x - s * y;
                    wq[i] = s * x + c * y;
                    const double xv = vp[i], yv = vq[i];
                    vp[i] = c * xv - s * yv;
                    vq[i] = s * xv + c * yv;
                }
            }
        if (!rotated)
            break;
    }
}

int sf_actuation_solve(long long n, const double *A, const double *v, double eps, double mu_max,
                       double *tau, double *work)
{
    if (n < 1 || !(isfinite(eps) && eps > 0) || !(isfinite(mu_max) && mu_max > 0))
        return -1;
    for (long long i = 0; i < n * n; i++)
        if (!isfinite(A[i]))
            return -1;
    for (long long i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return -1;
    const double mu2 = mu_max * mu_max;
    if (n == 1) {
        const double a = A[0];
        if (fabs(a) >= eps) {
            tau[0] = v[0] / a;
            return 0;
        }
        const double r = a / eps;
        tau[0] = v[0] * a / (a * a + mu2 * (1.0 - r * r));
        return 1;
    }
    double *W = work, *V = work + n * n, *b = work + 2 * n * n;
    double fro2 = 0.0;
    for (long long i = 0; i < n * n; i++) {
        W[i] = A[i];
        fro2 += A[i] * A[i];
    }
    for (long long i = 0; i < n; i++)
        b[i] = v[i];
    const double det = lu_solve(n, W, b);
    if (det > 0.0 && det / pow(fro2 / (double)(n - 1), (double)(n - 1) / 2.0) >= eps) {
        for (long long i = 0; i < n; i++)
            tau[i] = b[i];
        return 0;
    }
    /* W column-major: column j of A */
    for (long long i = 0; i < n; i++)
        for (long long j = 0; j < n; j++)
            W[j * n + i] = A[i * n + j];
    jacobi_svd(n, W, V);
    int damped = 0;
    for (long long i = 0; i < n; i++)
        tau[i] = 0.0;
    for (long long j = 0; j < n; j++) {
        const double *w = W + j * n;
        const double s2 = dot(n, w, w);
        double d = 0.0;
        if (sqrt(s2) < eps) {
            const double r = sqrt(s2) / eps;
            d = mu2 * (1.0 - r * r);
            damped = 1;
        }
        const double den = s2 + d;
        if (den == 0.0)
            continue;
        const double coef = dot(n, w, v) / den;
        const double *vj = V + j * n;
        for (long long i = 0; i < n; i++)
            tau[i] += vj[i] * coef;
    }
    return damped;
}
