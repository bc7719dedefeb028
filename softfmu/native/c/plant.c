/* The plant role: softfmu.sim.plant.Plant in C (the model's compiled step kernel, the
 * substep loop of advance.c, measurement noise, a step disturbance), with the library's
 * checks and messages.
 *
 * Per doStep(t, h): inputs checked finite; the disturbance added to f_ext when
 * t >= dist_start - 1e-9 h; softfmu_advance over [t, t + h] from the first substep the
 * library's Integrator.advance would take (h_next, h_max, and after a jump of the inputs at
 * most 1.25 times the first substep accepted after the previous jump); then one noise sample
 * (2 nq normals: the q block, then the qd block) for the measured outputs.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "sf_fmu.h"

struct sf_work {
    sf_call step;
    double x_in[SF_NX], u[SF_NUT], h[1], x_new[SF_NX], err[SF_NX];
    double x[SF_NX]; /* the loop's state (the instance's is kept on failure) */
};

sf_work *sf_role_alloc(void)
{
    sf_work *w = calloc(1, sizeof *w);
    if (w == NULL) return NULL;
    if (sf_call_alloc(&w->step, SF_STEP_FN, SF_STEP_WORK) != 0) {
        free(w);
        return NULL;
    }
    w->step.arg[0] = w->x_in;
    w->step.arg[1] = w->u;
    w->step.arg[3] = w->h;
    w->step.res[0] = w->x_new;
    w->step.res[1] = w->err;
    return w;
}

void sf_role_free(sf_work *w)
{
    if (w == NULL) return;
    sf_call_free(&w->step);
    free(w);
}

void sf_role_restored(sf_instance *inst) { inst->work->step.arg[2] = inst->s.r.p; }

/* -- noise ---------------------------------------------------------------------------- */
static void measure(sf_role_state *r)
{
#if defined(SF_HAVE_NOISE)
    double w[SF_NX];
    sf_rng_normals(&r->rng, w, SF_NX);
    for (int i = 0; i < SF_NX; ++i) r->y[i] = r->x[i] + r->noise_scale[i] * w[i];
#else
    for (int i = 0; i < SF_NX; ++i) r->y[i] = r->x[i] + 0.0; /* noise refused at initialization */
#endif
}

static void publish(sf_instance *inst)
{
    /* q, qd (measured), q_true, qd_true: consecutive */
    memcpy(&inst->s.v[SF_VR_q], inst->s.r.y, sizeof inst->s.r.y);
    memcpy(&inst->s.v[SF_VR_q_true], inst->s.r.x, sizeof inst->s.r.x);
}

/* -- the domain ----------------------------------------------------------------------- */
static int domain_message(sf_instance *inst, int i, const double *x)
{
#if defined(SF_MODEL_ROBOT3D)
    char a[40], b[40];
    const int seg = i / 3;
    return sf_fail(inst,
                   "Segment %d: \xce\xb4L must be > \xe2\x88\x92L0 = %s m (segment length L0 + \xce\xb4L > 0), "
                   "got \xce\xb4L = %s m.",
                   seg + 1, sf_g(-inst->s.r.p[SF_P_L0 + seg], a, sizeof a), sf_g(x[i], b, sizeof b));
#else
    char a[40], b[40];
    return sf_fail(inst, "state entry %d must be > %s, got %s", i + 1, sf_g(inst->s.r.lower[i], a, sizeof a),
                   sf_g(x[i], b, sizeof b));
#endif
}

/* -- initialization ------------------------------------------------------------------- */
static double par(const sf_instance *inst, int vr) { return inst->s.v[vr]; }

static int positive(sf_instance *inst, const char *name, double v)
{
    char b[40];
    if (isfinite(v) && v > 0) return 0;
    return sf_fail(inst, "integrator: %s must be > 0, got %s", name, sf_repr(v, b, sizeof b));
}

static int optional_positive(sf_instance *inst, const char *name, double v, double *out)
{
    char b[40];
    if (v == 0) { /* 0 = None */
        *out = NAN;
        return 0;
    }
    if (isfinite(v) && v > 0) {
        *out = v;
        return 0;
    }
    return sf_fail(inst, "integrator: %s must be > 0 s or None, got %s", name, sf_repr(v, b, sizeof b));
}

