/* The controller role: the library's sampled controllers in C (softfmu.control), with the
 * same checks and messages.  Per doStep(t, h): τ from the inputs at t (held over the step),
 * then the internal state advanced by h.
 *
 *  - Slotine–Li: the compiled law kernel gives v = Y π̂ + K_d σ, Yᵀσ, A(q), σ;
 *    τ = damped A⁻¹ v (sf_actuation_solve); π̂ += h K_π Yᵀσ.
 *  - PD+: the same law with π̂ = π(nominal parameters) (the pi kernel), K_π = 0.
 *  - computed torque: the terms kernel; v = B (q̈_d + K_v ė + K_p e) + C q̇ + G + K q + D q̇.
 *  - LQR: at initialization, the nominal model linearized at (q*, 0) by central differences
 *    of the dyn kernel (the library's linearize), u* from A u* = G + K q*, the gain from
 *    sf_dlqr_gain (ZOH + DARE); τ = u* − K [q − q_d; q̇ − q̇_d].
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "sf_fmu.h"

#include "actuation.h"
#if defined(SF_CONTROLLER_LQR)
#include "lqr.h"
#endif

#define NQ SF_NQ
#define NU SF_NU
#define NX (2 * SF_NQ)

struct sf_work {
#if defined(SF_CONTROLLER_SLOTINE_LI) || defined(SF_CONTROLLER_PD_PLUS)
    sf_call law;
    double v[NQ], Ysig[SF_NPI], A[NQ * NU], sigma[NQ];
#elif defined(SF_CONTROLLER_COMPUTED_TORQUE)
    sf_call terms;
    double B[NQ * NQ], Cqd[NQ], G[NQ], A[NQ * NU], J_tip[NQ * SF_NEXT], K[NQ * NQ], D[NQ * NQ];
#else
    sf_call terms, dyn;
    double q[NQ], qd[NQ], B[NQ * NQ], Cqd[NQ], G[NQ], A[NQ * NU], J_tip[NQ * SF_NEXT], K[NQ * NQ], D[NQ * NQ];
    double x[NX], u[NU + SF_NEXT], qdd[NQ];
#endif
    double Arow[NQ * NU]; /* A row-major */
    double tau[NU];
    double *scratch; /* actuation / LQR work */
};

sf_work *sf_role_alloc(void)
{
    sf_work *w = calloc(1, sizeof *w);
    if (w == NULL) return NULL;
    int bad = 0;
#if defined(SF_CONTROLLER_SLOTINE_LI) || defined(SF_CONTROLLER_PD_PLUS)
    bad |= sf_call_alloc(&w->law, SF_LAW_FN, SF_LAW_WORK);
    if (!bad) {
        w->law.res[0] = w->v;
        w->law.res[1] = w->Ysig;
        w->law.res[2] = w->A;
        w->law.res[3] = w->sigma;
    }
    w->scratch = calloc((size_t)sf_actuation_work(NQ) + 1, sizeof(double));
#else
    bad |= sf_call_alloc(&w->terms, SF_TERMS_FN, SF_TERMS_WORK);
    if (!bad) {
        double *outs[] = {w->B, w->Cqd, w->G, w->A, w->J_tip, w->K, w->D};
        for (int i = 0; i < 7; ++i) w->terms.res[i] = outs[i];
    }
#if defined(SF_CONTROLLER_COMPUTED_TORQUE)
    w->scratch = calloc((size_t)sf_actuation_work(NQ) + 1, sizeof(double));
#else
    bad |= sf_call_alloc(&w->dyn, SF_DYN_FN, SF_DYN_WORK);
    if (!bad) {
        w->terms.arg[0] = w->q;
        w->terms.arg[1] = w->qd;
        w->dyn.arg[0] = w->x;
        w->dyn.arg[1] = w->u;
        w->dyn.res[0] = w->qdd;
    }
    w->scratch = calloc((size_t)sf_dlqr_work(NX, NU) + 1, sizeof(double));
#endif
#endif
    if (bad || w->scratch == NULL) {
        sf_role_free(w);
        return NULL;
    }
    return w;
}

