/* The measurement-noise generator of softfmu: xoshiro256** 1.0 (Blackman & Vigna) seeded by
 * splitmix64, standard normals by Box–Muller (cosine branch only).  See noise.c and
 * docs/numerics.md.  One source for the library (ctypes), the pythonfmu FMUs and the native FMUs. */
#ifndef SOFTFMU_NOISE_H
#define SOFTFMU_NOISE_H

#include <stdint.h>

typedef struct {
    uint64_t s[4];
} sf_rng;

/* state = the first four splitmix64 outputs from `seed` */
void sf_rng_seed(sf_rng *r, uint64_t seed);
/* the next raw 64-bit output of xoshiro256** */
uint64_t sf_rng_next(sf_rng *r);
/* one standard normal: two uniforms u1, u2 in (0, 1], sqrt(-2 ln u1) cos(2 pi u2) */
double sf_rng_normal(sf_rng *r);
/* n standard normals into out[0..n) (n <= 0: nothing) */
void sf_rng_normals(sf_rng *r, double *out, long long n);

#endif
