/* FMI 2.0 co-simulation wrapper around the wmr_plant core (thin: states, checks, logging). */
#include <stdio.h>
#include <string.h>
#include <math.h>

#include "fmi2Functions.h"
#include "wmr_plant.h"

#define WMR_GUID "{7756b8db-690b-4a88-83a7-207052ab1e67}"

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } State;

typedef struct {
    WmrPlant plant;
    fmi2CallbackFunctions cb;
    char name[128];
    int logging_on;
    State state;
} Instance;

typedef fmi2Status WmrStatus;
typedef fmi2ValueReference WmrValueReference;
#define WMR_OK fmi2OK
#define WMR_ERROR fmi2Error
#define WMR_FMI "fmi2"

static void wmr_log(Instance *c, fmi2Status status, const char *category, const char *text) {
    if (!c->cb.logger) return;
    /* pass the text as an argument: a '%' in it must not be read as a format */
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", text);
}

#include "wrapper_common.h"

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    return set_debug_logging((Instance *)c, loggingOn);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *c;
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, WMR_GUID) != 0) {
        if (functions->logger) {
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "wmr_plant",
                              fmi2Error, "logStatusError", "%s",
                              fmuType != fmi2CoSimulation
                                  ? "fmi2Instantiate: wmr_plant supports Co-Simulation only"
                                  : "fmi2Instantiate: GUID does not match " WMR_GUID);
        }
        return NULL;
    }
    c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!c) return NULL;
    memset(c, 0, sizeof(*c));
    c->cb = *functions;
    snprintf(c->name, sizeof(c->name), "%s", instanceName ? instanceName : "wmr_plant");
    c->logging_on = loggingOn ? 1 : 0;
    wmr_set_start_values(&c->plant);
    c->state = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    inst->cb.freeMemory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!inst) return fmi2Error;
    if (inst->state != ST_INSTANTIATED) return fail(inst, "fmi2SetupExperiment", "only allowed after fmi2Instantiate");
    inst->plant.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    if (inst->state != ST_INSTANTIATED) return fail(inst, "fmi2EnterInitializationMode", "only allowed after fmi2Instantiate/fmi2SetupExperiment");
    inst->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return exit_initialization((Instance *)c); }

fmi2Status fmi2Terminate(fmi2Component c) { return terminate((Instance *)c); }

fmi2Status fmi2Reset(fmi2Component c) { return reset((Instance *)c); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_reals((Instance *)c, "fmi2GetReal", vr, nvr, value, nvr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_reals((Instance *)c, "fmi2SetReal", vr, nvr, value, nvr);
}

/* Get and Set of each type wmr_plant has no variables of: one pair per type (nothing asked: OK) */
#define WMR_NO_VARIABLES_OF(T)                                                                       \
    fmi2Status fmi2Get##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2##T value[]) { \
        (void)vr; (void)value;                                                                       \
        return nvr == 0 ? fmi2OK : unsupported(c, "fmi2Get" #T " (wmr_plant has no " #T " variables)"); \
    }                                                                                                \
    fmi2Status fmi2Set##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,                \
                          const fmi2##T value[]) {                                                   \
        (void)vr; (void)value;                                                                       \
        return nvr == 0 ? fmi2OK : unsupported(c, "fmi2Set" #T " (wmr_plant has no " #T " variables)"); \
    }

WMR_NO_VARIABLES_OF(Integer)
WMR_NO_VARIABLES_OF(Boolean)
WMR_NO_VARIABLES_OF(String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s; (void)b; (void)n; return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk,
                                        const fmi2Real dvk[], fmi2Real dvu[]) {
    (void)vu; (void)nu; (void)vk; (void)nk; (void)dvk; (void)dvu;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives (inputs are held constant over a step)");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return do_step((Instance *)c, currentCommunicationPoint, communicationStepSize, NULL);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep (doStep is synchronous)"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        *value = inst->plant.time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus (only fmi2LastSuccessfulTime)");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetStringStatus");
}
