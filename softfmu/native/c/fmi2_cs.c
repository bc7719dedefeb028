/* The FMI 2.0 co-simulation functions of a native softfmu FMU: life cycle, values, FMU state,
 * logging.  Role-independent: the role (plant.c, controller.c, reference.c) supplies
 * sf_role_*; the FMU's variables and constants come from the generated sf_model.h/.c.
 *
 * Modes: instantiated -> (enterInitializationMode) init -> (exitInitializationMode) step
 * -> (terminate) terminated; a failed initialization -> error, a discarded step -> failed;
 * fmi2Reset (back to instantiated, start values) and setFMUstate leave error and failed.
 * A call in the wrong mode, an unknown value reference, a step h <= 0 return fmi2Error with
 * the reason logged and change nothing.  Errors and warnings are always logged; info only
 * with logging on.
 *
 * fmi2Component is a small handle that is never freed: fmi2FreeInstance releases the
 * instance and marks the handle dead, so a second free or any later call returns fmi2Error
 * (without logging: the host's callbacks may be gone) instead of touching freed memory.  The
 * handle (a few bytes) stays allocated until the process ends.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sf_fmu.h"

#define SF_MAGIC_LIVE 0x736f6674666d7531ULL /* "softfmu1" */
#define SF_MAGIC_DEAD 0x646561642d666d75ULL
#define SF_STATE_MAGIC 0x736673746174652eULL
#define SF_SERIAL_TAG "softfmu-native-state-1"

typedef struct {
    uint64_t magic;
    sf_instance *inst;
} sf_handle;

typedef struct {
    uint64_t magic;
    char guid[64];
    size_t size;
    sf_saved s;
} sf_state;

/* -- logging and messages -------------------------------------------------------------- */
static const char *category(fmi2Status status)
{
    switch (status) {
    case fmi2OK: return "logAll";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    default: return "logStatusFatal";
    }
}

void sf_log(sf_instance *inst, fmi2Status status, const char *fmt, ...)
{
    if (inst == NULL || inst->cb.logger == NULL) return;
    if (status == fmi2OK && !inst->logging_on) return;
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the logger's message is a format: '%' escaped (hosts that format and hosts that do
     * not both show the text) */
    char esc[2 * sizeof buf];
    size_t j = 0;
    for (size_t i = 0; buf[i] != '\0' && j + 2 < sizeof esc; ++i) {
        if (buf[i] == '%') esc[j++] = '%';
        esc[j++] = buf[i];
    }
    esc[j] = '\0';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, category(status), esc);
}

int sf_fail(sf_instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(inst->msg, sizeof inst->msg, fmt, ap);
    va_end(ap);
    return 1;
}

const char *sf_repr(double v, char *buf, size_t size)
{
    if (isnan(v)) return snprintf(buf, size, "nan"), buf;
    if (isinf(v)) return snprintf(buf, size, v > 0 ? "inf" : "-inf"), buf;
    for (int prec = 1; prec <= 17; ++prec) {
        snprintf(buf, size, "%.*g", prec, v);
        if (strtod(buf, NULL) == v) break;
    }
    /* Python writes digits up to 1e16 without an exponent, and always a '.0' or exponent */
    char *e = strchr(buf, 'e');
    double a = fabs(v);
    if (e != NULL && a >= 1e-4 && a < 1e16) {
        char tmp[64];
        int digits = 0;
        for (const char *c = buf; c < e; ++c) digits += (*c >= '0' && *c <= '9');
        int exp10 = atoi(e + 1);
        int decimals = digits - 1 - exp10;
        snprintf(tmp, sizeof tmp, "%.*f", decimals > 0 ? decimals : 0, v);
        snprintf(buf, size, "%s", tmp);
    } else if (e != NULL) {
        /* Python: 1e-05, 1.5e+16: two exponent digits at least, as C */
        return buf;
    }
    if (strpbrk(buf, ".e") == NULL) strncat(buf, ".0", size - strlen(buf) - 1);
    return buf;
}

const char *sf_g(double v, char *buf, size_t size)
{
    if (isnan(v)) /* as Python's format: "nan" whatever the sign bit (C prints "-nan") */
        snprintf(buf, size, "nan");
    else
        snprintf(buf, size, "%g", v);
    return buf;
}

