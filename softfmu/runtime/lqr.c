/* The discrete LQR gain (lqr.h).
 *
 * 1. Zero-order hold: E = expm([[F h, G h], [0, 0]]), Ad = E[:nx, :nx], Bd = E[:nx, nx:].
 *    expm by scaling and squaring with a Pade approximant, the degree and the scaling chosen
 *    as in Al-Mohy & Higham (2009) (as scipy.linalg.expm does; exact norms of the powers
 *    instead of estimates): fewer squarings than ||M||_1 asks for, which matters for the
 *    stiff linearized robots (||F h|| up to ~1e4).
 * 2. DARE  P = Ad'P Ad - Ad'P Bd (R + Bd'P Bd)^-1 Bd'P Ad + Q  by the structure-preserving
 *    doubling algorithm (SDA, Chu, Fan & Lin 2005): A0 = Ad, G0 = Bd R^-1 Bd', H0 = Q,
 *        W = I + G_k H_k,  A_k+1 = A_k W^-1 A_k,  G_k+1 = G_k + A_k W^-1 G_k A_k',
 *        H_k+1 = H_k + A_k' H_k W^-1 A_k,
 *    H_k -> P, quadratically.  Chosen over Newton-Kleinman because it needs no stabilizing
 *    initial gain (the linearized soft robots are not always open-loop stable), uses only
 *    products and one linear solve per step, and A_k -> 0 certifies that the limit is the
 *    stabilizing solution (A_k ~ (Ad - Bd K)^(2^k)): not converging to A_k = 0 is reported as
 *    failure 3.
 * 3. K = (R + Bd'P Bd)^-1 Bd'P Ad.
 *
 * Linear systems by Gaussian elimination with partial pivoting.  All matrices row-major.
 */
#include "lqr.h"

#include <float.h>
#include <math.h>
#include <string.h>

typedef long long idx;

/* C (m x n) = A (m x k) B (k x n); C must not alias A or B */
static void mul(idx m, idx k, idx n, const double *A, const double *B, double *C)
{
    for (idx i = 0; i < m; i++) {
        double *c = C + i * n;
        for (idx j = 0; j < n; j++)
            c[j] = 0.0;
        for (idx l = 0; l < k; l++) {
            const double a = A[i * k + l];
            const double *b = B + l * n;
            for (idx j = 0; j < n; j++)
                c[j] += a * b[j];
        }
    }
}

/* C (m x n) = A' B with A (k x m), B (k x n) */
static void mul_tn(idx m, idx k, idx n, const double *A, const double *B, double *C)
{
    for (idx i = 0; i < m * n; i++)
        C[i] = 0.0;
    for (idx l = 0; l < k; l++)
        for (idx i = 0; i < m; i++) {
            const double a = A[l * m + i];
            const double *b = B + l * n;
            double *c = C + i * n;
            for (idx j = 0; j < n; j++)
                c[j] += a * b[j];
        }
}

/* C (m x n) = A B' with A (m x k), B (n x k) */
static void mul_nt(idx m, idx k, idx n, const double *A, const double *B, double *C)
{
    for (idx i = 0; i < m; i++)
        for (idx j = 0; j < n; j++) {
            double s = 0.0;
            for (idx l = 0; l < k; l++)
                s += A[i * k + l] * B[j * k + l];
            C[i * n + j] = s;
        }
}