void sf_role_free(sf_work *w)
{
    if (w == NULL) return;
#if defined(SF_CONTROLLER_SLOTINE_LI) || defined(SF_CONTROLLER_PD_PLUS)
    sf_call_free(&w->law);
#else
    sf_call_free(&w->terms);
#if defined(SF_CONTROLLER_LQR)
    sf_call_free(&w->dyn);
#endif
#endif
    free(w->scratch);
    free(w);
}

/* the kernels' inputs that live in the instance (signals, parameters, state) */
void sf_role_restored(sf_instance *inst)
{
    sf_work *w = inst->work;
    double *v = inst->s.v;
    sf_role_state *r = &inst->s.r;
#if defined(SF_CONTROLLER_SLOTINE_LI) || defined(SF_CONTROLLER_PD_PLUS)
    const double *in[] = {v + SF_VR_q, v + SF_VR_qd, v + SF_VR_q_d, v + SF_VR_qd_d, v + SF_VR_qdd_d,
                          r->pi_hat, v + SF_VR_Lambda, v + SF_VR_Kd, r->gdir, r->p};
    for (int i = 0; i < 10; ++i) w->law.arg[i] = in[i];
#elif defined(SF_CONTROLLER_COMPUTED_TORQUE)
    w->terms.arg[0] = v + SF_VR_q;
    w->terms.arg[1] = v + SF_VR_qd;
    w->terms.arg[2] = r->p;
#else
    (void)v;
    w->terms.arg[2] = r->p;
    w->dyn.arg[2] = r->p;
#endif
}

/* -- checks (the library's _diag and friends) ----------------------------------------------- */
static int diag(sf_instance *inst, const char *name, int vr, int size, int allow_zero, double *out)
{
    char b[40];
    for (int i = 0; i < size; ++i) {
        const double x = inst->s.v[vr + i];
        if (!isfinite(x) || (allow_zero ? x < 0 : x <= 0))
            return sf_fail(inst, "%s[%d] must be %s, got %s", name, i + 1, allow_zero ? ">= 0" : "> 0",
                           sf_g(x, b, sizeof b));
        if (out) out[i] = x;
    }
    return 0;
}

static int inputs_finite(sf_instance *inst)
{
    static const char *const names[] = {"q", "qd", "q_d", "qd_d", "qdd_d"};
    const int vrs[] = {SF_VR_q, SF_VR_qd, SF_VR_q_d, SF_VR_qd_d, SF_VR_qdd_d};
    char b[40];
    for (int k = 0; k < 5; ++k)
        for (int i = 0; i < NQ; ++i) {
            const double x = inst->s.v[vrs[k] + i];
            if (!isfinite(x))
                return sf_fail(inst, "controller input %s[%d] is not finite (%s)", names[k], i + 1,
                               sf_repr(x, b, sizeof b));
        }
    return 0;
}

#if !defined(SF_CONTROLLER_LQR)
static int actuation_params(sf_instance *inst)
{
    char b[40];
    sf_role_state *r = &inst->s.r;
    r->eps = inst->s.v[SF_VR_actuation_eps];
    r->mu_max = inst->s.v[SF_VR_actuation_mu_max];
    if (!(isfinite(r->eps) && r->eps > 0))
        return sf_fail(inst, "actuation inverse: eps must be > 0, got %s", sf_repr(r->eps, b, sizeof b));
    if (!(isfinite(r->mu_max) && r->mu_max > 0))
        return sf_fail(inst, "actuation inverse: mu_max must be > 0, got %s", sf_repr(r->mu_max, b, sizeof b));
    return 0;
}

/* τ from A τ = v (A column-major nq × nu from the kernel) */
static int solve(sf_instance *inst, const double *A, const double *v, double *tau)
{
    sf_work *w = inst->work;
    for (int i = 0; i < NQ; ++i)
        for (int j = 0; j < NU; ++j) w->Arow[i * NU + j] = A[j * NQ + i];
    const int rc = sf_actuation_solve(NQ, w->Arow, v, inst->s.r.eps, inst->s.r.mu_max, tau, w->scratch);
    if (rc < 0) return sf_fail(inst, "actuation: A(q) or the right-hand side v is not finite (A or the model diverged)");
    return 0;
}
#endif

static void publish(sf_instance *inst, const double *tau, const double *e)
{
    memcpy(&inst->s.v[SF_VR_tau], tau, NU * sizeof(double));
    memcpy(&inst->s.v[SF_VR_e], e, NQ * sizeof(double));
}