int sf_role_init(sf_instance *inst)
{
    sf_role_state *r = &inst->s.r;
    char b[64];
    if (sf_model_params(inst, r->p) != 0) return 1;
    /* integrator settings (the velocity error measure is read first, as the library does) */
    const double ve = par(inst, SF_VR_integrator_velocity_error);
    if (!(ve == 0 || ve == 1))
        return sf_fail(inst, "integrator_velocity_error must be 0 (absolute) or 1 (position), got %d", (int)ve);
    sf_settings *s = &r->settings;
    s->rtol = par(inst, SF_VR_integrator_rtol);
    s->atol = par(inst, SF_VR_integrator_atol);
    s->h_min = par(inst, SF_VR_integrator_h_min);
    if (positive(inst, "rtol", s->rtol) || positive(inst, "atol", s->atol) || positive(inst, "h_min", s->h_min))
        return 1;
    double h_max = NAN;
    if (optional_positive(inst, "h_init", par(inst, SF_VR_integrator_h_init), &r->h_init) ||
        optional_positive(inst, "h_max", par(inst, SF_VR_integrator_h_max), &h_max))
        return 1;
    s->h_max = isnan(h_max) ? INFINITY : h_max;
    s->by_position = ve == 1;
    const double ms = par(inst, SF_VR_integrator_max_substeps);
    if (ms < 1) return sf_fail(inst, "integrator: max_substeps must be >= 1, got %d", (int)ms);
    s->max_substeps = (long long)ms;
    s->nx = SF_NX;
    /* noise */
    const double q_std = par(inst, SF_VR_noise_q_std), qd_std = par(inst, SF_VR_noise_qd_std);
    if (!(isfinite(q_std) && q_std >= 0)) return sf_fail(inst, "noise: q_std must be >= 0, got %s", sf_repr(q_std, b, 40));
    if (!(isfinite(qd_std) && qd_std >= 0))
        return sf_fail(inst, "noise: qd_std must be >= 0, got %s", sf_repr(qd_std, b, 40));
    const double seed = par(inst, SF_VR_noise_seed);
    if (seed < 0) return sf_fail(inst, "noise: seed must be a non-negative integer, got %d", (int)seed);
    /* disturbance */
    const double mag = par(inst, SF_VR_dist_magnitude);
    if (!isfinite(mag)) return sf_fail(inst, "disturbance: magnitude must be finite, got %s", sf_repr(mag, b, 40));
    double d[SF_DIM], norm2 = 0;
    int finite = 1;
    for (int i = 0; i < SF_DIM; ++i) {
        d[i] = par(inst, SF_VR_dist_direction + i);
        finite &= isfinite(d[i]) != 0;
        norm2 += d[i] * d[i];
    }
    if (!finite || (mag != 0 && norm2 == 0)) {
        char t[256] = "(", e[40];
        for (int i = 0; i < SF_DIM; ++i) {
            strncat(t, sf_repr(d[i], e, sizeof e), sizeof t - strlen(t) - 1);
            strncat(t, i + 1 < SF_DIM ? ", " : ")", sizeof t - strlen(t) - 1);
        }
        return sf_fail(inst, "disturbance: direction must be a finite non-zero vector, got %s", t);
    }
    r->dist_start = par(inst, SF_VR_dist_start);
    if (isnan(r->dist_start)) return sf_fail(inst, "disturbance: start must be a time in s, got nan");
    /* the state */
    for (int i = 0; i < SF_NQ; ++i) {
        r->x[i] = par(inst, SF_VR_q0 + i);
        r->x[SF_NQ + i] = par(inst, SF_VR_qd0 + i);
    }
    for (int i = 0; i < SF_NX; ++i)
        if (!isfinite(r->x[i])) return sf_fail(inst, "state entry %d is not finite (%s)", i + 1, sf_repr(r->x[i], b, 40));
    for (int i = 0; i < SF_NX; ++i) r->lower[i] = -INFINITY;
#if defined(SF_MODEL_ROBOT3D)
    for (int i = 2; i < SF_NQ; i += 3) r->lower[i] = -r->p[SF_P_L0 + i / 3];
    s->has_lower = 1;
#else
    s->has_lower = 0;
#endif
    for (int i = 0; i < SF_NX; ++i)
        if (!(r->x[i] > r->lower[i])) return domain_message(inst, i, r->x);
    /* derived: the disturbance force on every tip, the noise scale */
    const double norm = sqrt(norm2);
    for (int i = 0; i < SF_NEXT; ++i)
        r->f_dist[i] = (mag == 0 || norm == 0) ? 0.0 : mag * d[i % SF_DIM] / norm;
    for (int i = 0; i < SF_NQ; ++i) {
        r->noise_scale[i] = q_std;
        r->noise_scale[SF_NQ + i] = qd_std;
    }
    r->h_next = r->h_init;
    r->h_jump = NAN;
    r->has_u_prev = 0;
    r->accepted = r->rejected = 0;
#if defined(SF_HAVE_NOISE)
    sf_rng_seed(&r->rng, (uint64_t)seed);
#else
    if (q_std != 0 || qd_std != 0)
        return sf_fail(inst, "noise: this build of %s has no noise generator (noise_q_std and noise_qd_std must be 0)",
                       SF_IDENTIFIER);
#endif
    measure(r);
    sf_role_restored(inst);
    publish(inst);
    return 0;
}

