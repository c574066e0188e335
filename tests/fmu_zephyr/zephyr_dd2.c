/* "Zephyr DD-2": a second stand-in for a plant FMU of another make (FMI 2.0 CS), written
 * for the tests and unlike both fmus/wmr_plant and tests/fmu_thirdparty:
 *   - structured, dotted names (chassis.mass, drive.left.torque, pos.yaw, ...);
 *   - torques in mN.m, positions in mm, heading and yaw rate in deg and deg/s, velocity
 *     in mm/s, wheel speeds in rpm, its own solver step in ms;
 *   - the usual wheel convention: yaw rate = (W/2)(tau_right - tau_left)/(r I), the
 *     right wheel faster turns the robot left (counter-clockwise, positive yaw);
 *   - the right motor is mounted mirrored: a positive drive.right.torque drives the right
 *     wheel backwards, and wheel.right.speed is negative when the robot drives forward;
 *   - the heading is wrapped to (-180, 180] degrees;
 *   - no plant-side inputs at all (no payload, no fault inputs); one input of its own,
 *     env.slope (ground slope, 0 by default), that nothing of ours maps;
 *   - its own fixed-step RK4 (solver.step, 0.25 ms by default) in vector form.
 * Rigid body otherwise, as eq. 9-10 of the paper. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#define ZEPHYR_GUID "{5e1d2a40-7c1b-4f0e-9a55-2d2d2f0c0a02}"
#define PI 3.14159265358979323846
#define G 9.80665

enum {
    VR_TIME = 0,
    P_MASS = 1, P_INERTIA, P_WHEEL_R_MM, P_SEP_MM, P_X0_MM, P_Y0_MM, P_YAW0_DEG, P_STEP_MS,
    U_TL_MNM = 10, U_TR_MNM, U_SLOPE_DEG,
    Y_X_MM = 20, Y_Y_MM, Y_YAW_DEG, Y_V_MMPS, Y_YAWRATE_DEGPS, Y_WL_RPM, Y_WR_RPM,
    C_WHEELS = 30,
};

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } State;

typedef struct {
    double mass, inertia, wheel_r_mm, sep_mm, x0_mm, y0_mm, yaw0_deg, step_ms;
    double tl_mnm, tr_mnm, slope_deg;
    double s[5]; /* x [m], y [m], yaw [rad] (unwrapped), v [m/s], yaw rate [rad/s] */
    double time;
    State state;
    fmi2CallbackFunctions cb;
    char name[96];
} Zephyr;

static void zlog(Zephyr *z, fmi2Status st, const char *fmt, ...) {
    char buf[400];
    va_list ap;
    if (!z || !z->cb.logger) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    z->cb.logger(z->cb.componentEnvironment, z->name, st, "logStatusError", "%s", buf);
}

static fmi2Status refuse(fmi2Component c, const char *fn) {
    zlog((Zephyr *)c, fmi2Error, "%s is not supported by Zephyr DD-2", fn);
    return fmi2Error;
}

static void defaults(Zephyr *z) {
    z->mass = 15.0; z->inertia = 2.5; z->wheel_r_mm = 100.0; z->sep_mm = 1000.0;
    z->x0_mm = z->y0_mm = z->yaw0_deg = 0.0; z->step_ms = 0.25;
    z->tl_mnm = z->tr_mnm = z->slope_deg = 0.0;
    z->time = 0.0;
}

static void init_state(Zephyr *z) {
    z->s[0] = z->x0_mm * 1e-3; z->s[1] = z->y0_mm * 1e-3; z->s[2] = z->yaw0_deg * (PI / 180.0);
    z->s[3] = 0.0; z->s[4] = 0.0;
}

static double *param(Zephyr *z, fmi2ValueReference vr) {
    switch (vr) {
    case P_MASS: return &z->mass; case P_INERTIA: return &z->inertia;
    case P_WHEEL_R_MM: return &z->wheel_r_mm; case P_SEP_MM: return &z->sep_mm;
    case P_X0_MM: return &z->x0_mm; case P_Y0_MM: return &z->y0_mm;
    case P_YAW0_DEG: return &z->yaw0_deg; case P_STEP_MS: return &z->step_ms;
    default: return NULL;
    }
}

static double *input(Zephyr *z, fmi2ValueReference vr) {
    switch (vr) {
    case U_TL_MNM: return &z->tl_mnm; case U_TR_MNM: return &z->tr_mnm;
    case U_SLOPE_DEG: return &z->slope_deg;
    default: return NULL;
    }
}

static void rates(const double s[5], double a, double alpha, double d[5]) {
    d[0] = s[3] * cos(s[2]);
    d[1] = s[3] * sin(s[2]);
    d[2] = s[4];
    d[3] = a;
    d[4] = alpha;
}