/* -- Slotine–Li and PD+ ------------------------------------------------------------------- */
#if defined(SF_CONTROLLER_SLOTINE_LI) || defined(SF_CONTROLLER_PD_PLUS)
int sf_role_init(sf_instance *inst)
{
    sf_role_state *r = &inst->s.r;
    if (sf_model_params(inst, r->p) != 0 || actuation_params(inst) != 0) return 1;
    if (diag(inst, "Lambda", SF_VR_Lambda, NQ, 0, NULL) || diag(inst, "Kd", SF_VR_Kd, NQ, 0, NULL)) return 1;
#if defined(SF_CONTROLLER_SLOTINE_LI)
    if (diag(inst, "K_pi", SF_VR_K_pi, SF_NPI, 1, r->K_pi)) return 1;
    for (int i = 0; i < SF_NPI; ++i) {
        r->pi_hat0[i] = inst->s.v[SF_VR_pi_hat0 + i];
        if (!isfinite(r->pi_hat0[i]))
            return sf_fail(inst, "pi_hat0 must have %d finite entries, got %d", SF_NPI, SF_NPI);
    }
#else
    {
        sf_call pi;
        if (sf_call_alloc(&pi, SF_PI_FN, SF_PI_WORK) != 0) return sf_fail(inst, "out of memory");
        pi.arg[0] = r->p;
        pi.res[0] = r->pi_hat0;
        const int rc = pi.fn(pi.arg, pi.res, pi.iw, pi.w, 0);
        sf_call_free(&pi);
        if (rc != 0) return sf_fail(inst, "%s failed", SF_PI_NAME);
        for (int i = 0; i < SF_NPI; ++i) r->K_pi[i] = 0.0;
    }
#endif
    /* ĝ = g/|g| (0 without gravity) */
    double norm2 = 0;
    for (int i = 0; i < SF_N_AXES; ++i) norm2 += r->p[SF_P_g + i] * r->p[SF_P_g + i];
    const double norm = sqrt(norm2);
    for (int i = 0; i < SF_N_AXES; ++i) r->gdir[i] = norm > 0 ? r->p[SF_P_g + i] / norm : 0.0;
    memcpy(r->pi_hat, r->pi_hat0, sizeof r->pi_hat);
    memcpy(&inst->s.v[SF_VR_pi_hat], r->pi_hat, SF_NPI * sizeof(double));
    sf_role_restored(inst);
    return 0;
}

int sf_role_step(sf_instance *inst, double t, double h)
{
    (void)t;
    sf_role_state *r = &inst->s.r;
    sf_work *w = inst->work;
    if (inputs_finite(inst)) return 1;
    sf_role_restored(inst);
    if (w->law.fn(w->law.arg, w->law.res, w->law.iw, w->law.w, 0) != 0) return sf_fail(inst, "%s failed", SF_LAW_NAME);
    if (solve(inst, w->A, w->v, w->tau)) return 1;
    double e[NQ];
    for (int i = 0; i < NQ; ++i) e[i] = inst->s.v[SF_VR_q_d + i] - inst->s.v[SF_VR_q + i];
    for (int i = 0; i < SF_NPI; ++i) r->pi_hat[i] = r->pi_hat[i] + h * r->K_pi[i] * w->Ysig[i];
    publish(inst, w->tau, e);
    memcpy(&inst->s.v[SF_VR_pi_hat], r->pi_hat, SF_NPI * sizeof(double));
    return 0;
}

/* -- computed torque ------------------------------------------------------------------------ */
#elif defined(SF_CONTROLLER_COMPUTED_TORQUE)
int sf_role_init(sf_instance *inst)
{
    if (sf_model_params(inst, inst->s.r.p) != 0 || actuation_params(inst) != 0) return 1;
    if (diag(inst, "Kp", SF_VR_Kp, NQ, 0, NULL) || diag(inst, "Kv", SF_VR_Kv, NQ, 0, NULL)) return 1;
    sf_role_restored(inst);
    return 0;
}