/* solve A X = B in place: A (n x n) destroyed, B (n x m) overwritten by X; -1 if singular */
static int gesv(idx n, idx m, double *A, double *B)
{
    for (idx k = 0; k < n; k++) {
        idx p = k;
        double big = fabs(A[k * n + k]);
        for (idx i = k + 1; i < n; i++)
            if (fabs(A[i * n + k]) > big) {
                big = fabs(A[i * n + k]);
                p = i;
            }
        if (!(big > 0.0))
            return -1;
        if (p != k) {
            for (idx j = 0; j < n; j++) {
                double t = A[k * n + j];
                A[k * n + j] = A[p * n + j];
                A[p * n + j] = t;
            }
            for (idx j = 0; j < m; j++) {
                double t = B[k * m + j];
                B[k * m + j] = B[p * m + j];
                B[p * m + j] = t;
            }
        }
        const double piv = A[k * n + k];
        for (idx i = k + 1; i < n; i++) {
            const double l = A[i * n + k] / piv;
            if (l == 0.0)
                continue;
            for (idx j = k + 1; j < n; j++)
                A[i * n + j] -= l * A[k * n + j];
            for (idx j = 0; j < m; j++)
                B[i * m + j] -= l * B[k * m + j];
        }
    }
    for (idx i = n - 1; i >= 0; i--) {
        const double d = A[i * n + i];
        for (idx j = 0; j < m; j++) {
            double s = B[i * m + j];
            for (idx l = i + 1; l < n; l++)
                s -= A[i * n + l] * B[l * m + j];
            B[i * m + j] = s / d;
        }
    }
    return 0;
}

static double norm1(idx n, const double *A)
{
    double best = 0.0;
    for (idx j = 0; j < n; j++) {
        double s = 0.0;
        for (idx i = 0; i < n; i++)
            s += fabs(A[i * n + j]);
        if (s > best)
            best = s;
    }
    return best;
}

static double normf(idx n, const double *A)
{
    double s = 0.0;
    for (idx i = 0; i < n; i++)
        s += A[i] * A[i];
    return sqrt(s);
}

static void symmetrize(idx n, double *A)
{
    for (idx i = 0; i < n; i++)
        for (idx j = i + 1; j < n; j++) {
            const double m = 0.5 * (A[i * n + j] + A[j * n + i]);
            A[i * n + j] = A[j * n + i] = m;
        }
}

static double ell(idx n, const double *A, double nrmA, int m, double *absA, double *P, double *T)
{
    /* Al-Mohy & Higham's ell(A, m): squarings more for a backward error c_{2m+1} |||A|^{2m+1}|| /
       ||A|| above the unit roundoff; exact 1-norms of |A|^(2m+1) (the matrices are small) */
    static const double c[5] = {/* (m!)^2 / ((2m)! (2m+1)!) for m = 3, 5, 7, 9, 13 */
                                1.0 / 100800.0, 1.0 / 10059033600.0, 1.0 / 4487938430976000.0,
                                1.0 / 5914384781877411840000.0,
                                1.0 / 113250775606021113483283660800000000.0};
    const int k = m == 3 ? 0 : m == 5 ? 1 : m == 7 ? 2 : m == 9 ? 3 : 4;
    if (nrmA == 0.0)
        return 0.0;
    const idx nn = n * n;
    for (idx i = 0; i < nn; i++)
        absA[i] = P[i] = fabs(A[i]);
    for (int p = 1; p < 2 * m + 1; p++) {
        mul(n, n, n, P, absA, T);
        memcpy(P, T, (size_t)nn * sizeof(double));
    }
    const double alpha = c[k] * norm1(n, P) / nrmA;
    if (!(alpha > 0.0))
        return 0.0;
    const double e = ceil(log2(alpha / 0x1.0p-53) / (2.0 * m));
    return e > 0.0 ? e : 0.0;
}

/* one half of the degree-13 Pade sums: P = A6 (c12 A6 + c10 A4 + c8 A2) + c6 A6 + c4 A4 + c2 A2
   + c0 I, with c = b (V) or c = b + 1 (U / A); E is work */
static void pade13_half(idx n, const double *c, const double *A2, const double *A4, const double *A6,
                        double *E, double *P)
{
    const idx nn = n * n;
    for (idx i = 0; i < nn; i++)
        E[i] = c[12] * A6[i] + c[10] * A4[i] + c[8] * A2[i];
    mul(n, n, n, A6, E, P);
    for (idx i = 0; i < nn; i++)
        P[i] += c[6] * A6[i] + c[4] * A4[i] + c[2] * A2[i];
    for (idx i = 0; i < n; i++)
        P[i * n + i] += c[0];
}

