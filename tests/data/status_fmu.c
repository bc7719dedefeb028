/* A minimal FMI 2.0 co-simulation FMU for the master's status tests (tests/test_master_status.py).
 *
 * One Real output y (value reference 0, y = t).  Every FMI call is appended, one name a line, to
 * the file named by STATUS_FMU_LOG.  The call number STATUS_FMU_AT (1-based) of the function
 * STATUS_FMU_FUNCTION returns the status STATUS_FMU_STATUS (an integer; 4 = fmi2Fatal); so a test
 * sees every call a master makes after the failure.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(void *, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *allocateMemory;
    void *freeMemory;
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

typedef struct {
    double t;
    const fmi2CallbackFunctions *cb;
    char name[64];
    int n_calls[32]; /* per function id: the library stays loaded between runs of a process */
} Instance;

/* log the call; the status the test asked for at this call of this function, else OK */
static fmi2Status call(Instance *inst, int id, const char *function) {
    const char *path = getenv("STATUS_FMU_LOG");
    const char *which = getenv("STATUS_FMU_FUNCTION");
    const char *at = getenv("STATUS_FMU_AT");
    const char *status = getenv("STATUS_FMU_STATUS");
    fmi2Status out = fmi2OK;
    int n = inst == NULL ? 1 : ++inst->n_calls[id];
    if (path != NULL) {
        FILE *f = fopen(path, "a");
        if (f != NULL) {
            fprintf(f, "%s\n", function);
            fclose(f);
        }
    }
    if (which != NULL && at != NULL && status != NULL && strcmp(which, function) == 0 &&
        n == atoi(at)) {
        out = (fmi2Status)atoi(status);
        if (inst != NULL && inst->cb != NULL && inst->cb->logger != NULL)
            inst->cb->logger(inst->cb->componentEnvironment, inst->name, out, "logStatusFatal",
                             "%s fails as told", function);
    }
    return out;
}

/* the functions below only log and report their status: their arguments are unused */
#pragma GCC diagnostic ignored "-Wunused-parameter"

#define SIMPLE(id, name, params) \
    EXPORT fmi2Status name params { return call((Instance *)c, id, #name); }

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    inst->cb = functions;
    strncpy(inst->name, instanceName, sizeof inst->name - 1);
    call(inst, 0, "fmi2Instantiate");
    return inst;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    call((Instance *)c, 1, "fmi2FreeInstance");
    free(c);
}

SIMPLE(2, fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]))
SIMPLE(3, fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                                fmi2Boolean stopDefined, fmi2Real stop))
SIMPLE(4, fmi2EnterInitializationMode, (fmi2Component c))
SIMPLE(5, fmi2ExitInitializationMode, (fmi2Component c))
SIMPLE(6, fmi2Terminate, (fmi2Component c))
SIMPLE(7, fmi2Reset, (fmi2Component c))

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    size_t i;
    for (i = 0; i < n; i++) v[i] = vr[i] == 0 ? ((Instance *)c)->t : 0.0;
    return call((Instance *)c, 8, "fmi2GetReal");
}

SIMPLE(9, fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]))
SIMPLE(10, fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]))
SIMPLE(11, fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]))
SIMPLE(12, fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]))
SIMPLE(13, fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]))
SIMPLE(14, fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]))
SIMPLE(15, fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]))
SIMPLE(16, fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s))
SIMPLE(17, fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s))
SIMPLE(18, fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s))
SIMPLE(19, fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size))
SIMPLE(20, fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size))
SIMPLE(21, fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s))
SIMPLE(22, fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                          const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                          fmi2Real dz[]))
SIMPLE(23, fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                         const fmi2Integer order[], const fmi2Real v[]))
SIMPLE(24, fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                          const fmi2Integer order[], fmi2Real v[]))

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    ((Instance *)c)->t = t + h;
    return call((Instance *)c, 25, "fmi2DoStep");
}

SIMPLE(26, fmi2CancelStep, (fmi2Component c))
SIMPLE(27, fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *v))
SIMPLE(28, fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *v))
SIMPLE(29, fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *v))
SIMPLE(30, fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v))
SIMPLE(31, fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *v))