int sf_role_step(sf_instance *inst, double t, double h)
{
    (void)t;
    (void)h;
    sf_work *w = inst->work;
    const double *v = inst->s.v;
    if (inputs_finite(inst)) return 1;
    sf_role_restored(inst);
    if (w->terms.fn(w->terms.arg, w->terms.res, w->terms.iw, w->terms.w, 0) != 0)
        return sf_fail(inst, "%s failed", SF_TERMS_NAME);
    const double *q = v + SF_VR_q, *qd = v + SF_VR_qd;
    double e[NQ], ed[NQ], a[NQ], rhs[NQ];
    for (int i = 0; i < NQ; ++i) {
        e[i] = v[SF_VR_q_d + i] - q[i];
        ed[i] = v[SF_VR_qd_d + i] - qd[i];
        a[i] = v[SF_VR_qdd_d + i] + v[SF_VR_Kv + i] * ed[i] + v[SF_VR_Kp + i] * e[i];
    }
    for (int i = 0; i < NQ; ++i) {
        double Ba = 0, Kq = 0, Dqd = 0;
        for (int j = 0; j < NQ; ++j) {
            Ba += w->B[j * NQ + i] * a[j];
            Kq += w->K[j * NQ + i] * q[j];
            Dqd += w->D[j * NQ + i] * qd[j];
        }
        rhs[i] = Ba + w->Cqd[i] + w->G[i] + Kq + Dqd;
    }
    if (solve(inst, w->A, rhs, w->tau)) return 1;
    publish(inst, w->tau, e);
    return 0;
}

/* -- LQR ------------------------------------------------------------------------------------ */
#else
/* u* with A u* = G + K q* (the library's baselines.static_input): every sum in index order,
 * then the damped inverse with eps = mu_max = 1e-12 of A, or of the normal equations
 * AᵀA u* = Aᵀv when A has fewer columns than rows */
static int static_input(sf_instance *inst)
{
    sf_work *w = inst->work;
    sf_role_state *r = &inst->s.r;
    double v[NQ], N[NU * NU], b[NU];
    for (int i = 0; i < NQ; ++i) {
        double s = 0.0;
        for (int j = 0; j < NQ; ++j) s += w->K[j * NQ + i] * r->q_star[j]; /* K column-major */
        v[i] = w->G[i] + s;
    }
    if (NQ == NU) {
        for (int i = 0; i < NQ; ++i)
            for (int j = 0; j < NU; ++j) N[i * NU + j] = w->A[j * NQ + i];
        memcpy(b, v, sizeof b);
    } else {
        for (int k = 0; k < NU; ++k) {
            for (int l = 0; l < NU; ++l) {
                double s = 0.0;
                for (int i = 0; i < NQ; ++i) s += w->A[k * NQ + i] * w->A[l * NQ + i];
                N[k * NU + l] = s;
            }
            double s = 0.0;
            for (int i = 0; i < NQ; ++i) s += w->A[k * NQ + i] * v[i];
            b[k] = s;
        }
    }
    double *work = calloc((size_t)sf_actuation_work(NU) + 1, sizeof(double));
    if (work == NULL) return sf_fail(inst, "out of memory");
    const int rc = sf_actuation_solve(NU, N, b, 1e-12, 1e-12, r->u_star, work);
    free(work);
    if (rc < 0) return sf_fail(inst, "LQR: A(q_star) or G + K q_star is not finite");
    return 0;
}

static int f_eval(sf_instance *inst, const double *x, const double *u, double *out)
{
    sf_work *w = inst->work;
    memcpy(w->x, x, sizeof w->x);
    memcpy(w->u, u, NU * sizeof(double));
    for (int i = 0; i < SF_NEXT; ++i) w->u[NU + i] = 0.0;
    if (w->dyn.fn(w->dyn.arg, w->dyn.res, w->dyn.iw, w->dyn.w, 0) != 0) return sf_fail(inst, "%s failed", SF_DYN_NAME);
    memcpy(out, x + NQ, NQ * sizeof(double));
    memcpy(out + NQ, w->qdd, NQ * sizeof(double));
    return 0;
}

