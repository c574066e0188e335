/* wmr_plant: the differential-drive WMR plant of the paper (eq. 2, 9, 10, 11).
 *
 * One C core shared by the FMI 2.0 and FMI 3.0 co-simulation wrappers. The
 * arithmetic mirrors wmr_hil/plant.py (ReferencePlant.step) operation by
 * operation, so both agree to rounding (compile without FMA contraction:
 * -ffp-contract=off).
 *
 * Wheel convention (the paper's): "left" torque yaws the robot positive,
 *   omega_dot = R (tau_left - tau_right) / (r (I0 + dI)).
 *
 * Friction and motor lag (not in the paper; all zero by default, which runs the
 * original arithmetic bit for bit): per wheel b w + tau_c w / sqrt(w^2 + w_s^2), and a
 * first-order lag of each motor's torque behind its command (time constant T_m).
 */
#ifndef WMR_PLANT_H
#define WMR_PLANT_H

#include <stddef.h>

/* Value references: identical in both model descriptions. */
enum {
    VR_TIME = 0,
    /* parameters (causality="parameter", variability="fixed") */
    VR_MASS_KG = 1,
    VR_INERTIA_KGM2 = 2,
    VR_WHEEL_RADIUS_M = 3,
    VR_HALF_TRACK_M = 4,
    VR_X0_M = 5,
    VR_Y0_M = 6,
    VR_THETA0_RAD = 7,
    VR_V0_MPS = 8,
    VR_OMEGA0_RADPS = 9,
    VR_RK4_STEP_S = 10,
    /* inputs, held over a communication step */
    VR_TAU_LEFT_NM = 11,
    VR_TAU_RIGHT_NM = 12,
    VR_DELTA_MASS_KG = 13,
    VR_DELTA_INERTIA_KGM2 = 14,
    VR_V_LOSS_FRAC = 15,
    VR_OMEGA_LOSS_FRAC = 16,
    /* outputs */
    VR_X_M = 17,
    VR_Y_M = 18,
    VR_THETA_RAD = 19,
    VR_V_MPS = 20,
    VR_OMEGA_RADPS = 21,
    VR_V_REAL_MPS = 22,
    VR_OMEGA_REAL_RADPS = 23,
    VR_WHEEL_LEFT_RADPS = 24,
    VR_WHEEL_RIGHT_RADPS = 25,
    /* parameters added with friction (appended: earlier value references unchanged) */
    VR_VISCOUS_NMS = 26,
    VR_COULOMB_NM = 27,
    VR_COULOMB_SMOOTHING_RADPS = 28,
    VR_MOTOR_TIME_CONSTANT_S = 29,
    /* Model Exchange (FMI 2.0): the derivatives of the states x, y, theta, v, omega */
    VR_DER_X = 30,
    VR_DER_Y = 31,
    VR_DER_THETA = 32,
    VR_DER_V = 33,
    VR_DER_OMEGA = 34,
    WMR_N_VARS = 35
};

/* Model Exchange: number of continuous states (x, y, theta, v, omega; no motor lag) */
#define WMR_N_STATES 5

#define WMR_FIRST_PARAM VR_MASS_KG
#define WMR_LAST_PARAM VR_RK4_STEP_S
#define WMR_FIRST_INPUT VR_TAU_LEFT_NM
#define WMR_LAST_INPUT VR_OMEGA_LOSS_FRAC
#define WMR_FIRST_OUTPUT VR_X_M
#define WMR_LAST_OUTPUT VR_WHEEL_RIGHT_RADPS
#define WMR_FIRST_PARAM2 VR_VISCOUS_NMS
#define WMR_LAST_PARAM2 VR_MOTOR_TIME_CONSTANT_S

/* Upper bound on RK4 sub-steps per communication step (guards a tiny rk4_step_s). */
#define WMR_MAX_SUBSTEPS 10000000L

typedef struct {
    /* every variable by value reference; outputs are derived from the state */
    double val[WMR_N_VARS];
    /* state [x, y, theta, v, omega] (+ the motor torques when T_m > 0) */
    double x, y, th, v, w;
    double tau_ml, tau_mr;
    double time;
} WmrPlant;

/* Start values of all variables (as in the model descriptions). */
void wmr_set_start_values(WmrPlant *p);

/* Check a value written to a parameter or input. 0 if acceptable, else writes why. */
int wmr_check_value(unsigned int vr, double value, char *why, size_t why_len);

/* Take the initial state from the parameters (end of initialization). */
int wmr_initialize(WmrPlant *p, char *why, size_t why_len);

/* Advance by h seconds, inputs held. 0 on success; else the state is unchanged
 * and `why` says what went wrong (non-finite state, non-positive mass...). */
int wmr_step(WmrPlant *p, double h, char *why, size_t why_len);

/* Model Exchange: the state derivatives [x', y', theta', v', omega'] with the inputs as
 * they are (eq. 2, 9-11, friction; no motor lag); also written to val[VR_DER_*]. 0 on
 * success, else `why` says what is wrong (non-positive mass or inertia). */
int wmr_derivatives(WmrPlant *p, double dx[WMR_N_STATES], char *why, size_t why_len);

/* Recompute the outputs in val[] from the state. */
void wmr_update_outputs(WmrPlant *p);

/* Name of a variable, for log messages. */
const char *wmr_var_name(unsigned int vr);

/* 1 if vr is settable (parameter or input), 0 otherwise. */
int wmr_is_param(unsigned int vr);
int wmr_is_input(unsigned int vr);

#endif
