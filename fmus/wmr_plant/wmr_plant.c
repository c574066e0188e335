/* wmr_plant core: model equations and fixed-step RK4, no FMI types.
 * Mirrors wmr_hil/plant.py line for line (same operations, same order). */
#include "wmr_plant.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const NAMES[WMR_N_VARS] = {
    "time",
    "mass_kg", "inertia_kgm2", "wheel_radius_m", "half_track_m",
    "x0_m", "y0_m", "theta0_rad", "v0_mps", "omega0_radps", "rk4_step_s",
    "tau_left_Nm", "tau_right_Nm", "delta_mass_kg", "delta_inertia_kgm2",
    "v_loss_frac", "omega_loss_frac",
    "x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "v_real_mps",
    "omega_real_radps", "wheel_left_radps", "wheel_right_radps",
    "wheel_viscous_friction_nms", "wheel_coulomb_friction_nm", "coulomb_smoothing_radps",
    "motor_time_constant_s",
    "der(x_m)", "der(y_m)", "der(theta_rad)", "der(v_mps)", "der(omega_radps)",
};

const char *wmr_var_name(unsigned int vr) {
    return vr < WMR_N_VARS ? NAMES[vr] : "?";
}

int wmr_is_param(unsigned int vr) {
    return (vr >= WMR_FIRST_PARAM && vr <= WMR_LAST_PARAM)
        || (vr >= WMR_FIRST_PARAM2 && vr <= WMR_LAST_PARAM2);
}
int wmr_is_input(unsigned int vr) { return vr >= WMR_FIRST_INPUT && vr <= WMR_LAST_INPUT; }

void wmr_set_start_values(WmrPlant *p) {
    memset(p, 0, sizeof(*p));
    /* Table 1 of the paper */
    p->val[VR_MASS_KG] = 15.0;
    p->val[VR_INERTIA_KGM2] = 2.5;
    p->val[VR_WHEEL_RADIUS_M] = 0.1;
    p->val[VR_HALF_TRACK_M] = 0.5;
    p->val[VR_RK4_STEP_S] = 1e-3;
    p->val[VR_COULOMB_SMOOTHING_RADPS] = 0.05;  /* friction and lag: 0 */
    /* x0, y0, theta0, v0, omega0 and all inputs: 0 */
    wmr_initialize(p, NULL, 0);
}

int wmr_check_value(unsigned int vr, double value, char *why, size_t why_len) {
    if (!isfinite(value)) {
        if (why) snprintf(why, why_len, "%s: must be finite, got %g", wmr_var_name(vr), value);
        return 1;
    }
    switch (vr) {
    case VR_MASS_KG: case VR_INERTIA_KGM2: case VR_WHEEL_RADIUS_M:
    case VR_HALF_TRACK_M: case VR_RK4_STEP_S: case VR_COULOMB_SMOOTHING_RADPS:
        if (!(value > 0.0)) {
            if (why) snprintf(why, why_len, "%s: must be > 0, got %g", wmr_var_name(vr), value);
            return 1;
        }
        break;
    case VR_VISCOUS_NMS: case VR_COULOMB_NM: case VR_MOTOR_TIME_CONSTANT_S:
        if (!(value >= 0.0)) {
            if (why) snprintf(why, why_len, "%s: must be >= 0, got %g", wmr_var_name(vr), value);
            return 1;
        }
        break;
    default:
        break;
    }
    return 0;
}

int wmr_initialize(WmrPlant *p, char *why, size_t why_len) {
    unsigned int vr;
    for (vr = WMR_FIRST_PARAM; vr <= WMR_LAST_PARAM; vr++) {
        if (wmr_check_value(vr, p->val[vr], why, why_len)) return 1;
    }
    for (vr = WMR_FIRST_PARAM2; vr <= WMR_LAST_PARAM2; vr++) {
        if (wmr_check_value(vr, p->val[vr], why, why_len)) return 1;
    }
    p->x = p->val[VR_X0_M];
    p->y = p->val[VR_Y0_M];
    p->th = p->val[VR_THETA0_RAD];
    p->v = p->val[VR_V0_MPS];
    p->w = p->val[VR_OMEGA0_RADPS];
    p->tau_ml = 0.0;
    p->tau_mr = 0.0;
    wmr_update_outputs(p);
    return 0;
}

