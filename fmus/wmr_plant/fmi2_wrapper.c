/* FMI 2.0 wrapper around the wmr_plant core (thin: states, checks, logging): co-simulation
 * (doStep runs the core's RK4) and Model Exchange (the importer integrates the derivatives). */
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
    int me; /* instantiated for Model Exchange */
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
    if ((fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) || !fmuGUID
            || strcmp(fmuGUID, WMR_GUID) != 0) {
        if (functions->logger) {
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "wmr_plant",
                              fmi2Error, "logStatusError", "%s",
                              fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange
                                  ? "fmi2Instantiate: unknown fmuType"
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
    c->me = fmuType == fmi2ModelExchange;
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

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst && inst->me && inst->plant.val[VR_MOTOR_TIME_CONSTANT_S] != 0.0) {
        inst->state = ST_ERROR;
        return fail(inst, "fmi2ExitInitializationMode",
                    "motor_time_constant_s > 0 (motor lag) is co-simulation only: its torque states are not "
                    "Model Exchange states");
    }
    return exit_initialization(inst);
}

fmi2Status fmi2Terminate(fmi2Component c) { return terminate((Instance *)c); }

fmi2Status fmi2Reset(fmi2Component c) { return reset((Instance *)c); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (inst && inst->me && inst->state == ST_STEP) { /* the der(...) variables follow the state */
        double d[WMR_N_STATES];
        char why[256];
        (void)wmr_derivatives(&inst->plant, d, why, sizeof(why));
    }
    return get_reals(inst, "fmi2GetReal", vr, nvr, value, nvr);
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

/* ---- Model Exchange: no events, no event indicators; the importer integrates ---------- */

static Instance *me_instance(fmi2Component c, const char *fn) {
    Instance *inst = (Instance *)c;
    if (!inst) return NULL;
    if (!inst->me) {
        fail(inst, fn, "instantiated for Co-Simulation");
        return NULL;
    }
    return inst;
}

static fmi2Status me_derivatives(Instance *inst, const char *fn, fmi2Real dx[]) {
    char why[256];
    double d[WMR_N_STATES];
    size_t i;
    if (wmr_derivatives(&inst->plant, d, why, sizeof(why))) return fail(inst, fn, why);
    if (dx) for (i = 0; i < WMR_N_STATES; i++) dx[i] = d[i];
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    return me_instance(c, "fmi2EnterEventMode") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (!me_instance(c, "fmi2NewDiscreteStates") || !info) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return me_instance(c, "fmi2EnterContinuousTimeMode") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    Instance *inst = me_instance(c, "fmi2CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst || !enterEventMode || !terminateSimulation) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    Instance *inst = me_instance(c, "fmi2SetTime");
    if (!inst) return fmi2Error;
    inst->plant.time = time;
    inst->plant.val[VR_TIME] = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    static const char fn[] = "fmi2SetContinuousStates";
    Instance *inst = me_instance(c, fn);
    WmrPlant *p;
    if (!inst) return fmi2Error;
    if (nx != WMR_N_STATES || !x) return fail(inst, fn, "expects the 5 states x, y, theta, v, omega");
    if (!isfinite(x[0]) || !isfinite(x[1]) || !isfinite(x[2]) || !isfinite(x[3]) || !isfinite(x[4]))
        return fail(inst, fn, "state became non-finite");
    p = &inst->plant;
    p->x = x[0]; p->y = x[1]; p->th = x[2]; p->v = x[3]; p->w = x[4];
    wmr_update_outputs(p);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    static const char fn[] = "fmi2GetContinuousStates";
    Instance *inst = me_instance(c, fn);
    if (!inst) return fmi2Error;
    if (nx != WMR_N_STATES || !x) return fail(inst, fn, "expects room for the 5 states");
    x[0] = inst->plant.x; x[1] = inst->plant.y; x[2] = inst->plant.th;
    x[3] = inst->plant.v; x[4] = inst->plant.w;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    static const char fn[] = "fmi2GetDerivatives";
    Instance *inst = me_instance(c, fn);
    if (!inst) return fmi2Error;
    if (nx != WMR_N_STATES || !dx) return fail(inst, fn, "expects room for the 5 derivatives");
    return me_derivatives(inst, fn, dx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t ni) {
    (void)z;
    if (!me_instance(c, "fmi2GetEventIndicators")) return fmi2Error;
    return ni == 0 ? fmi2OK : fail((Instance *)c, "fmi2GetEventIndicators", "wmr_plant has no event indicators");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    if (!me_instance(c, "fmi2GetNominalsOfContinuousStates") || !x_nominal) return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