/* -- kernels ---------------------------------------------------------------------------- */
int sf_call_alloc(sf_call *c, sf_kernel_fn fn, sf_kernel_work_fn work)
{
    long long n_arg = 0, n_res = 0, n_iw = 0, n_w = 0;
    memset(c, 0, sizeof *c);
    c->fn = fn;
    if (work(&n_arg, &n_res, &n_iw, &n_w) != 0) return -1;
    c->arg = calloc((size_t)(n_arg > 0 ? n_arg : 1), sizeof(double *));
    c->res = calloc((size_t)(n_res > 0 ? n_res : 1), sizeof(double *));
    c->iw = calloc((size_t)(n_iw > 0 ? n_iw : 1), sizeof(long long));
    c->w = calloc((size_t)(n_w > 0 ? n_w : 1), sizeof(double));
    if (!c->arg || !c->res || !c->iw || !c->w) {
        sf_call_free(c);
        return -1;
    }
    return 0;
}

void sf_call_free(sf_call *c)
{
    if (c == NULL) return;
    free((void *)c->arg);
    free(c->res);
    free(c->iw);
    free(c->w);
    memset(c, 0, sizeof *c);
}

/* -- the model's parameter fields (the library's ModelParams validation) ------------------ */
#if SF_N_FIELDS > 0
static void element_label(const sf_field *f, int idx, char *buf, size_t size)
{
    switch (f->per) {
    case SF_PER_SEGMENT: snprintf(buf, size, "Segment %d", idx + 1); break;
    case SF_PER_COORDINATE:
        snprintf(buf, size, "Coordinate %d (segment %d, %s)", idx + 1, idx / SF_DOF_PER_SEGMENT + 1,
                 SF_COORDINATE_NAMES[idx % SF_DOF_PER_SEGMENT]);
        break;
    default: snprintf(buf, size, "Component %d", idx + 1); break;
    }
}
#endif

int sf_model_params(sf_instance *inst, double *p)
{
    int at = 0;
#if SF_N_FIELDS > 0
    static const char *const rule_text[] = {"> 0", ">= 0", "finite"};
    for (int i = 0; i < SF_N_FIELDS; ++i) {
        const sf_field *f = &SF_FIELDS[i];
        for (int k = 0; k < f->size; ++k) {
            const double v = inst->s.v[f->vr + k];
            const int ok = isfinite(v) && (f->rule == SF_RULE_FINITE || (f->rule == SF_RULE_POSITIVE && v > 0) ||
                                           (f->rule == SF_RULE_NONNEGATIVE && v >= 0));
            if (!ok) {
                char label[96], num[40];
                element_label(f, k, label, sizeof label);
                const int unit = f->rule != SF_RULE_FINITE && f->unit[0] != '\0';
                /* as the library: "a finite number > 0 kg, got nan", not "> 0 kg, got inf" */
                const char *finite = (!isfinite(v) && f->rule != SF_RULE_FINITE) ? "a finite number " : "";
                return sf_fail(inst, "%s: %s must be %s%s%s%s, got %s.", label, f->name, finite, rule_text[f->rule],
                               unit ? " " : "", unit ? f->unit : "", sf_g(v, num, sizeof num));
            }
            p[at++] = v;
        }
    }
#endif
    (void)inst;
    (void)p;
    return at == SF_NP ? 0 : sf_fail(inst, "internal: %d parameters gathered, %d expected", at, SF_NP);
}

/* -- handles and modes ------------------------------------------------------------------ */
static sf_instance *live(fmi2Component c)
{
    sf_handle *h = (sf_handle *)c;
    if (h == NULL || h->magic != SF_MAGIC_LIVE || h->inst == NULL) return NULL;
    return h->inst->magic == SF_MAGIC_LIVE ? h->inst : NULL;
}

static const char *mode_name(int mode)
{
    switch (mode) {
    case SF_MODE_INSTANTIATED: return "instantiated";
    case SF_MODE_INIT: return "initialization mode";
    case SF_MODE_STEP: return "step mode";
    case SF_MODE_FAILED: return "failed (a step was discarded: reset or setFMUstate)";
    case SF_MODE_TERMINATED: return "terminated";
    default: return "error (initialization failed: reset or setFMUstate)";
    }
}

