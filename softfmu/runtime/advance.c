/* The substep loop of softfmu.runtime.integrator.Integrator.advance, in C.
 *
 * The same algorithm, line for line, as the Python loop it replaces (that loop stays the
 * reference and the fallback; tests check the two agree): ROS34PW2 substeps through the
 * model's compiled `step` kernel, the scaled RMS error norm, the standard step-size
 * controller, the last substep landing exactly on t + H, and the domain check as lower
 * bounds on state entries.  The kernel is called through the pointer and the argument
 * buffers its Python wrapper (runtime.kernel.CFunction) already holds: nothing is copied
 * between calls except the state.
 *
 * Build: gcc -O2 -fPIC -shared advance.c -lm (done by runtime.driver, cached like a kernel).
 */
#include <math.h>
#include <string.h>

#include "advance.h"

#define SAFETY 0.9
#define FAC_MIN 0.2
#define FAC_MAX 5.0

/* max(|a|, |b|) with a NaN b propagated, as numpy.maximum does (a, accepted, is finite) */
static inline double absmax(double a, double b)
{
    a = fabs(a);
    b = fabs(b);
    return a > b ? a : b;
}

/* The scaled RMS error norm of a substep of h (inf if it is not finite: a non-finite x_new
 * enters the scale too). */
static double error_norm(const sf_settings *s, const double *x, const double *x_new, const double *err,
                         double h)
{
    const sf_int nx = s->nx, nq = nx / 2;
    double sum = 0.0;
    for (sf_int i = 0; i < nx; ++i) {
        double r;
        if (s->by_position && i >= nq) {
            const sf_int j = i - nq;
            r = h * err[i] / (s->atol + s->rtol * absmax(x[j], x_new[j]));
        } else {
            r = err[i] / (s->atol + s->rtol * absmax(x[i], x_new[i]));
        }
        sum += r * r;
    }
    const double e = sqrt(sum / (double)nx);
    return isfinite(e) ? e : INFINITY;
}

/* The head of a substep (n_sub: the substeps counted, this one included; left: what remains of
 * the span): 0 when n_sub exceeds max_substeps (the failure recorded in io: io[0] = io[2] = h);
 * else 1 with *last, whether the proposal h reaches the end (then the substep lands on it), and
 * *h_try, the substep. */
static int next_substep(const sf_settings *s, sf_int n_sub, double left, double h, int *last, double *h_try,
                        double *io)
{
    if (n_sub > s->max_substeps) {
        io[0] = h;
        io[2] = h;
        return 0;
    }
    *last = h >= left * (1 - 1e-12);
    *h_try = *last ? left : h;
    return 1;
}

/* The first entry of x at or below its lower bound, or -1 (none, or no bounds). */
static sf_int below_lower(const sf_settings *s, const double *lower, const double *x)
{
    if (s->has_lower) {
        for (sf_int i = 0; i < s->nx; ++i) {
            if (!(x[i] > lower[i]))
                return i;
        }
    }
    return -1;
}

/* After an accepted substep h_try (h: the step size proposed before it): whether x left the
 * domain; if so the failure is recorded in io (io[0] = h, io[2] = h_try, io[4] = the entry). */
static int out_of_domain(const sf_settings *s, const double *lower, const double *x, double h,
                         double h_try, double *io)
{
    const sf_int i_low = below_lower(s, lower, x);
    if (i_low < 0)
        return 0;
    io[0] = h;
    io[2] = h_try;
    io[4] = (double)i_low;
    return 1;
}

/* After a rejected substep h_try of error norm e (h: the smaller substep proposed for the retry):
 * whether h fell below h_min; if so the failure is recorded in io (io[0] = h, io[2] = h_try,
 * io[3] = e). */
static int below_h_min(const sf_settings *s, double h, double h_try, double e, double *io)
{
    if (!(h < s->h_min))
        return 0;
    io[0] = h;
    io[2] = h_try;
    io[3] = e;
    return 1;
}

/* The standard controller after an accepted substep h_try of error norm e (the interval's last
 * substep, shortened to land on its end, keeps the larger of h and the proposal). */
static double next_after_accepted(double e, double exponent, double h, double h_try, int last)
{
    const double fac = e == 0.0 ? FAC_MAX : fmin(FAC_MAX, fmax(FAC_MIN, SAFETY * pow(e, exponent)));
    return last ? fmax(h, h_try * fac) : h_try * fac;
}

/* ... and after a rejected one (a non-finite norm shrinks it the most). */
static double next_after_rejected(double e, double exponent, double h_try)
{
    const double fac = !isfinite(e) ? FAC_MIN : fmax(FAC_MIN, SAFETY * pow(e, exponent));
    return h_try * fac;
}

/* The end of a substep h_try of error norm e, x its end state if accepted (*h: the proposal it
 * was taken with): counts it, checks the domain (accepted) or h_min (rejected) and sets *h to
 * the next substep, at most h_max.  SF_OK, or the failure (recorded in io). */
