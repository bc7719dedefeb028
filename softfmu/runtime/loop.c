/* The sampled closed loop's exchange steps in C: softfmu.sim.closed_loop.simulate with the
 * Slotine–Li controller (or PD+) on a plant whose substeps run in softfmu_advance.
 *
 * One call runs steps k0 .. k1 - 1 of the loop, exactly as the Python loop does them (that loop
 * stays the reference; tests check the two bit for bit):
 *
 *   controller: the compiled law kernel gives v, Yᵀσ, A (column-major), σ from the measured
 *     (q, q̇) and the reference; τ from sf_actuation_solve (A row-major); e = q_d − q;
 *     π̂ ← π̂ + (h K_π) Yᵀσ;
 *   plant: u = (τ held, 0 for f_ext) plus the disturbance when t_k ≥ start − 1e-9 h; the first
 *     substep as Integrator.advance takes it; softfmu_advance over [t_k, t_k + h]; then one
 *     noise sample y = x + scale · w (2 nq normals).
 *
 * The step whose controller or plant would fail (a non-finite input, a failing kernel, any
 * integrator failure) is not taken: the call returns its index with every state as before it,
 * and the Python loop runs that step itself (which raises with the library's message).
 * Recorded rows (every `every`-th k and k = n_steps) are written in the layout of
 * closed_loop.signal_widths.
 *
 * Build: compiled into the runtime library with advance.c, noise.c and actuation.c.
 */
#include <math.h>
#include <string.h>

#include "actuation.h"
#include "advance.h"
#include "noise.h"

/* keep in step with softfmu/sim/native_loop.py */
typedef struct {
    sf_kernel_ref step;      /* the model's step kernel (its x, u, p, h buffers) */
    const sf_settings *settings;
    const double *lower;
    double *x, *y;           /* true state, measured (2 n) */
    const double *noise_scale, *f_dist;
    double dist_start;
    double *u_prev;          /* nu + n_ext */
    double *scal;            /* h_next, h_jump (NAN: None), has_u_prev */
    sf_int *stats;           /* accepted, rejected */
    sf_rng *rng;
    double *work;            /* 4 nx + nu + n_ext */
    sf_int n, nu, n_ext;
} sf_loop_plant;

typedef struct {
    sf_kernel_ref law;       /* its inputs q, qd, q_d, qd_d, qdd_d (consecutive), π̂, ... */
    double *sig;             /* the law's first input block (5 nc) */
    double *pi_in;           /* the law's π̂ input */
    const double *v, *Ysig, *A, *sigma; /* its outputs */
    double *pi_hat, *Y_sigma; /* the controller's state */
    const double *h_K_pi;    /* h K_π (n_pi) */
    double eps, mu_max;
    double *act_work;        /* sf_actuation_work(nc) + nc nu (A row-major) */
    sf_int nc, nu, n_pi;
} sf_loop_controller;