int sf_role_init(sf_instance *inst)
{
    sf_role_state *r = &inst->s.r;
    sf_work *w = inst->work;
    char b[40];
    if (sf_model_params(inst, r->p) != 0) return 1;
    r->h_design = inst->s.v[SF_VR_h];
    if (!(isfinite(r->h_design) && r->h_design > 0))
        return sf_fail(inst, "LQR: h must be > 0 s, got %s", sf_repr(r->h_design, b, sizeof b));
    sf_role_restored(inst);
    /* linearize at (q*, 0): u* holds q* (A u* = G + K q*) */
    for (int i = 0; i < NQ; ++i) {
        r->q_star[i] = inst->s.v[SF_VR_q_star + i];
        w->q[i] = r->q_star[i];
        w->qd[i] = 0.0;
    }
    if (w->terms.fn(w->terms.arg, w->terms.res, w->terms.iw, w->terms.w, 0) != 0)
        return sf_fail(inst, "%s failed", SF_TERMS_NAME);
    if (static_input(inst)) return 1;
    double x0[NX], F[NX * NX], G[NX * NU], fp[NX], fm[NX], xp[NX], xm[NX], up[NU], um[NU];
    const double eps = 1e-6;
    for (int i = 0; i < NQ; ++i) {
        x0[i] = r->q_star[i];
        x0[NQ + i] = 0.0;
    }
    for (int j = 0; j < NX; ++j) {
        const double d = eps * fmax(1.0, fabs(x0[j]));
        memcpy(xp, x0, sizeof xp);
        memcpy(xm, x0, sizeof xm);
        xp[j] += d;
        xm[j] -= d;
        if (f_eval(inst, xp, r->u_star, fp) || f_eval(inst, xm, r->u_star, fm)) return 1;
        for (int i = 0; i < NX; ++i) F[i * NX + j] = (fp[i] - fm[i]) / (2 * d);
    }
    for (int j = 0; j < NU; ++j) {
        const double d = eps * fmax(1.0, fabs(r->u_star[j]));
        memcpy(up, r->u_star, sizeof up);
        memcpy(um, r->u_star, sizeof um);
        up[j] += d;
        um[j] -= d;
        if (f_eval(inst, x0, up, fp) || f_eval(inst, x0, um, fm)) return 1;
        for (int i = 0; i < NX; ++i) G[i * NU + j] = (fp[i] - fm[i]) / (2 * d);
    }
    double Q[NX * NX], R[NU * NU], qq[NQ], qqd[NQ], rr[NU];
    if (diag(inst, "Q_q", SF_VR_Q_q, NQ, 0, qq) || diag(inst, "Q_qd", SF_VR_Q_qd, NQ, 1, qqd) ||
        diag(inst, "R", SF_VR_R, NU, 0, rr))
        return 1;
    memset(Q, 0, sizeof Q);
    memset(R, 0, sizeof R);
    for (int i = 0; i < NQ; ++i) {
        Q[i * NX + i] = qq[i];
        Q[(NQ + i) * NX + NQ + i] = qqd[i];
    }
    for (int i = 0; i < NU; ++i) R[i * NU + i] = rr[i];
    if (sf_dlqr_gain(NX, NU, F, G, r->h_design, Q, R, r->K, w->scratch) != 0)
        return sf_fail(inst, "LQR: the discrete Riccati equation has no stabilizing solution");
    return 0;
}

int sf_role_step(sf_instance *inst, double t, double h)
{
    (void)t;
    sf_role_state *r = &inst->s.r;
    const double *v = inst->s.v;
    if (fabs(r->h_design - h) > 1e-9 * r->h_design && !r->warned) {
        sf_fail(inst, "LQR designed for h = %g s, stepped with h = %g s", r->h_design, h); /* a warning */
        r->warned = 1;
    }
    char keep[sizeof inst->msg];
    memcpy(keep, inst->msg, sizeof keep);
    if (inputs_finite(inst)) return 1;
    double dx[NX], tau[NU], e[NQ];
    for (int i = 0; i < NQ; ++i) {
        dx[i] = v[SF_VR_q + i] - v[SF_VR_q_d + i];
        dx[NQ + i] = v[SF_VR_qd + i] - v[SF_VR_qd_d + i];
        e[i] = v[SF_VR_q_d + i] - v[SF_VR_q + i];
    }
    for (int i = 0; i < NU; ++i) {
        double Kdx = 0;
        for (int j = 0; j < NX; ++j) Kdx += r->K[i * NX + j] * dx[j];
        tau[i] = r->u_star[i] - Kdx;
    }
    publish(inst, tau, e);
    memcpy(inst->msg, keep, sizeof keep);
    return 0;
}
#endif
