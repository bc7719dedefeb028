/* The measurement-noise generator of softfmu (noise.h), exactly:
 *
 *   seed:    x = seed; four times: x += 0x9e3779b97f4a7c15, z = x,
 *            z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9, z = (z ^ (z >> 27)) * 0x94d049bb133111eb,
 *            s[i] = z ^ (z >> 31)                                  (splitmix64)
 *   next:    xoshiro256** 1.0: result = rotl(s1 * 5, 7) * 9, then the state update below
 *   uniform: u = ((next >> 11) + 1) * 2^-53, in (0, 1]
 *   normal:  u1 = uniform, u2 = uniform, z = sqrt(-2 * log(u1)) * cos(6.283185307179586 * u2)
 *
 * No spare normal is kept, so the state is exactly s[4].  The Python mirror
 * (softfmu/runtime/noise.py) computes the same expression with math.log/sqrt/cos, i.e. the same
 * libm, and is tested to be bit-identical.
 */
#include "noise.h"

#include <math.h>

static inline uint64_t rotl(uint64_t x, int k)
{
    return (x << k) | (x >> (64 - k));
}

void sf_rng_seed(sf_rng *r, uint64_t seed)
{
    uint64_t x = seed;
    for (int i = 0; i < 4; i++) {
        uint64_t z = (x += UINT64_C(0x9e3779b97f4a7c15));
        z = (z ^ (z >> 30)) * UINT64_C(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)) * UINT64_C(0x94d049bb133111eb);
        r->s[i] = z ^ (z >> 31);
    }
}

uint64_t sf_rng_next(sf_rng *r)
{
    uint64_t *s = r->s;
    const uint64_t result = rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

static inline double uniform(sf_rng *r)
{
    return (double)((sf_rng_next(r) >> 11) + 1) * 0x1.0p-53;
}

double sf_rng_normal(sf_rng *r)
{
    const double u1 = uniform(r);
    const double u2 = uniform(r);
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

void sf_rng_normals(sf_rng *r, double *out, long long n)
{
    for (long long i = 0; i < n; i++)
        out[i] = sf_rng_normal(r);
}