/* E = expm(M), n x n, by Al-Mohy & Higham (2009), Algorithm 3.1, with exact 1-norms of the
   powers: the Pade degree m in {3, 5, 7, 9, 13} and the scaling 2^-s from
   d_p = ||A^p||_1^(1/p) and the backward-error correction ell; r_m = (V - U)^-1 (V + U),
   squared s times.  work 9 n^2 doubles */
static int expm(idx n, const double *M, double *E, double *w)
{
    static const double b3[4] = {120.0, 60.0, 12.0, 1.0};
    static const double b5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
    static const double b7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0,
                                 25200.0,    1512.0,    56.0,      1.0};
    static const double b9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                                  30270240.0,    2162160.0,    110880.0,     3960.0,
                                  90.0,          1.0};
    static const double b[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0,  129060195264000.0,   10559470521600.0,
                                 670442572800.0,      33522128640.0,       1323241920.0,
                                 40840800.0,          960960.0,            16380.0,
                                 182.0,               1.0};
    static const double theta[5] = {1.495585217958292e-2, 2.539398330063230e-1,
                                    9.504178996162932e-1, 2.097847961257068e0,
                                    5.371920351148152e0};
    const idx nn = n * n;
    double *A = w, *A2 = w + nn, *A4 = w + 2 * nn, *A6 = w + 3 * nn, *U = w + 4 * nn, *V = w + 5 * nn;
    double *X = w + 6 * nn, *Y = w + 7 * nn, *Z = w + 8 * nn;
    memcpy(A, M, (size_t)nn * sizeof(double));
    const double nrm = norm1(n, A);
    mul(n, n, n, A, A, A2);
    mul(n, n, n, A2, A2, A4);
    mul(n, n, n, A4, A2, A6);
    const double d4 = pow(norm1(n, A4), 0.25), d6 = pow(norm1(n, A6), 1.0 / 6.0);
    int m = 0;
    const double eta1 = d4 > d6 ? d4 : d6;
    if (eta1 <= theta[0] && ell(n, A, nrm, 3, X, Y, Z) == 0.0)
        m = 3;
    else if (eta1 <= theta[1] && ell(n, A, nrm, 5, X, Y, Z) == 0.0)
        m = 5;
    double d8 = 0.0, d10 = 0.0;
    if (m == 0) {
        mul(n, n, n, A4, A4, X);
        d8 = pow(norm1(n, X), 0.125);
        const double eta3 = d6 > d8 ? d6 : d8;
        if (eta3 <= theta[2] && ell(n, A, nrm, 7, X, Y, Z) == 0.0)
            m = 7;
        else if (eta3 <= theta[3] && ell(n, A, nrm, 9, X, Y, Z) == 0.0)
            m = 9;
        if (m == 0) {
            mul(n, n, n, A4, A6, X);
            d10 = pow(norm1(n, X), 0.1);
        }
    }
    int s = 0;
    if (m == 0) {
        const double eta4 = d8 > d10 ? d8 : d10, eta3 = d6 > d8 ? d6 : d8,
                     eta5 = eta3 < eta4 ? eta3 : eta4;
        s = eta5 > theta[4] ? (int)ceil(log2(eta5 / theta[4])) : 0;
        if (s < 0)
            s = 0;
        /* scale, and add the squarings ell asks for on the scaled matrix */
        const double sc = ldexp(1.0, -s);
        for (idx i = 0; i < nn; i++)
            X[i] = A[i] * sc;
        s += (int)ell(n, X, nrm * sc, 13, Y, Z, U);
        m = 13;
    }
    if (m == 13) {
        const double sc = ldexp(1.0, -s), sc2 = sc * sc;
        for (idx i = 0; i < nn; i++) {
            A[i] *= sc;
            A2[i] *= sc2;
            A4[i] *= sc2 * sc2;
            A6[i] *= sc2 * sc2 * sc2;
        }
        /* U = A [A6 (b13 A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I] */
        pade13_half(n, b + 1, A2, A4, A6, E, V);
        mul(n, n, n, A, V, U);
        /* V = A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I */
        pade13_half(n, b, A2, A4, A6, E, V);
    } else {
        /* powers A2, A4, A6, A8 (X); U = A sum_odd b_k A^(k-1), V = sum_even b_k A^k */
        const double *c = m == 3 ? b3 : m == 5 ? b5 : m == 7 ? b7 : b9;
        const double *P[5] = {NULL, A2, A4, A6, X};
        if (m == 9)
            mul(n, n, n, A4, A4, X);
        for (idx i = 0; i < nn; i++) {
            double u = 0.0, v = 0.0;
            for (int k = m / 2; k >= 1; k--) {
                u += c[2 * k + 1] * P[k][i];
                v += c[2 * k] * P[k][i];
            }
            E[i] = u;
            V[i] = v;
        }
        for (idx i = 0; i < n; i++) {
            E[i * n + i] += c[1];
            V[i * n + i] += c[0];
        }
        mul(n, n, n, A, E, U);
    }
    /* r = (V - U)^-1 (V + U) = (V + U) (V - U)^-1 (they commute), solved transposed:
       (V - U)' r' = (V + U)'.  Partial pivoting on (V - U)' is column pivoting on V - U, as
       LAPACK's getrs 'T' on the transposed factors does in scipy; with row pivoting the small
       entries of Bd of the stiff planar robot lose ~1e-9 relative, with this ~1e-11 */
    for (idx i = 0; i < n; i++)
        for (idx j = 0; j < n; j++) {
            X[j * n + i] = V[i * n + j] + U[i * n + j];
            A[j * n + i] = V[i * n + j] - U[i * n + j];
        }
    if (gesv(n, n, A, X) != 0)
        return -1;
    for (idx i = 0; i < n; i++)
        for (idx j = 0; j < n; j++)
            E[i * n + j] = X[j * n + i];
    for (int k = 0; k < s; k++) {
        mul(n, n, n, E, E, A);
        memcpy(E, A, (size_t)nn * sizeof(double));
    }
    return 0;
}

