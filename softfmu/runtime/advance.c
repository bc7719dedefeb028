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

typedef long long sf_int;
typedef int (*sf_kernel)(const double **arg, double **res, sf_int *iw, double *w, int mem);

/* keep in step with runtime/driver.py */
typedef struct {
    double rtol, atol, h_max, h_min; /* h_max: INFINITY for no limit */
    sf_int max_substeps;
    sf_int by_position; /* velocity_error == "position" */
    sf_int nx;          /* 2 nq */
    sf_int has_lower;   /* lower[] holds a bound for every entry (-INFINITY: none) */
} sf_settings;

enum { SF_OK = 0, SF_TOO_MANY = 1, SF_H_MIN = 2, SF_DOMAIN = 3, SF_KERNEL = 4 };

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
    const sf_int nx = s->nx, nq = nx / 2;
    double *x_in = (double *)arg[0], *h_in = (double *)arg[3];
    const double *x_new = res[0], *err = res[1];
    const double exponent = -1.0 / 3.0; /* 1/(embedded order + 1) */
    double done = 0.0, h = io[0], first = NAN;
    sf_int n_sub = 0;
    io[1] = NAN;
    while (done < H) {
        if (++n_sub > s->max_substeps) {
            io[0] = h;
            io[2] = h;
            return SF_TOO_MANY;
        }
        const int last = h >= (H - done) * (1 - 1e-12);
        const double h_try = last ? (H - done) : h;
        memcpy(x_in, x, (size_t)nx * sizeof(double));
        h_in[0] = h_try;
        if (step(arg, res, iw, w, 0) != 0) {
            io[2] = h_try;
            return SF_KERNEL;
        }
        double sum = 0.0;
        for (sf_int i = 0; i < nx; ++i) {
            double r;
            if (s->by_position && i >= nq) {
                const sf_int j = i - nq;
                r = h_try * err[i] / (s->atol + s->rtol * absmax(x[j], x_new[j]));
            } else {
                r = err[i] / (s->atol + s->rtol * absmax(x[i], x_new[i]));
            }
            sum += r * r;
        }
        double e = sqrt(sum / (double)nx);
        if (!isfinite(e)) e = INFINITY; /* also a non-finite x_new (it enters the scale) */
        if (e <= 1.0) {
            memcpy(x, x_new, (size_t)nx * sizeof(double));
            done = last ? H : done + h_try;
            stats[0] += 1;
            if (isnan(first)) {
                first = h_try;
                io[1] = first;
            }
            if (s->has_lower) {
                for (sf_int i = 0; i < nx; ++i) {
                    if (!(x[i] > lower[i])) {
                        io[0] = h;
                        io[2] = h_try;
                        io[4] = (double)i;
                        return SF_DOMAIN;
                    }
                }
            }
            const double fac = e == 0.0 ? FAC_MAX : fmin(FAC_MAX, fmax(FAC_MIN, SAFETY * pow(e, exponent)));
            h = last ? fmax(h, h_try * fac) : h_try * fac;
        } else {
            stats[1] += 1;
            const double fac = !isfinite(e) ? FAC_MIN : fmax(FAC_MIN, SAFETY * pow(e, exponent));
            h = h_try * fac;
            if (h < s->h_min) {
                io[0] = h;
                io[2] = h_try;
                io[3] = e;
                return SF_H_MIN;
            }
        }
        h = fmin(h, s->h_max);
    }
    io[0] = h;
    return SF_OK;
}