static int end_substep(const sf_settings *s, const double *lower, const double *x, double e, double exponent,
                       double h_try, int last, double *h, double *io, sf_int *stats)
{
    if (e <= 1.0) {
        stats[0] += 1;
        if (out_of_domain(s, lower, x, *h, h_try, io))
            return SF_DOMAIN;
        *h = next_after_accepted(e, exponent, *h, h_try, last);
    } else {
        stats[1] += 1;
        *h = next_after_rejected(e, exponent, h_try);
        if (below_h_min(s, *h, h_try, e, io))
            return SF_H_MIN;
    }
    *h = fmin(*h, s->h_max);
    return SF_OK;
}

#define JUMP_GROWTH 1.25 /* = runtime.integrator._JUMP_GROWTH */

double softfmu_first_substep(double H, double h_next, double h_max, int jumped, double h_jump)
{
    double h = (isnan(h_next) || h_next == 0.0) ? H : h_next;
    h = fmin(h, h_max);
    if (jumped && !isnan(h_jump)) h = fmin(h, JUMP_GROWTH * h_jump);
    return h;
}

/* One interval [t, t + H] from x (overwritten with the result, or with the last accepted
 * state on failure).  io[0] in: the first substep; out: the proposed next substep.
 * io[1] out: the first accepted substep (NAN if none).  io[2] out: on failure, the last
 * substep tried; io[3]: its error norm; io[4]: the violating entry (SF_DOMAIN).
 * stats[0], stats[1]: accepted and rejected substeps, incremented.
 * arg/res/iw/w: the kernel's buffers; arg[0] is its x input, arg[3] its h input, res[0]
 * its x_new output and res[1] its err output (all of length nx except h). */
int softfmu_advance(sf_kernel step, const double **arg, double **res, sf_int *iw, double *w,
                    const sf_settings *s, const double *lower, double H, double *x, double *io,
                    sf_int *stats)
{
    const sf_int nx = s->nx;
    double *x_in = (double *)arg[0], *h_in = (double *)arg[3];
    const double *x_new = res[0], *err = res[1];
    const double exponent = -1.0 / 3.0; /* 1/(embedded order + 1) */
    double done = 0.0, h = io[0], first = NAN;
    sf_int n_sub = 0;
    io[1] = NAN;
    while (done < H) {
        int last;
        double h_try;
        if (!next_substep(s, ++n_sub, H - done, h, &last, &h_try, io))
            return SF_TOO_MANY;
        memcpy(x_in, x, (size_t)nx * sizeof(double));
        h_in[0] = h_try;
        if (step(arg, res, iw, w, 0) != 0) {
            io[2] = h_try;
            return SF_KERNEL;
        }
        const double e = error_norm(s, x, x_new, err, h_try);
        if (e <= 1.0) {
            memcpy(x, x_new, (size_t)nx * sizeof(double));
            done = last ? H : done + h_try;
            if (isnan(first)) {
                first = h_try;
                io[1] = first;
            }
        }
        const int status = end_substep(s, lower, x, e, exponent, h_try, last, &h, io, stats);
        if (status != SF_OK)
            return status;
    }
    io[0] = h;
    return SF_OK;
}

/* -- dense output: a whole run over output points, the substeps not ending on them ---------
 *
 * softfmu_dense integrates from x at t = 0 to t_out[n_out - 1] and writes x at every output
 * time t_out[0 .. n_out - 1] (strictly increasing, > 0) into x_out (row by row), by the
 * method's continuous extension between accepted substeps; only the last substep lands
 * exactly on the end.  Inputs are held, so nothing forces a substep end in between.
 *
 * method 0: ROS34PW2 (`ros`, outputs x_new, err, f0 = ẋ at x): the cubic Hermite interpolant
 *   of x, ẋ at both ends of the substep (ẋ at its end is the next call's f0; one more call
 *   after the last substep), order 3 like the method.
 * method 1: DOPRI5 (`dp`, outputs x_new, err, dense = (r2, r3, r4), stiff = (‖k7 − k6‖²,
 *   ‖x_new − x6‖²)): its own continuous extension (order 4).
 * method 2: DOPRI5 with DOPRI5's stiffness test (h ρ > 3.25 on 15 accepted substeps, six
 *   below it in a row reset the count); once it fires, ROS34PW2 for the rest of the run.
 *
 * The error norm, the step-size controller (exponent −1/(embedded order + 1)), h_max, h_min
 * and the domain check are those of softfmu_advance; max_substeps counts the substeps since
 * the last output point.  io[0] in: the first substep; out: the proposed next.  io[1] out: the
 * time of the switch to ROS34PW2 (NAN: none).  io[2..4] as in softfmu_advance.  io[5] out: the
 * time reached (x holds the state there).  stats[0], stats[1]: accepted, rejected substeps;
 * stats[2]: output rows written. */

