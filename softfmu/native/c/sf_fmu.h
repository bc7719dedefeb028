/* The native FMUs' internal interface: one generic FMI 2.0 co-simulation layer (fmi2_cs.c)
 * and one role (plant.c, controller.c or reference.c) per FMU, over the variable table and
 * the constants generated for that FMU (sf_model.h / sf_model.c, from its FmuSpec).
 *
 * Everything that decides an instance's future lives in one plain struct (sf_saved): the
 * variable values, the times, the mode and the role's state and derived data.  getFMUstate
 * copies it, setFMUstate copies it back, serialization writes its bytes: exact by
 * construction.  Nothing is global and mutable: many instances, in any threads.
 */
#ifndef SF_FMU_H
#define SF_FMU_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"

/* everything below is internal to the FMU's library: hidden, so that two FMUs loaded into
 * one process (even with RTLD_GLOBAL) never bind to each other's functions or tables */
#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif

#include "sf_model.h"

/* -- the variable table (sf_model.c) ---------------------------------------------------- */
enum { SF_REAL = 0, SF_INTEGER = 1 };
enum { SF_INPUT = 0, SF_OUTPUT = 1, SF_PARAMETER = 2 };

typedef struct {
    const char *name;
    int type;      /* SF_REAL / SF_INTEGER */
    int causality; /* SF_INPUT / SF_OUTPUT / SF_PARAMETER */
    double start;
} sf_var;

extern const sf_var SF_VARS[SF_NV];

/* -- a parameter field of the model (validated as the library's ModelParams does) -------- */
enum { SF_PER_SEGMENT = 0, SF_PER_COORDINATE = 1, SF_PER_AXIS = 2 };
enum { SF_RULE_POSITIVE = 0, SF_RULE_NONNEGATIVE = 1, SF_RULE_FINITE = 2 };

typedef struct {
    const char *name;
    int vr;   /* first value reference */
    int size; /* entries */
    int per;  /* SF_PER_* */
    int rule; /* SF_RULE_* */
    const char *unit;
} sf_field;

#if SF_N_FIELDS > 0
extern const sf_field SF_FIELDS[SF_N_FIELDS];
extern const char *const SF_COORDINATE_NAMES[SF_DOF_PER_SEGMENT];
#endif

/* a CasADi-generated kernel: the function and its work sizes */
typedef int (*sf_kernel_fn)(const double **arg, double **res, long long *iw, double *w, int mem);
typedef int (*sf_kernel_work_fn)(long long *sz_arg, long long *sz_res, long long *sz_iw, long long *sz_w);

/* the buffers of one kernel (own per instance) */
typedef struct {
    sf_kernel_fn fn;
    const double **arg;
    double **res;
    long long *iw;
    double *w;
} sf_call;

/* -- the role's state and derived data (POD: part of the FMU state) ---------------------- */
#if defined(SF_ROLE_PLANT)
#if defined(SF_HAVE_NOISE)
#include "noise.h"
#else
/* the build has no noise generator (softfmu/runtime/noise.c): a plant with noise is refused */
typedef struct {
    uint64_t s[4];
} sf_rng;
#endif
#define SF_NX (2 * SF_NQ)
#define SF_NUT (SF_NU + SF_NEXT)
#include "advance.h" /* sf_settings, softfmu_advance: the substep loop (softfmu/runtime/advance.c) */
typedef struct {
    double p[SF_NP];       /* the model's parameter vector (kernel order) */
    sf_settings settings;  /* the integrator's */
    double h_init;         /* NAN: None */
    double lower[SF_NX];   /* domain: x_i > lower_i */
    double noise_scale[SF_NX];
    double f_dist[SF_NEXT];
    double dist_start;
    double x[SF_NX];       /* the true state at t */
    double y[SF_NX];       /* measured (q, qd) at t */
    double h_next, h_jump; /* NAN: None */
    double u_prev[SF_NUT];
    int has_u_prev;
    long long accepted, rejected;
    sf_rng rng;
} sf_role_state;
#elif defined(SF_ROLE_CONTROLLER)
typedef struct {
    double p[SF_NP];
    double pi_hat[SF_NPI > 0 ? SF_NPI : 1];
    double pi_hat0[SF_NPI > 0 ? SF_NPI : 1];
    double K_pi[SF_NPI > 0 ? SF_NPI : 1];
    double Y_sigma[SF_NPI > 0 ? SF_NPI : 1];
    double gdir[SF_N_AXES];
    double eps, mu_max;
    double K[SF_NU * 2 * SF_NQ]; /* LQR gain, row-major */
    double u_star[SF_NU];
    double q_star[SF_NQ];
    double h_design;
    int warned;
} sf_role_state;
#else
typedef struct {
    int kind[SF_NQ];
} sf_role_state;
#endif

/* -- the instance ---------------------------------------------------------------------- */
enum { SF_MODE_INSTANTIATED = 1, SF_MODE_INIT, SF_MODE_STEP, SF_MODE_FAILED, SF_MODE_TERMINATED, SF_MODE_ERROR };

typedef struct {
    int mode;
    double t0, t;
    double v[SF_NV];
    sf_role_state r;
} sf_saved;

typedef struct sf_work sf_work; /* the role's buffers (not state), defined by the role */

typedef struct {
    uint64_t magic;
    fmi2CallbackFunctions cb;
    char name[128];
    int logging_on;
    sf_saved s;
    sf_work *work;
    char msg[2048]; /* the role's message to log */
} sf_instance;

/* -- the role's hooks (one role file per FMU) ----------------------------------------- */
/* buffers at instantiation (NULL: out of memory) and their release */
sf_work *sf_role_alloc(void);
void sf_role_free(sf_work *w);
/* exitInitializationMode: validate the parameters, derive, set the initial state and
 * outputs; 0 = ok, else the reason in inst->msg */
int sf_role_init(sf_instance *inst);
/* doStep over [t, t + h] (h > 0 and finite, checked); 0 = ok, 1 = discard, -1 = error
 * (reason in inst->msg); the outputs at t + h written into inst->s.v */
int sf_role_step(sf_instance *inst, double t, double h);
/* after setFMUstate: point the buffers at the restored state where they must */
void sf_role_restored(sf_instance *inst);

/* -- helpers for the roles (fmi2_cs.c) --------------------------------------------------- */
void sf_log(sf_instance *inst, fmi2Status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* the message buffer inst->msg, written printf-style; returns 1 */
int sf_fail(sf_instance *inst, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* Python's repr(float) of v into buf (shortest round-trip digits) */
const char *sf_repr(double v, char *buf, size_t size);
/* Python's f"{v:g}" */
const char *sf_g(double v, char *buf, size_t size);
/* allocate a kernel's buffers (0 ok); release them */
int sf_call_alloc(sf_call *c, sf_kernel_fn fn, sf_kernel_work_fn work);
void sf_call_free(sf_call *c);
/* validate the model's parameter fields and gather the parameter vector p (SF_NP);
 * 0 = ok, else the library's message in inst->msg */
int sf_model_params(sf_instance *inst, double *p);

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