void wmr_update_outputs(WmrPlant *p) {
    double *o = p->val;
    const double r = o[VR_WHEEL_RADIUS_M], R = o[VR_HALF_TRACK_M];
    o[VR_TIME] = p->time;
    o[VR_X_M] = p->x;
    o[VR_Y_M] = p->y;
    o[VR_THETA_RAD] = p->th;
    o[VR_V_MPS] = p->v;
    o[VR_OMEGA_RADPS] = p->w;
    o[VR_V_REAL_MPS] = (1.0 - o[VR_V_LOSS_FRAC]) * p->v;
    o[VR_OMEGA_REAL_RADPS] = (1.0 - o[VR_OMEGA_LOSS_FRAC]) * p->w;
    /* paper convention (eq. 5, 9): v = r (wl + wr)/2, omega = r (wl - wr)/(2R) */
    o[VR_WHEEL_LEFT_RADPS] = (p->v + R * p->w) / r;
    o[VR_WHEEL_RIGHT_RADPS] = (p->v - R * p->w) / r;
}

/* Number of equal RK4 sub-steps so that none exceeds max_step (plant.substeps). */
static long substeps(double h, double max_step) {
    double q = ceil(h / max_step - 1e-9);
    if (!(q >= 1.0)) return 1;
    if (q > (double)WMR_MAX_SUBSTEPS) return -1;
    return (long)q;
}

/* (v', omega') with motor torques tl, tr less each wheel's friction (plant._accel). */
static void accel(const double *u, double v, double w, double tl, double tr, double m, double I,
                  double *av, double *aw) {
    const double r = u[VR_WHEEL_RADIUS_M], R = u[VR_HALF_TRACK_M];
    const double b = u[VR_VISCOUS_NMS], tc = u[VR_COULOMB_NM];
    const double ws = u[VR_COULOMB_SMOOTHING_RADPS];
    const double ws2 = ws * ws;
    double wl, wr, fl, fr, nl, nr;
    wl = (v + R * w) / r;
    wr = (v - R * w) / r;
    fl = b * wl + tc * (wl / sqrt(wl * wl + ws2));
    fr = b * wr + tc * (wr / sqrt(wr * wr + ws2));
    nl = tl - fl;
    nr = tr - fr;
    *av = (nl + nr) / (r * m);
    *aw = R * (nl - nr) / (r * I);
}

