/* The reference role: softfmu.control.reference.Reference in C, one channel per coordinate
 * (constant, sine, quintic smooth step), sampled at the communication points (outputs at
 * t + h after doStep(t, h)), and the constant f_ext output.  Same expressions, in the same
 * order, as the library's vectorized sample().
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "sf_fmu.h"

enum { KIND_CONSTANT = 0, KIND_SINE = 1, KIND_SMOOTH_STEP = 2 };

struct sf_work {
    int unused;
};

sf_work *sf_role_alloc(void) { return calloc(1, sizeof(sf_work)); }
void sf_role_free(sf_work *w) { free(w); }
void sf_role_restored(sf_instance *inst) { (void)inst; }

static void sample(sf_instance *inst, double t)
{
    const double *v = inst->s.v;
    double *out = inst->s.v;
    for (int j = 0; j < SF_NQ; ++j) {
        const double a = v[SF_VR_amplitude + j], w = v[SF_VR_omega + j], phi = v[SF_VR_phase + j];
        const double c = v[SF_VR_offset + j], t0 = v[SF_VR_start + j], T = v[SF_VR_duration + j];
        const int kind = inst->s.r.kind[j];
        double q, qd, qdd;
        if (kind == KIND_SMOOTH_STEP) {
            double s = (t - t0) / T;
            s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
            q = c + a * (s * s * s) * (10 - 15 * s + 6 * s * s);
            qd = a * 30 * s * s * ((1 - s) * (1 - s)) / T;
            qdd = a * 60 * s * (1 - s) * (1 - 2 * s) / (T * T);
        } else {
            const double a_sine = kind == KIND_SINE ? a : 0.0;
            const double aw = a_sine * w, aww = -aw * w;
            const double arg = w * t + phi, sn = sin(arg);
            q = c + a_sine * sn;
            qd = aw * cos(arg);
            qdd = aww * sn;
        }
        out[SF_VR_q_d + j] = q;
        out[SF_VR_qd_d + j] = qd;
        out[SF_VR_qdd_d + j] = qdd;
    }
}

int sf_role_init(sf_instance *inst)
{
    static const char *const names[] = {"amplitude", "omega", "phase", "offset", "start", "duration"};
    const int vrs[] = {SF_VR_amplitude, SF_VR_omega, SF_VR_phase, SF_VR_offset, SF_VR_start, SF_VR_duration};
    char b[40];
    for (int j = 0; j < SF_NQ; ++j) {
        const double k = inst->s.v[SF_VR_kind + j];
        if (!(k == 0 || k == 1 || k == 2))
            return sf_fail(inst, "kind[%d] must be one of 0 (constant), 1 (sine), 2 (smooth_step), got %s", j + 1,
                           sf_g(k, b, sizeof b));
        inst->s.r.kind[j] = (int)k;
        for (int i = 0; i < 6; ++i) {
            const double x = inst->s.v[vrs[i] + j];
            if (!isfinite(x))
                return sf_fail(inst, "channel %d: reference: %s must be finite, got %s", j + 1, names[i],
                               sf_repr(x, b, sizeof b));
        }
        const double T = inst->s.v[SF_VR_duration + j];
        if (k == KIND_SMOOTH_STEP && !(T > 0))
            return sf_fail(inst, "channel %d: reference: duration must be > 0 s, got %s", j + 1, sf_repr(T, b, sizeof b));
    }
    for (int i = 0; i < SF_NEXT; ++i) inst->s.v[SF_VR_f_ext + i] = inst->s.v[SF_VR_f_ext_const + i];
    sample(inst, inst->s.t0);
    return 0;
}

int sf_role_step(sf_instance *inst, double t, double h)
{
    sample(inst, t + h);
    return 0;
}
