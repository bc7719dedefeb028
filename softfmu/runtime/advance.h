/* The substep loop's interface (advance.c), shared by its callers in C: the closed loop's
 * exchange steps (loop.c) and, through the same declarations, runtime.driver's ctypes mirrors
 * (keep the field order and types of sf_settings and sf_kernel_ref in step with driver.py). */
#ifndef SOFTFMU_ADVANCE_H
#define SOFTFMU_ADVANCE_H

typedef long long sf_int;
typedef int (*sf_kernel)(const double **arg, double **res, sf_int *iw, double *w, int mem);

typedef struct {
    double rtol, atol, h_max, h_min; /* h_max: INFINITY for no limit */
    sf_int max_substeps;
    sf_int by_position; /* velocity_error == "position" */
    sf_int nx;          /* 2 nq */
    sf_int has_lower;   /* lower[] holds a bound for every entry (-INFINITY: none) */
} sf_settings;

/* a compiled kernel and the argument buffers its Python wrapper holds */
typedef struct {
    sf_kernel fn;
    const double **arg;
    double **res;
    sf_int *iw;
    double *w;
} sf_kernel_ref;

enum { SF_OK = 0, SF_TOO_MANY = 1, SF_H_MIN = 2, SF_DOMAIN = 3, SF_KERNEL = 4 };

int softfmu_advance(sf_kernel step, const double **arg, double **res, sf_int *iw, double *w,
                    const sf_settings *s, const double *lower, double H, double *x, double *io, sf_int *stats);

/* The first substep of an interval of H (Integrator.advance's rule): the proposal h_next left by
 * the previous interval (NAN or 0: none, then H), at most h_max, and after an input jump at most
 * 1.25 times the first substep taken after the previous jump (h_jump; NAN: none). */
double softfmu_first_substep(double H, double h_next, double h_max, int jumped, double h_jump);

#endif