static int all_finite(idx n, const double *a)
{
    for (idx i = 0; i < n; i++)
        if (!isfinite(a[i]))
            return 0;
    return 1;
}

/* the gain of the discrete system (Ad, Bd) by the doubling; work 10 nx^2 + 2 nx nu + nu^2 */
static int dare_gain(idx nx, idx nu, const double *Ad, const double *Bd, const double *Q,
                     const double *R, double *K, double *work)
{
    const idx n2 = nx * nx;
    double *Ak = work, *Gk = Ak + n2, *Hk = Gk + n2, *W = Hk + n2, *Y1 = W + n2, *Y2 = Y1 + n2,
           *T = Y2 + n2, *Hn = T + n2, *T2 = Hn + n2, *RB = T2 + n2, *BP = RB + nx * nu,
           *S = BP + nx * nu;
    /* G0 = Bd R^-1 Bd' (RB = R^-1 Bd', nu x nx) */
    memcpy(S, R, (size_t)(nu * nu) * sizeof(double));
    for (idx i = 0; i < nu; i++)
        for (idx j = 0; j < nx; j++)
            RB[i * nx + j] = Bd[j * nu + i];
    if (gesv(nu, nx, S, RB) != 0)
        return 2;
    mul(nx, nu, nx, Bd, RB, Gk);
    symmetrize(nx, Gk);
    memcpy(Ak, Ad, (size_t)n2 * sizeof(double));
    memcpy(Hk, Q, (size_t)n2 * sizeof(double));
    symmetrize(nx, Hk);
    const double a0 = normf(n2, Ad) + 1.0;
    int converged = 0;
    for (int it = 0; it < 100; it++) {
        /* W = I + G H; Y1 = W^-1 A, Y2 = W^-1 G */
        mul(nx, nx, nx, Gk, Hk, W);
        for (idx i = 0; i < nx; i++)
            W[i * nx + i] += 1.0;
        memcpy(T, W, (size_t)n2 * sizeof(double));
        memcpy(Y1, Ak, (size_t)n2 * sizeof(double));
        if (gesv(nx, nx, T, Y1) != 0)
            return 2;
        memcpy(T, W, (size_t)n2 * sizeof(double));
        memcpy(Y2, Gk, (size_t)n2 * sizeof(double));
        if (gesv(nx, nx, T, Y2) != 0)
            return 2;
        /* H+ = H + A' H Y1 */
        mul(nx, nx, nx, Hk, Y1, T);
        mul_tn(nx, nx, nx, Ak, T, Hn);
        for (idx i = 0; i < n2; i++)
            Hn[i] += Hk[i];
        symmetrize(nx, Hn);
        /* G+ = G + A Y2 A' */
        mul(nx, nx, nx, Ak, Y2, T);
        mul_nt(nx, nx, nx, T, Ak, T2);
        for (idx i = 0; i < n2; i++)
            Gk[i] += T2[i];
        symmetrize(nx, Gk);
        /* A+ = A Y1 */
        mul(nx, nx, nx, Ak, Y1, T);
        memcpy(Ak, T, (size_t)n2 * sizeof(double));
        double dh = 0.0;
        for (idx i = 0; i < n2; i++) {
            const double d = Hn[i] - Hk[i];
            dh += d * d;
        }
        memcpy(Hk, Hn, (size_t)n2 * sizeof(double));
        if (!all_finite(n2, Hk) || !all_finite(n2, Ak) || !all_finite(n2, Gk))
            return 3;
        if (sqrt(dh) <= 4.0 * DBL_EPSILON * normf(n2, Hk) && normf(n2, Ak) <= 1e-8 * a0) {
            converged = 1;
            break;
        }
    }
    if (!converged)
        return 3;
    /* K = (R + Bd' P Bd)^-1 Bd' P Ad */
    mul_tn(nu, nx, nx, Bd, Hk, BP); /* BP = Bd' P (nu x nx) */
    mul(nu, nx, nu, BP, Bd, S);
    for (idx i = 0; i < nu * nu; i++)
        S[i] += R[i];
    mul(nu, nx, nx, BP, Ad, K);
    if (gesv(nu, nx, S, K) != 0)
        return 2;
    return all_finite(nu * nx, K) ? 0 : 3;
}