static int all_finite(const double *a, sf_int n)
{
    for (sf_int i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

/* Steps k0 .. k1 - 1.  ref: q_d, qd_d, qdd_d at k0 .. k1 (3 blocks of (k1 - k0 + 1) nc, the
 * block for k at row k - k0).  tau_out, e_out: the controller's outputs at t_k (in/out).
 * rows: where recorded rows go (width columns each), *n_rows in: 0, out: rows written.
 * Returns k1 when every step was taken, else the index of the step not taken. */
sf_int softfmu_loop(sf_loop_plant *p, sf_loop_controller *c, double t0, double h, sf_int k0, sf_int k1,
                    sf_int every, int gauss_seidel, const double *ref_q, const double *ref_qd,
                    const double *ref_qdd, double *tau_out, double *e_out, double *rows, sf_int width,
                    sf_int *n_rows)
{
    const sf_int n = p->n, nc = c->nc, nu = p->nu, nut = p->nu + p->n_ext, nx = 2 * n;
    double *xk = p->work, *w = xk + nx, *tau = w + nx, *e = tau + nu, *u = e + nc;
    double *Arow = c->act_work, *act = Arow + nc * nu;
    double *u_in = (double *)p->step.arg[1];
    for (sf_int k = k0; k < k1; ++k) {
        const sf_int j = k - k0;
        const double *q_d = ref_q + j * nc, *qd_d = ref_qd + j * nc, *qdd_d = ref_qdd + j * nc;
        if (k % every == 0) { /* the outputs at t_k (the last row, k = n_steps, is Python's) */
            double *r = rows + (*n_rows)++ * width;
            *r++ = t0 + h * (double)k;
            memcpy(r, p->y, nx * sizeof(double)), r += nx;
            memcpy(r, p->x, nx * sizeof(double)), r += nx;
            memcpy(r, q_d, nc * sizeof(double)), r += nc;
            memcpy(r, qd_d, nc * sizeof(double)), r += nc;
            memcpy(r, qdd_d, nc * sizeof(double)), r += nc;
            memcpy(r, tau_out, nu * sizeof(double)), r += nu;
            memcpy(r, c->pi_hat, c->n_pi * sizeof(double)), r += c->n_pi;
            memcpy(r, e_out, nc * sizeof(double));
        }
        /* -- the controller's output at t_k ------------------------------------------------ */
        double *sig = c->sig;
        memcpy(sig, p->y, nc * sizeof(double));
        memcpy(sig + nc, p->y + n, nc * sizeof(double));
        memcpy(sig + 2 * nc, q_d, nc * sizeof(double));
        memcpy(sig + 3 * nc, qd_d, nc * sizeof(double));
        memcpy(sig + 4 * nc, qdd_d, nc * sizeof(double));
        if (!all_finite(sig, 5 * nc)) goto not_taken;
        memcpy(c->pi_in, c->pi_hat, c->n_pi * sizeof(double));
        if (c->law.fn(c->law.arg, c->law.res, c->law.iw, c->law.w, 0) != 0) goto not_taken;
        for (sf_int i = 0; i < nc; ++i)
            for (sf_int m = 0; m < nu; ++m) Arow[i * nu + m] = c->A[m * nc + i];
        if (sf_actuation_solve(nc, Arow, c->v, c->eps, c->mu_max, tau, act) < 0) goto not_taken;
        for (sf_int i = 0; i < nc; ++i) e[i] = q_d[i] - sig[i];
        /* -- the plant over [t_k, t_k + h] -------------------------------------------------- */
        const double *tau_p = gauss_seidel ? tau : tau_out;
        memcpy(u, tau_p, nu * sizeof(double));
        for (sf_int i = nu; i < nut; ++i) u[i] = 0.0;
        if (!all_finite(u, nut)) goto not_taken;
        const double t = k == 0 ? t0 : t0 + (double)k * h; /* Plant.t at the step's start */
        if (t >= p->dist_start - 1e-9 * h)
            for (sf_int i = 0; i < p->n_ext; ++i) u[nu + i] += p->f_dist[i];
        memcpy(u_in, u, nut * sizeof(double));
        const int jumped = p->scal[2] != 0.0 && memcmp(u, p->u_prev, nut * sizeof(double)) != 0;
        double io[5] = {softfmu_first_substep(h, p->scal[0], p->settings->h_max, jumped, p->scal[1]), NAN, NAN, NAN,
                        NAN};
        sf_int st[2] = {0, 0};
        memcpy(xk, p->x, nx * sizeof(double));
        if (softfmu_advance(p->step.fn, p->step.arg, p->step.res, p->step.iw, p->step.w, p->settings, p->lower, h,
                            xk, io, st) != 0)
            goto not_taken;
        /* -- commit: the controller's state, the plant's, its noise sample ------------------- */
        for (sf_int i = 0; i < c->n_pi; ++i) c->pi_hat[i] = c->pi_hat[i] + c->h_K_pi[i] * c->Ysig[i];
        memcpy(c->Y_sigma, c->Ysig, c->n_pi * sizeof(double));
        memcpy(p->u_prev, u, nut * sizeof(double));
        p->scal[2] = 1.0;
        p->scal[0] = io[0];
        if (jumped) p->scal[1] = io[1];
        p->stats[0] += st[0];
        p->stats[1] += st[1];
        memcpy(p->x, xk, nx * sizeof(double));
        sf_rng_normals(p->rng, w, nx);
        for (sf_int i = 0; i < nx; ++i) p->y[i] = p->x[i] + p->noise_scale[i] * w[i];
        memcpy(tau_out, tau, nu * sizeof(double));
        memcpy(e_out, e, nc * sizeof(double));
        continue;
    not_taken:
        if (k % every == 0) --*n_rows; /* the Python loop records it again */
        return k;
    }
    return k1;
}