/* -- one communication step ------------------------------------------------------------- */
int sf_role_step(sf_instance *inst, double t, double H)
{
    sf_role_state *r = &inst->s.r;
    sf_work *w = inst->work;
    char b[40];
    double *u = w->u;
    for (int i = 0; i < SF_NU; ++i) u[i] = inst->s.v[SF_VR_tau + i];
    for (int i = 0; i < SF_NEXT; ++i) u[SF_NU + i] = inst->s.v[SF_VR_f_ext + i];
    for (int i = 0; i < SF_NUT; ++i) {
        if (!isfinite(u[i])) {
            const int tau = i < SF_NU;
            return sf_fail(inst, "input %s[%d] is not finite (%s)", tau ? "tau" : "f_ext", tau ? i + 1 : i - SF_NU + 1,
                           sf_repr(u[i], b, sizeof b));
        }
    }
    if (t >= r->dist_start - 1e-9 * H)
        for (int i = 0; i < SF_NEXT; ++i) u[SF_NU + i] += r->f_dist[i];
    /* Integrator.advance: the first substep */
    const int jumped = r->has_u_prev && memcmp(u, r->u_prev, sizeof r->u_prev) != 0;
    memcpy(r->u_prev, u, sizeof r->u_prev);
    r->has_u_prev = 1;
    double io[5] = {softfmu_first_substep(H, r->h_next, r->settings.h_max, jumped, r->h_jump), NAN, NAN, NAN, NAN};
    sf_int stats[2] = {0, 0};
    memcpy(w->x, r->x, sizeof w->x);
    const int status = softfmu_advance(w->step.fn, w->step.arg, w->step.res, w->step.iw, w->step.w, &r->settings,
                                       r->lower, H, w->x, io, stats);
    r->accepted += stats[0];
    r->rejected += stats[1];
    switch (status) {
    case SF_OK: break;
    case SF_TOO_MANY:
        return sf_fail(inst,
                       "integrator: more than %lld substeps in one interval of %g s (last substep %.3g s): the state "
                       "diverges or the problem is too stiff",
                       r->settings.max_substeps, H, io[2]);
    case SF_H_MIN: return sf_fail(inst, "integrator: substep fell below h_min = %g s (error norm %.3g)", r->settings.h_min, io[3]);
    case SF_DOMAIN: return domain_message(inst, (int)io[4], w->x);
    default: return sf_fail(inst, "%s failed", SF_STEP_NAME);
    }
    r->h_next = io[0];
    if (jumped) r->h_jump = io[1];
    memcpy(r->x, w->x, sizeof r->x);
    measure(r);
    publish(inst);
    return 0;
}