long long sf_dlqr_work(long long nx, long long nu)
{
    if (nx < 1 || nu < 1)
        return 0;
    const idx N = nx + nu;
    return 11 * N * N + 10 * nx * nx + 3 * nx * nu + nu * nu;
}

int sf_dlqr_gain(long long nx, long long nu, const double *F, const double *G, double h,
                 const double *Q, const double *R, double *K, double *work)
{
    if (nx < 1 || nu < 1 || !(isfinite(h) && h > 0) || !all_finite(nx * nx, F) ||
        !all_finite(nx * nu, G) || !all_finite(nx * nx, Q) || !all_finite(nu * nu, R))
        return 1;
    const idx N = nx + nu;
    double *M = work, *E = M + N * N, *ew = E + N * N; /* ew: the 9 N^2 of expm */
    double *Ad = ew + 9 * N * N, *Bd = Ad + nx * nx, *dw = Bd + nx * nu;
    /* 1. ZOH */
    memset(M, 0, (size_t)(N * N) * sizeof(double));
    for (idx i = 0; i < nx; i++) {
        for (idx j = 0; j < nx; j++)
            M[i * N + j] = F[i * nx + j] * h;
        for (idx j = 0; j < nu; j++)
            M[i * N + nx + j] = G[i * nu + j] * h;
    }
    if (expm(N, M, E, ew) != 0)
        return 2;
    for (idx i = 0; i < nx; i++) {
        for (idx j = 0; j < nx; j++)
            Ad[i * nx + j] = E[i * N + j];
        for (idx j = 0; j < nu; j++)
            Bd[i * nu + j] = E[i * N + nx + j];
    }
    if (!all_finite(nx * nx, Ad) || !all_finite(nx * nu, Bd))
        return 3;
    /* 2.-3. DARE and K */
    return dare_gain(nx, nu, Ad, Bd, Q, R, K, dw);
}