/* the instance of c if its mode is one of the bits of allowed, else NULL (refusal logged) */
#define M(x) (1 << (x))
static sf_instance *in_mode(fmi2Component c, int allowed, const char *fn)
{
    sf_instance *inst = live(c);
    if (inst == NULL) return NULL;
    if (!(allowed & M(inst->s.mode))) {
        sf_log(inst, fmi2Error, "%s: not allowed in mode %s", fn, mode_name(inst->s.mode));
        return NULL;
    }
    return inst;
}
#define ANY (M(SF_MODE_INSTANTIATED) | M(SF_MODE_INIT) | M(SF_MODE_STEP) | M(SF_MODE_FAILED) | M(SF_MODE_TERMINATED) | M(SF_MODE_ERROR))

static void start_values(sf_instance *inst)
{
    memset(&inst->s, 0, sizeof inst->s);
    for (int i = 0; i < SF_NV; ++i) inst->s.v[i] = SF_VARS[i].start;
    inst->s.mode = SF_MODE_INSTANTIATED;
}

/* -- common functions ------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    sf_instance *inst = in_mode(c, ANY, "fmi2SetDebugLogging");
    if (inst == NULL) return fmi2Error;
    (void)nCategories;
    (void)categories;
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation;
    (void)visible;
    sf_instance tmp; /* for logging before allocation */
    memset(&tmp, 0, sizeof tmp);
    if (functions != NULL) tmp.cb = *functions;
    snprintf(tmp.name, sizeof tmp.name, "%s", instanceName ? instanceName : "");
    tmp.logging_on = loggingOn ? 1 : 0;
    if (instanceName == NULL || instanceName[0] == '\0') {
        sf_log(&tmp, fmi2Error, "fmi2Instantiate: the instance name is empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        sf_log(&tmp, fmi2Error, "fmi2Instantiate: %s is a co-simulation FMU (no model exchange)", SF_IDENTIFIER);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, SF_GUID) != 0) {
        sf_log(&tmp, fmi2Error, "fmi2Instantiate: GUID %s does not match %s's %s", fmuGUID ? fmuGUID : "(null)",
               SF_IDENTIFIER, SF_GUID);
        return NULL;
    }
    sf_handle *h = calloc(1, sizeof *h);
    sf_instance *inst = calloc(1, sizeof *inst);
    sf_work *w = sf_role_alloc();
    if (h == NULL || inst == NULL || w == NULL) {
        free(h);
        free(inst);
        sf_role_free(w);
        sf_log(&tmp, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    *inst = tmp;
    inst->magic = SF_MAGIC_LIVE;
    inst->work = w;
    start_values(inst);
    h->magic = SF_MAGIC_LIVE;
    h->inst = inst;
    sf_log(inst, fmi2OK, "%s: instantiated (native FMU)", SF_IDENTIFIER);
    return h;
}

void fmi2FreeInstance(fmi2Component c)
{
    sf_handle *h = (sf_handle *)c;
    if (h == NULL || h->magic != SF_MAGIC_LIVE) return; /* NULL, freed before, or foreign */
    sf_instance *inst = h->inst;
    h->magic = SF_MAGIC_DEAD;
    h->inst = NULL;
    if (inst != NULL) {
        sf_role_free(inst->work);
        inst->magic = SF_MAGIC_DEAD;
        free(inst);
    }
    /* h itself stays allocated (dead): later calls with it are refused safely */
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    sf_instance *inst = in_mode(c, M(SF_MODE_INSTANTIATED), "fmi2SetupExperiment");
    if (inst == NULL) return fmi2Error;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!isfinite(startTime)) {
        sf_log(inst, fmi2Error, "fmi2SetupExperiment: start time must be finite, got %g", startTime);
        return fmi2Error;
    }
    inst->s.t0 = inst->s.t = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    sf_instance *inst = in_mode(c, M(SF_MODE_INSTANTIATED), "fmi2EnterInitializationMode");
    if (inst == NULL) return fmi2Error;
    inst->s.mode = SF_MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    sf_instance *inst = in_mode(c, M(SF_MODE_INIT), "fmi2ExitInitializationMode");
    if (inst == NULL) return fmi2Error;
    inst->msg[0] = '\0';
    if (sf_role_init(inst) != 0) {
        inst->s.mode = SF_MODE_ERROR;
        for (int i = 0; i < SF_NV; ++i)
            if (SF_VARS[i].causality == SF_OUTPUT && SF_VARS[i].type == SF_REAL) inst->s.v[i] = NAN;
        sf_log(inst, fmi2Error, "%s: initialization failed: %s", SF_IDENTIFIER, inst->msg);
        return fmi2Error;
    }
    inst->s.mode = SF_MODE_STEP;
    if (inst->msg[0] != '\0') sf_log(inst, fmi2OK, "%s", inst->msg);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    sf_instance *inst = in_mode(c, M(SF_MODE_STEP) | M(SF_MODE_FAILED), "fmi2Terminate");
    if (inst == NULL) return fmi2Error;
    inst->s.mode = SF_MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    sf_instance *inst = in_mode(c, ANY, "fmi2Reset");
    if (inst == NULL) return fmi2Error;
    start_values(inst);
    return fmi2OK;
}

/* -- values ----------------------------------------------------------------------------- */
static int check_vrs(sf_instance *inst, const fmi2ValueReference vr[], size_t nvr, int type, const char *fn)
{
    if (nvr > 0 && vr == NULL) {
        sf_log(inst, fmi2Error, "%s: vr is NULL", fn);
        return 0;
    }
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] >= (fmi2ValueReference)SF_NV || SF_VARS[vr[i]].type != type) {
            sf_log(inst, fmi2Error, "%s: value reference %u is not a%s variable of %s", fn, (unsigned)vr[i],
                   type == SF_REAL ? " Real" : "n Integer", SF_IDENTIFIER);
            return 0;
        }
    }
    return 1;
}

