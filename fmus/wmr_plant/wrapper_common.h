/* What the FMI 2.0 and FMI 3.0 wrappers share, written once: logging, the refusals, and the
 * functions whose logic is the same in both APIs (debug logging, initialization's end,
 * terminate, reset, get and set the Real/Float64 variables, doStep). Included by
 * fmi2_wrapper.c and fmi3_wrapper.c after they define, for their API:
 *   WmrStatus, WMR_OK, WMR_ERROR   the status type and its OK and Error values
 *   WMR_FMI                        the function-name prefix, "fmi2" or "fmi3"
 *   WmrValueReference              the value reference type
 *   Instance                       a struct with WmrPlant plant; int logging_on; State state
 *   wmr_log(c, status, category, text)  hand one message to the importer's logger (if any)
 */
#ifndef WMR_WRAPPER_COMMON_H
#define WMR_WRAPPER_COMMON_H

#include <stdarg.h>
#include <stdio.h>

static void logf_(Instance *c, WmrStatus status, const char *category, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c) return;
    if (status < WMR_ERROR && !c->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof(buf), fmt, ap);
    va_end(ap);
    wmr_log(c, status, category, buf);
}

static WmrStatus fail(Instance *c, const char *fn, const char *why) {
    logf_(c, WMR_ERROR, "logStatusError", "%s: %s", fn, why);
    return WMR_ERROR;
}

static WmrStatus unsupported(void *c, const char *fn) {
    logf_((Instance *)c, WMR_ERROR, "logStatusError", "%s: not supported by wmr_plant", fn);
    return WMR_ERROR;
}

static WmrStatus set_debug_logging(Instance *c, int logging_on) {
    if (!c) return WMR_ERROR;
    c->logging_on = logging_on ? 1 : 0;
    return WMR_OK;
}

static WmrStatus exit_initialization(Instance *c) {
    static const char fn[] = WMR_FMI "ExitInitializationMode";
    char why[256];
    if (!c) return WMR_ERROR;
    if (c->state != ST_INIT) return fail(c, fn, "not in initialization mode");
    if (wmr_initialize(&c->plant, why, sizeof(why))) { /* keeps plant.time */
        c->state = ST_ERROR;
        return fail(c, fn, why);
    }
    wmr_update_outputs(&c->plant);
    c->state = ST_STEP;
    return WMR_OK;
}

static WmrStatus terminate(Instance *c) {
    if (!c) return WMR_ERROR;
    if (c->state != ST_STEP) return fail(c, WMR_FMI "Terminate", "only allowed after initialization");
    c->state = ST_TERMINATED;
    return WMR_OK;
}

static WmrStatus reset(Instance *c) {
    if (!c) return WMR_ERROR;
    wmr_set_start_values(&c->plant);
    c->state = ST_INSTANTIATED;
    return WMR_OK;
}

/* nvalues: FMI 3.0's nValues (all variables are scalars); FMI 2.0 passes nvr */
static WmrStatus get_reals(Instance *c, const char *fn, const WmrValueReference vr[], size_t nvr,
                           double value[], size_t nvalues) {
    size_t i;
    if (!c) return WMR_ERROR;
    if (nvalues != nvr) return fail(c, fn, "all variables are scalars: nValues must equal nValueReferences");
    if (nvr > 0 && (!vr || !value)) return fail(c, fn, "NULL argument");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= WMR_N_VARS) {
            char why[96];
            snprintf(why, sizeof(why), "unknown value reference %u", vr[i]);
            return fail(c, fn, why);
        }
        value[i] = c->plant.val[vr[i]];
    }
    return WMR_OK;
}

static WmrStatus set_reals(Instance *c, const char *fn, const WmrValueReference vr[], size_t nvr,
                           const double value[], size_t nvalues) {
    char why[256];
    size_t i;
    int params_changed = 0;
    if (!c) return WMR_ERROR;
    if (c->state == ST_ERROR || c->state == ST_TERMINATED) return fail(c, fn, "not allowed after an error or " WMR_FMI "Terminate");
    if (nvalues != nvr) return fail(c, fn, "all variables are scalars: nValues must equal nValueReferences");
    if (nvr > 0 && (!vr || !value)) return fail(c, fn, "NULL argument");
    for (i = 0; i < nvr; i++) {
        unsigned int r = vr[i];
        if (r >= WMR_N_VARS || !(wmr_is_param(r) || wmr_is_input(r))) {
            snprintf(why, sizeof(why), "variable %s (value reference %u) is not settable", wmr_var_name(r), r);
            return fail(c, fn, why);
        }
        if (wmr_is_param(r) && c->state == ST_STEP) {
            snprintf(why, sizeof(why), "parameter %s is fixed: set it before " WMR_FMI "ExitInitializationMode", wmr_var_name(r));
            return fail(c, fn, why);
        }
        if (wmr_check_value(r, value[i], why, sizeof(why))) return fail(c, fn, why);
    }
    for (i = 0; i < nvr; i++) {
        c->plant.val[vr[i]] = value[i];
        params_changed |= wmr_is_param(vr[i]);
    }
    if (params_changed) wmr_initialize(&c->plant, NULL, 0); /* outputs follow the start values; keeps plant.time */
    wmr_update_outputs(&c->plant); /* v_real, omega_real depend on the loss inputs */
    return WMR_OK;
}

/* last: FMI 3.0's lastSuccessfulTime (may be NULL) */
static WmrStatus do_step(Instance *c, double t, double h, double *last) {
    static const char fn[] = WMR_FMI "DoStep";
    char why[320];
    if (!c) return WMR_ERROR;
    if (c->state != ST_STEP) {
        if (last) *last = c->plant.time;
        return fail(c, fn, c->state == ST_ERROR ? "the instance is in the error state" : "not initialized");
    }
    if (wmr_step(&c->plant, h, why, sizeof(why))) {
        c->state = ST_ERROR;
        if (last) *last = t;
        logf_(c, WMR_ERROR, "logStatusError", "%s at t = %.9g s, h = %g s: %s", fn, t, h, why);
        return WMR_ERROR;
    }
    c->plant.time = t + h;
    c->plant.val[VR_TIME] = c->plant.time;
    if (last) *last = c->plant.time;
    return WMR_OK;
}

#endif