/* RK4 on [x, y, theta, v, omega, tau_m_left, tau_m_right] (plant._step_friction). */
static void step_friction(WmrPlant *p, long n, double hs, double m, double I, double cv, double cw,
                          double *xo, double *yo, double *tho, double *vo, double *wo,
                          double *qlo, double *qro) {
    const double *u = p->val;
    const double ul = u[VR_TAU_LEFT_NM], ur = u[VR_TAU_RIGHT_NM];
    const double tm = u[VR_MOTOR_TIME_CONSTANT_S];
    const int lag = tm > 0.0;
    double x = p->x, y = p->y, th = p->th, v = p->v, w = p->w;
    double ql = lag ? p->tau_ml : ul, qr = lag ? p->tau_mr : ur;
    long k;
    for (k = 0; k < n; k++) {
        double a1v, a1w, a2v, a2w, a3v, a3w, a4v, a4w;
        double d1l = 0, d1r = 0, d2l = 0, d2r = 0, d3l = 0, d3r = 0, d4l, d4r;
        double k1x, k1y, k1t, k2x, k2y, k2t, k3x, k3y, k3t, k4x, k4y, k4t;
        double v2, w2, th2, v3, w3, th3, v4, w4, th4, ql2, qr2, ql3, qr3, ql4, qr4;
        /* k1 */
        accel(u, v, w, ql, qr, m, I, &a1v, &a1w);
        if (lag) { d1l = (ul - ql) / tm; d1r = (ur - qr) / tm; }
        k1x = cv * v * cos(th); k1y = cv * v * sin(th); k1t = cw * w;
        /* k2 */
        v2 = v + 0.5 * hs * a1v; w2 = w + 0.5 * hs * a1w; th2 = th + 0.5 * hs * k1t;
        if (lag) { ql2 = ql + 0.5 * hs * d1l; qr2 = qr + 0.5 * hs * d1r; } else { ql2 = ql; qr2 = qr; }
        accel(u, v2, w2, ql2, qr2, m, I, &a2v, &a2w);
        if (lag) { d2l = (ul - ql2) / tm; d2r = (ur - qr2) / tm; }
        k2x = cv * v2 * cos(th2); k2y = cv * v2 * sin(th2); k2t = cw * w2;
        /* k3 */
        v3 = v + 0.5 * hs * a2v; w3 = w + 0.5 * hs * a2w; th3 = th + 0.5 * hs * k2t;
        if (lag) { ql3 = ql + 0.5 * hs * d2l; qr3 = qr + 0.5 * hs * d2r; } else { ql3 = ql; qr3 = qr; }
        accel(u, v3, w3, ql3, qr3, m, I, &a3v, &a3w);
        if (lag) { d3l = (ul - ql3) / tm; d3r = (ur - qr3) / tm; }
        k3x = cv * v3 * cos(th3); k3y = cv * v3 * sin(th3); k3t = cw * w3;
        /* k4 */
        v4 = v + hs * a3v; w4 = w + hs * a3w; th4 = th + hs * k3t;
        if (lag) { ql4 = ql + hs * d3l; qr4 = qr + hs * d3r; } else { ql4 = ql; qr4 = qr; }
        accel(u, v4, w4, ql4, qr4, m, I, &a4v, &a4w);
        k4x = cv * v4 * cos(th4); k4y = cv * v4 * sin(th4); k4t = cw * w4;
        x += hs / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        y += hs / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
        th += hs / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t);
        v += hs / 6.0 * (a1v + 2.0 * a2v + 2.0 * a3v + a4v);
        w += hs / 6.0 * (a1w + 2.0 * a2w + 2.0 * a3w + a4w);
        if (lag) {
            d4l = (ul - ql4) / tm; d4r = (ur - qr4) / tm;
            ql += hs / 6.0 * (d1l + 2.0 * d2l + 2.0 * d3l + d4l);
            qr += hs / 6.0 * (d1r + 2.0 * d2r + 2.0 * d3r + d4r);
        }
    }
    *xo = x; *yo = y; *tho = th; *vo = v; *wo = w; *qlo = ql; *qro = qr;
}