/* advance by h with the torques held: the accelerations are constant over the step */
static void advance(Zephyr *z, double h) {
    const double r = z->wheel_r_mm * 1e-3, half = z->sep_mm * 0.5e-3;
    const double t_left = z->tl_mnm * 1e-3;
    const double t_right = -z->tr_mnm * 1e-3; /* mirrored motor */
    const double a = (t_left + t_right) / (r * z->mass) - G * sin(z->slope_deg * (PI / 180.0));
    const double alpha = half * (t_right - t_left) / (r * z->inertia);
    const double hmax = z->step_ms * 1e-3;
    long n = (long)ceil(h / hmax - 1e-9), k;
    double hs, k1[5], k2[5], k3[5], k4[5], tmp[5];
    int i;
    if (n < 1) n = 1;
    hs = h / (double)n;
    for (k = 0; k < n; k++) {
        rates(z->s, a, alpha, k1);
        for (i = 0; i < 5; i++) tmp[i] = z->s[i] + 0.5 * hs * k1[i];
        rates(tmp, a, alpha, k2);
        for (i = 0; i < 5; i++) tmp[i] = z->s[i] + 0.5 * hs * k2[i];
        rates(tmp, a, alpha, k3);
        for (i = 0; i < 5; i++) tmp[i] = z->s[i] + hs * k3[i];
        rates(tmp, a, alpha, k4);
        for (i = 0; i < 5; i++) z->s[i] += hs / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
}

static double wrap_deg(double deg) {
    double w = fmod(deg, 360.0);
    if (w > 180.0) w -= 360.0;
    if (w <= -180.0) w += 360.0;
    return w;
}

static int get(Zephyr *z, fmi2ValueReference vr, double *out) {
    const double r = z->wheel_r_mm * 1e-3, half = z->sep_mm * 0.5e-3;
    const double to_rpm = 60.0 / (2.0 * PI);
    double *p;
    switch (vr) {
    case VR_TIME: *out = z->time; return 1;
    case Y_X_MM: *out = z->s[0] * 1e3; return 1;
    case Y_Y_MM: *out = z->s[1] * 1e3; return 1;
    case Y_YAW_DEG: *out = wrap_deg(z->s[2] * (180.0 / PI)); return 1;
    case Y_V_MMPS: *out = z->s[3] * 1e3; return 1;
    case Y_YAWRATE_DEGPS: *out = z->s[4] * (180.0 / PI); return 1;
    case Y_WL_RPM: *out = (z->s[3] - half * z->s[4]) / r * to_rpm; return 1;
    case Y_WR_RPM: *out = -(z->s[3] + half * z->s[4]) / r * to_rpm; return 1; /* mirrored */
    case C_WHEELS: *out = 2.0; return 1;
    default:
        p = param(z, vr);
        if (!p) p = input(z, vr);
        if (!p) return 0;
        *out = *p;
        return 1;
    }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Zephyr *z;
    (void)resources; (void)visible; (void)loggingOn;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, ZEPHYR_GUID) != 0) return NULL;
    z = (Zephyr *)functions->allocateMemory(1, sizeof(Zephyr));
    if (!z) return NULL;
    memset(z, 0, sizeof *z);
    z->cb = *functions;
    snprintf(z->name, sizeof z->name, "%s", instanceName ? instanceName : "zephyr_dd2");
    defaults(z);
    init_state(z);
    z->state = ST_INSTANTIATED;
    return z;
}

void fmi2FreeInstance(fmi2Component c) {
    Zephyr *z = (Zephyr *)c;
    if (z) z->cb.freeMemory(z);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    Zephyr *z = (Zephyr *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (!z) return fmi2Error;
    z->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Zephyr *z = (Zephyr *)c;
    if (!z || z->state != ST_INSTANTIATED) return fmi2Error;
    z->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Zephyr *z = (Zephyr *)c;
    if (!z || z->state != ST_INIT) return fmi2Error;
    if (!(z->mass > 0 && z->inertia > 0 && z->wheel_r_mm > 0 && z->sep_mm > 0 && z->step_ms > 0)) {
        zlog(z, fmi2Error, "chassis.mass, chassis.inertia, wheel.radius, wheel.separation and "
                           "solver.step must all be > 0");
        z->state = ST_ERROR;
        return fmi2Error;
    }
    init_state(z);
    z->state = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Zephyr *z = (Zephyr *)c;
    if (!z) return fmi2Error;
    z->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Zephyr *z = (Zephyr *)c;
    if (!z) return fmi2Error;
    defaults(z);
    init_state(z);
    z->state = ST_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Zephyr *z = (Zephyr *)c;
    size_t i;
    if (!z) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (!get(z, vr[i], &value[i])) {
            zlog(z, fmi2Error, "fmi2GetReal: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Zephyr *z = (Zephyr *)c;
    size_t i;
    if (!z || z->state == ST_ERROR || z->state == ST_TERMINATED) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        double *p = input(z, vr[i]);
        if (!p && z->state != ST_STEP) {
            p = param(z, vr[i]);
            if (p) {
                *p = value[i];
                init_state(z); /* outputs follow the start values */
                continue;
            }
        }
        if (!p) {
            zlog(z, fmi2Error, "fmi2SetReal: value reference %u is not settable now", vr[i]);
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            zlog(z, fmi2Error, "fmi2SetReal: value reference %u: non-finite value", vr[i]);
            return fmi2Error;
        }
        *p = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Zephyr *z = (Zephyr *)c;
    (void)noSetPrior;
    if (!z || z->state != ST_STEP) return fmi2Error;
    if (!(h > 0)) {
        zlog(z, fmi2Error, "fmi2DoStep: communication step %g must be > 0", h);
        return fmi2Error;
    }
    advance(z, h);
    z->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return refuse(c, "fmi2CancelStep"); }

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetInteger") : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetBoolean") : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetString") : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetInteger") : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetBoolean") : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetString") : fmi2OK;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return refuse(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; return refuse(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return refuse(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s; (void)b; (void)n; return refuse(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                        fmi2Real dvu[]) {
    (void)vu; (void)nu; (void)vk; (void)nk; (void)dvk; (void)dvu;
    return refuse(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)vr; (void)n; (void)order; (void)v; return refuse(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)vr; (void)n; (void)order; (void)v; return refuse(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)s; (void)v; return refuse(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    Zephyr *z = (Zephyr *)c;
    if (z && s == fmi2LastSuccessfulTime && v) {
        *v = z->time;
        return fmi2OK;
    }
    return refuse(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s; (void)v; return refuse(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)s; (void)v; return refuse(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s; (void)v; return refuse(c, "fmi2GetStringStatus");
}