static fmi2Status get(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, int type, fmi2Real *r,
                      fmi2Integer *n, const char *fn)
{
    sf_instance *inst = in_mode(c, ANY, fn);
    if (inst == NULL) return fmi2Error;
    if (!check_vrs(inst, vr, nvr, type, fn)) return fmi2Error;
    if (nvr > 0 && (type == SF_REAL ? (void *)r : (void *)n) == NULL) {
        sf_log(inst, fmi2Error, "%s: value is NULL", fn);
        return fmi2Error;
    }
    const double *v = inst->s.v;
    if (type == SF_REAL)
        for (size_t i = 0; i < nvr; ++i) r[i] = v[vr[i]];
    else
        for (size_t i = 0; i < nvr; ++i) n[i] = (fmi2Integer)v[vr[i]];
    return fmi2OK;
}

static fmi2Status set(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, int type, const fmi2Real *r,
                      const fmi2Integer *n, const char *fn)
{
    sf_instance *inst = in_mode(c, M(SF_MODE_INSTANTIATED) | M(SF_MODE_INIT) | M(SF_MODE_STEP), fn);
    if (inst == NULL) return fmi2Error;
    if (!check_vrs(inst, vr, nvr, type, fn)) return fmi2Error;
    if (nvr > 0 && (type == SF_REAL ? (const void *)r : (const void *)n) == NULL) {
        sf_log(inst, fmi2Error, "%s: value is NULL", fn);
        return fmi2Error;
    }
    const int running = inst->s.mode == SF_MODE_STEP;
    for (size_t i = 0; i < nvr; ++i) {
        const sf_var *var = &SF_VARS[vr[i]];
        const double x = type == SF_REAL ? r[i] : (double)n[i];
        if ((running && var->causality == SF_OUTPUT) ||
            (running && var->causality == SF_PARAMETER && x != inst->s.v[vr[i]])) {
            sf_log(inst, fmi2Error, "%s: %s (%s) cannot be set in mode %s", fn, var->name,
                   var->causality == SF_OUTPUT ? "an output" : "a fixed parameter", mode_name(inst->s.mode));
            return fmi2Error;
        }
    }
    double *v = inst->s.v;
    if (type == SF_REAL)
        for (size_t i = 0; i < nvr; ++i) v[vr[i]] = r[i];
    else
        for (size_t i = 0; i < nvr; ++i) v[vr[i]] = (double)n[i];
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return get(c, vr, nvr, SF_REAL, value, NULL, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get(c, vr, nvr, SF_INTEGER, NULL, value, "fmi2GetInteger");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return set(c, vr, nvr, SF_REAL, value, NULL, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set(c, vr, nvr, SF_INTEGER, NULL, value, "fmi2SetInteger");
}

static fmi2Status no_such(fmi2Component c, size_t nvr, const char *fn)
{
    sf_instance *inst = live(c);
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    sf_log(inst, fmi2Error, "%s: %s has no variables of this type", fn, SF_IDENTIFIER);
    return fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return no_such(c, nvr, "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)vr;
    (void)value;
    return no_such(c, nvr, "fmi2GetString");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return no_such(c, nvr, "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)vr;
    (void)value;
    return no_such(c, nvr, "fmi2SetString");
}

/* -- FMU state -------------------------------------------------------------------------- */
static sf_state *our_state(sf_instance *inst, fmi2FMUstate FMUstate, const char *fn)
{
    sf_state *st = (sf_state *)FMUstate;
    if (st == NULL || st->magic != SF_STATE_MAGIC || st->size != sizeof(sf_saved) ||
        strcmp(st->guid, SF_GUID) != 0) {
        sf_log(inst, fmi2Error, "%s: not a state of %s (GUID %s)", fn, SF_IDENTIFIER, SF_GUID);
        return NULL;
    }
    return st;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    sf_instance *inst = in_mode(c, ANY, "fmi2GetFMUstate");
    if (inst == NULL) return fmi2Error;
    if (FMUstate == NULL) {
        sf_log(inst, fmi2Error, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    sf_state *st = (sf_state *)*FMUstate;
    if (st != NULL) { /* overwrite a state given back */
        if (our_state(inst, st, "fmi2GetFMUstate") == NULL) return fmi2Error;
    } else {
        st = calloc(1, sizeof *st);
        if (st == NULL) {
            sf_log(inst, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
        st->magic = SF_STATE_MAGIC;
        snprintf(st->guid, sizeof st->guid, "%s", SF_GUID);
        st->size = sizeof(sf_saved);
    }
    memcpy(&st->s, &inst->s, sizeof st->s);
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    sf_instance *inst = in_mode(c, ANY, "fmi2SetFMUstate");
    if (inst == NULL) return fmi2Error;
    sf_state *st = our_state(inst, FMUstate, "fmi2SetFMUstate");
    if (st == NULL) return fmi2Error;
    memcpy(&inst->s, &st->s, sizeof inst->s);
    sf_role_restored(inst);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    sf_instance *inst = in_mode(c, ANY, "fmi2FreeFMUstate");
    if (inst == NULL) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    sf_state *st = our_state(inst, *FMUstate, "fmi2FreeFMUstate");
    if (st == NULL) return fmi2Error;
    st->magic = 0;
    free(st);
    *FMUstate = NULL;
    return fmi2OK;
}

#define SERIAL_HEAD (sizeof SF_SERIAL_TAG + 64 + sizeof(uint64_t))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    sf_instance *inst = in_mode(c, ANY, "fmi2SerializedFMUstateSize");
    if (inst == NULL) return fmi2Error;
    if (our_state(inst, FMUstate, "fmi2SerializedFMUstateSize") == NULL) return fmi2Error;
    if (size == NULL) return fmi2Error;
    *size = SERIAL_HEAD + sizeof(sf_saved);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    sf_instance *inst = in_mode(c, ANY, "fmi2SerializeFMUstate");
    if (inst == NULL) return fmi2Error;
    sf_state *st = our_state(inst, FMUstate, "fmi2SerializeFMUstate");
    if (st == NULL) return fmi2Error;
    if (serializedState == NULL || size != SERIAL_HEAD + sizeof(sf_saved)) {
        sf_log(inst, fmi2Error, "fmi2SerializeFMUstate: the buffer must have %zu bytes, got %zu",
               SERIAL_HEAD + sizeof(sf_saved), size);
        return fmi2Error;
    }
    char *out = serializedState;
    memset(out, 0, SERIAL_HEAD);
    memcpy(out, SF_SERIAL_TAG, sizeof SF_SERIAL_TAG);
    snprintf(out + sizeof SF_SERIAL_TAG, 64, "%s", SF_GUID);
    const uint64_t n = sizeof(sf_saved);
    memcpy(out + sizeof SF_SERIAL_TAG + 64, &n, sizeof n);
    memcpy(out + SERIAL_HEAD, &st->s, sizeof st->s);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    sf_instance *inst = in_mode(c, ANY, "fmi2DeSerializeFMUstate");
    if (inst == NULL) return fmi2Error;
    if (FMUstate == NULL) return fmi2Error;
    const char *in = serializedState;
    uint64_t n = 0;
    char guid[64];
    if (in != NULL && size >= SERIAL_HEAD) {
        memcpy(&n, in + sizeof SF_SERIAL_TAG + 64, sizeof n);
        memcpy(guid, in + sizeof SF_SERIAL_TAG, sizeof guid);
        guid[63] = '\0';
    }
    if (in == NULL || size != SERIAL_HEAD + sizeof(sf_saved) || memcmp(in, SF_SERIAL_TAG, sizeof SF_SERIAL_TAG) != 0 ||
        strcmp(guid, SF_GUID) != 0 || n != sizeof(sf_saved)) {
        sf_log(inst, fmi2Error, "fmi2DeSerializeFMUstate: not a serialized state of %s (%zu bytes, expected %zu)",
               SF_IDENTIFIER, size, SERIAL_HEAD + sizeof(sf_saved));
        return fmi2Error;
    }
    sf_state *st = calloc(1, sizeof *st);
    if (st == NULL) return fmi2Error;
    st->magic = SF_STATE_MAGIC;
    snprintf(st->guid, sizeof st->guid, "%s", SF_GUID);
    st->size = sizeof(sf_saved);
    memcpy(&st->s, in + SERIAL_HEAD, sizeof st->s);
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    sf_instance *inst = live(c);
    sf_log(inst, fmi2Error, "fmi2GetDirectionalDerivative: not provided by %s", SF_IDENTIFIER);
    return fmi2Error;
}

/* -- co-simulation ---------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)order;
    (void)value;
    return no_such(c, nvr, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)order;
    (void)value;
    return no_such(c, nvr, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    sf_instance *inst = in_mode(c, M(SF_MODE_STEP), "fmi2DoStep");
    if (inst == NULL) return fmi2Error;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (!(isfinite(h) && h > 0)) {
        sf_log(inst, fmi2Error, "fmi2DoStep: communication step must be > 0 s, got %g", h);
        return fmi2Error;
    }
    if (!isfinite(t)) {
        sf_log(inst, fmi2Error, "fmi2DoStep: communication point must be finite, got %g", t);
        return fmi2Error;
    }
    inst->msg[0] = '\0';
    const int rc = sf_role_step(inst, t, h);
    if (rc != 0) {
        sf_log(inst, rc > 0 ? fmi2Discard : fmi2Error, "%s: step at t = %.9g s failed: %s", SF_IDENTIFIER, t,
               inst->msg);
        if (rc > 0) inst->s.mode = SF_MODE_FAILED;
        return rc > 0 ? fmi2Discard : fmi2Error;
    }
    if (inst->msg[0] != '\0') sf_log(inst, fmi2Warning, "%s", inst->msg);
    inst->s.t = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    sf_instance *inst = live(c);
    sf_log(inst, fmi2Error, "fmi2CancelStep: doStep is synchronous (canRunAsynchronuously = false)");
    return fmi2Error;
}

static sf_instance *status_of(fmi2Component c, const void *value, const char *fn)
{
    sf_instance *inst = in_mode(c, ANY, fn);
    if (inst != NULL && value == NULL) {
        sf_log(inst, fmi2Error, "%s: value is NULL", fn);
        return NULL;
    }
    return inst;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    sf_instance *inst = status_of(c, value, "fmi2GetStatus");
    if (inst == NULL) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = inst->s.mode == SF_MODE_FAILED ? fmi2Discard : fmi2OK;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    sf_instance *inst = status_of(c, value, "fmi2GetRealStatus");
    if (inst == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->s.t;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    return status_of(c, value, "fmi2GetIntegerStatus") == NULL ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    sf_instance *inst = status_of(c, value, "fmi2GetBooleanStatus");
    if (inst == NULL) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    sf_instance *inst = status_of(c, value, "fmi2GetStringStatus");
    if (inst == NULL) return fmi2Error;
    if (s == fmi2PendingStatus) {
        *value = "";
        return fmi2OK;
    }
    return fmi2Discard;
}