int wmr_step(WmrPlant *p, double h, char *why, size_t why_len) {
    const double *u = p->val;
    const double r = u[VR_WHEEL_RADIUS_M], R = u[VR_HALF_TRACK_M];
    const double tau_l = u[VR_TAU_LEFT_NM], tau_r = u[VR_TAU_RIGHT_NM];
    const double m = u[VR_MASS_KG] + u[VR_DELTA_MASS_KG];
    const double I = u[VR_INERTIA_KGM2] + u[VR_DELTA_INERTIA_KGM2];
    long n, k;
    double hs, vdot, wdot, cv, cw, x, y, th, v, w;

    if (!(h >= 0.0) || !isfinite(h)) {
        snprintf(why, why_len, "communication step size must be finite and >= 0, got %g", h);
        return 1;
    }
    if (!(m > 0.0) || !(I > 0.0)) {
        snprintf(why, why_len,
                 "mass_kg + delta_mass_kg = %g and inertia_kgm2 + delta_inertia_kgm2 = %g must both be > 0",
                 m, I);
        return 1;
    }
    n = substeps(h, u[VR_RK4_STEP_S]);
    if (n < 0) {
        snprintf(why, why_len, "step %g s with rk4_step_s %g s needs more than %ld RK4 sub-steps",
                 h, u[VR_RK4_STEP_S], WMR_MAX_SUBSTEPS);
        return 1;
    }
    hs = h / (double)n;
    if (u[VR_VISCOUS_NMS] != 0.0 || u[VR_COULOMB_NM] != 0.0 || u[VR_MOTOR_TIME_CONSTANT_S] != 0.0) {
        double ql, qr;
        step_friction(p, n, hs, m, I, 1.0 - u[VR_V_LOSS_FRAC], 1.0 - u[VR_OMEGA_LOSS_FRAC],
                      &x, &y, &th, &v, &w, &ql, &qr);
        if (!isfinite(x) || !isfinite(y) || !isfinite(th) || !isfinite(v) || !isfinite(w)
                || !isfinite(ql) || !isfinite(qr)) {
            snprintf(why, why_len,
                     "state became non-finite (x=%g, y=%g, theta=%g, v=%g, omega=%g)", x, y, th, v, w);
            return 1;
        }
        p->x = x; p->y = y; p->th = th; p->v = v; p->w = w; p->tau_ml = ql; p->tau_mr = qr;
        wmr_update_outputs(p);
        return 0;
    }
    /* eq. (10): accelerations are constant over the step (inputs held) */
    vdot = (tau_l + tau_r) / (r * m);
    wdot = R * (tau_l - tau_r) / (r * I);
    cv = 1.0 - u[VR_V_LOSS_FRAC];
    cw = 1.0 - u[VR_OMEGA_LOSS_FRAC];
    x = p->x; y = p->y; th = p->th; v = p->v; w = p->w;
    for (k = 0; k < n; k++) {
        double vr1, th1, k1x, k1y, k1t, v2, w2, th2, vr2, k2x, k2y, k2t;
        double th3, k3x, k3y, k3t, v4, w4, th4, vr4, k4x, k4y, k4t;
        /* k1 */
        vr1 = cv * v;
        th1 = th;
        k1x = vr1 * cos(th1); k1y = vr1 * sin(th1); k1t = cw * w;
        /* k2 (midpoint) */
        v2 = v + 0.5 * hs * vdot; w2 = w + 0.5 * hs * wdot;
        th2 = th + 0.5 * hs * k1t;
        vr2 = cv * v2;
        k2x = vr2 * cos(th2); k2y = vr2 * sin(th2); k2t = cw * w2;
        /* k3 */
        th3 = th + 0.5 * hs * k2t;
        k3x = vr2 * cos(th3); k3y = vr2 * sin(th3); k3t = cw * w2;
        /* k4 */
        v4 = v + hs * vdot; w4 = w + hs * wdot;
        th4 = th + hs * k3t;
        vr4 = cv * v4;
        k4x = vr4 * cos(th4); k4y = vr4 * sin(th4); k4t = cw * w4;
        x += hs / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        y += hs / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
        th += hs / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t);
        v = v4;
        w = w4;
    }
    if (!isfinite(x) || !isfinite(y) || !isfinite(th) || !isfinite(v) || !isfinite(w)) {
        snprintf(why, why_len,
                 "state became non-finite (x=%g, y=%g, theta=%g, v=%g, omega=%g)", x, y, th, v, w);
        return 1;
    }
    p->x = x; p->y = y; p->th = th; p->v = v; p->w = w;
    wmr_update_outputs(p);
    return 0;
}

int wmr_derivatives(WmrPlant *p, double dx[WMR_N_STATES], char *why, size_t why_len) {
    double *u = p->val;
    const double m = u[VR_MASS_KG] + u[VR_DELTA_MASS_KG];
    const double I = u[VR_INERTIA_KGM2] + u[VR_DELTA_INERTIA_KGM2];
    const double cv = 1.0 - u[VR_V_LOSS_FRAC], cw = 1.0 - u[VR_OMEGA_LOSS_FRAC];
    double av, aw;
    if (!(m > 0.0) || !(I > 0.0)) {
        snprintf(why, why_len,
                 "mass_kg + delta_mass_kg = %g and inertia_kgm2 + delta_inertia_kgm2 = %g must both be > 0",
                 m, I);
        return 1;
    }
    accel(u, p->v, p->w, u[VR_TAU_LEFT_NM], u[VR_TAU_RIGHT_NM], m, I, &av, &aw);
    dx[0] = cv * p->v * cos(p->th);
    dx[1] = cv * p->v * sin(p->th);
    dx[2] = cw * p->w;
    dx[3] = av;
    dx[4] = aw;
    u[VR_DER_X] = dx[0]; u[VR_DER_Y] = dx[1]; u[VR_DER_THETA] = dx[2];
    u[VR_DER_V] = dx[3]; u[VR_DER_OMEGA] = dx[4];
    return 0;
}