/* x(t0 + θh) = (1 − θ) x0 + θ x1 + θ(θ − 1)((1 − 2θ)(x1 − x0) + (θ − 1) h f0 + θ h f1) */
static void hermite(sf_int nx, double theta, double h, const double *x0, const double *f0,
                    const double *x1, const double *f1, double *out)
{
    for (sf_int i = 0; i < nx; ++i) {
        const double d = x1[i] - x0[i];
        out[i] = (1.0 - theta) * x0[i] + theta * x1[i] +
                 theta * (theta - 1.0) * ((1.0 - 2.0 * theta) * d + (theta - 1.0) * h * f0[i] + theta * h * f1[i]);
    }
}

static int call(const sf_kernel_ref *k, sf_int nx, const double *x, double h)
{
    memcpy((double *)k->arg[0], x, (size_t)nx * sizeof(double));
    ((double *)k->arg[3])[0] = h;
    return k->fn(k->arg, k->res, k->iw, k->w, 0);
}

int softfmu_dense(const sf_kernel_ref *ros, const sf_kernel_ref *dp, const sf_settings *s, const double *lower,
                  sf_int method, const double *t_out, sf_int n_out, double *x, double *x_out, double *io,
                  sf_int *stats)
{
    const sf_int nx = s->nx;
    const double T = t_out[n_out - 1];
    double t = 0.0, h = io[0];
    double x0[nx], f0[nx]; /* the pending ROS34PW2 substep: its start and ẋ there */
    double t0 = 0.0, h0 = 0.0;
    int pending = 0, use_dp = method != 0;
    sf_int j = 0, passed = 0, n_since = 0, stiff_count = 0, nonstiff_count = 0;
    io[1] = NAN;
    io[5] = 0.0;
    while (t < T) {
        int last;
        double h_try;
        if (!next_substep(s, ++n_since, T - t, h, &last, &h_try, io))
            return SF_TOO_MANY;
        const sf_kernel_ref *k = use_dp ? dp : ros;
        if (call(k, nx, x, h_try) != 0) {
            io[2] = h_try;
            return SF_KERNEL;
        }
        const double *x_new = k->res[0];
        if (pending) { /* this call's f0 is ẋ at the end of the pending substep */
            for (; j < n_out && t_out[j] <= t; ++j)
                hermite(nx, (t_out[j] - t0) / h0, h0, x0, f0, x, ros->res[2], x_out + j * nx);
            pending = 0;
            stats[2] = j;
        }
        const double e = error_norm(s, x, x_new, k->res[1], h_try);
        const double exponent = k == dp ? -1.0 / 5.0 : -1.0 / 3.0; /* 1/(embedded order + 1) */
        if (e <= 1.0) {
            const double t_new = last ? T : t + h_try;
            if (use_dp) {
                const double *r = k->res[2];
                for (; j < n_out && (t_out[j] < t_new || last); ++j) {
                    double *out = x_out + j * nx;
                    if (t_out[j] >= T) {
                        memcpy(out, x_new, (size_t)nx * sizeof(double));
                        continue;
                    }
                    const double th = (t_out[j] - t) / h_try, th1 = 1.0 - th;
                    for (sf_int i = 0; i < nx; ++i)
                        out[i] = x[i] + th * ((x_new[i] - x[i]) +
                                              th1 * (r[i] + th * (r[nx + i] + th1 * r[2 * nx + i])));
                }
                stats[2] = j;
            } else if (j < n_out && t_out[j] < t_new) {
                memcpy(x0, x, (size_t)nx * sizeof(double));
                memcpy(f0, ros->res[2], (size_t)nx * sizeof(double));
                t0 = t;
                h0 = h_try;
                pending = 1;
            } else if (last && j < n_out) {
                memcpy(x_out + j * nx, x_new, (size_t)nx * sizeof(double));
                stats[2] = ++j;
            }
            if (use_dp && method == 2) {
                const double num = k->res[3][0], den = k->res[3][1];
                if (den > 0.0 && h_try * sqrt(num / den) > 3.25) {
                    nonstiff_count = 0;
                    if (++stiff_count == 15) {
                        use_dp = 0;
                        io[1] = t_new;
                    }
                } else if (++nonstiff_count == 6) {
                    stiff_count = 0;
                }
            }
            memcpy(x, x_new, (size_t)nx * sizeof(double));
            t = t_new;
            io[5] = t;
            if (passed < n_out && t_out[passed] <= t) {
                while (passed < n_out && t_out[passed] <= t) ++passed;
                n_since = 0;
            }
        }
        const int status = end_substep(s, lower, x, e, exponent, h_try, last, &h, io, stats);
        if (status != SF_OK)
            return status;
    }
    if (pending) { /* ẋ at the end: one more call (its step is not used) */
        if (call(ros, nx, x, h) != 0) {
            io[2] = h;
            return SF_KERNEL;
        }
        for (; j < n_out; ++j) {
            if (t_out[j] >= T)
                memcpy(x_out + j * nx, x, (size_t)nx * sizeof(double));
            else
                hermite(nx, (t_out[j] - t0) / h0, h0, x0, f0, x, ros->res[2], x_out + j * nx);
        }
        stats[2] = j;
    }
    io[0] = h;
    return SF_OK;
}
