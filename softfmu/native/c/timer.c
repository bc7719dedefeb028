/* Measurement only (softfmu bench --native --breakdown): where the time of one exchange step
 * goes, timed in C, without Python in the loop.
 *
 * sf_time_exchange runs the softfmu master's Jacobi loop (cosim/master.py: every component's
 * doStep(t_k, h), then every output into y, then every input from y) on FMU instances the
 * master has already instantiated and initialized, through the same fmi2 function pointers, and
 * writes the nanoseconds of every call of every step into a table, so that the caller can take
 * medians (robust to the preemption of a shared machine).  A status other than fmi2OK/fmi2Warning
 * stops the loop (the caller reports it through the master's check).
 *
 * sf_time_kernel calls one CasADi kernel n times on fixed inputs and writes each call's ns.
 *
 * Build: cc -O2 -fPIC -shared timer.c (done by softfmu.native.breakdown, in a temporary folder).
 */
#include <stddef.h>
#include <time.h>

typedef int (*sf_step_fn)(void *c, double t, double h, int no_set_prior);
typedef int (*sf_rw_fn)(void *c, const unsigned *vr, size_t n, double *value);
typedef int (*sf_kernel_fn)(const double **arg, double **res, long long *iw, double *w, int mem);

/* one component's exchange, as cosim/instance.py's Port (no linear transformation) */
typedef struct {
    void *c;
    sf_step_fn step;
    sf_rw_fn get, set;
    const unsigned *out_vr;
    size_t n_out;
    double *y_out; /* its outputs' slots in y */
    const unsigned *in_vr;
    size_t n_in;
    const long long *in_idx; /* the slots of y its inputs come from */
    double *u;
} sf_port;

static long long now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* n steps from t0; ns: n rows of 3 np + 1 (per port: doStep, get, set; then the whole step);
 * returns the number of steps done (< n: a call failed, *failed_port and *failed_call say
 * which: 0 doStep, 1 get, 2 set; *status its status) */
long long sf_time_exchange(sf_port *ports, int np, const double *y, double t0, double h, long long n,
                           long long *ns, int *failed_port, int *failed_call, int *status)
{
    const int width = 3 * np + 1;
    for (long long k = 0; k < n; ++k) {
        long long *row = ns + k * width;
        const long long start = now();
        const double t = t0 + (double)k * h;
        for (int i = 0; i < np; ++i) {
            const long long a = now();
            const int s = ports[i].step(ports[i].c, t, h, 1);
            row[3 * i] = now() - a;
            if (s > 1) {
                *failed_port = i, *failed_call = 0, *status = s;
                return k;
            }
        }
        for (int i = 0; i < np; ++i) {
            sf_port *p = &ports[i];
            if (p->n_out == 0) continue;
            const long long a = now();
            const int s = p->get(p->c, p->out_vr, p->n_out, p->y_out);
            row[3 * i + 1] = now() - a;
            if (s > 1) {
                *failed_port = i, *failed_call = 1, *status = s;
                return k;
            }
        }
        for (int i = 0; i < np; ++i) {
            sf_port *p = &ports[i];
            if (p->n_in == 0) continue;
            const long long a = now();
            for (size_t j = 0; j < p->n_in; ++j) p->u[j] = y[p->in_idx[j]];
            const int s = p->set(p->c, p->in_vr, p->n_in, p->u);
            row[3 * i + 2] = now() - a;
            if (s > 1) {
                *failed_port = i, *failed_call = 2, *status = s;
                return k;
            }
        }
        row[width - 1] = now() - start;
    }
    return n;
}

/* n calls of a kernel on its buffers (inputs as they are); ns[k]: call k; returns the first
 * non-zero return code, else 0 */
int sf_time_kernel(sf_kernel_fn fn, const double **arg, double **res, long long *iw, double *w, long long n,
                   long long *ns)
{
    for (long long k = 0; k < n; ++k) {
        const long long a = now();
        const int rc = fn(arg, res, iw, w, 0);
        ns[k] = now() - a;
        if (rc != 0) return rc;
    }
    return 0;
}
