"""The fault observer (eq. 24): convergence at rate k_FO, signs, and case 2 tracking."""

import math

import pytest

from wmr_hil.control.controllers import Controller
from wmr_hil.control.observer import FaultObserver, wrap_pi
from wmr_hil.control.trajectories import Circle


def _kinematic_run(k_fo, dt, T, dv, dw, t_fault=0.05, sub=20):
    """Unicycle with wheel-side v, omega given, pose moving with v - dv, omega - dw (eq. 11)."""
    traj = Circle()
    obs = FaultObserver(k_fo)
    x, y, th = 5.2, 0.3, 1.4
    out = []
    n = int(round(T / dt))
    for k in range(n + 1):
        t = k * dt
        v = 1.4 + 0.3 * math.sin(2 * t)
        w = 0.3 + 0.2 * math.cos(3 * t)
        est = obs.update(x, y, th, traj.sample(t), v, w, dt)
        on = t >= t_fault
        out.append((t, est, (dv, dw) if on else (0.0, 0.0)))
        # integrate the true pose over [t, t + dt] (v, w evaluated inside: exact kinematics)
        h = dt / sub
        for j in range(sub):
            tt = t + j * h
            fv, fw = (dv, dw) if on else (0.0, 0.0)
            vr = 1.4 + 0.3 * math.sin(2 * (tt + h / 2)) - fv
            wr = 0.3 + 0.2 * math.cos(3 * (tt + h / 2)) - fw
            thm = th + 0.5 * h * wr
            x += h * vr * math.cos(thm)
            y += h * vr * math.sin(thm)
            th += h * wr
    return out


def test_zero_fault_gives_zero_estimate():
    out = _kinematic_run(200.0, 1e-3, 0.5, 0.0, 0.0)
    assert max(abs(e[0]) + abs(e[1]) for _, e, _ in out) < 1e-3


@pytest.mark.parametrize("k_fo", [100.0, 200.0])
def test_converges_to_constant_fault_at_rate_kfo(k_fo):
    """Error of the omega channel decays as exp(-k_FO t) (both eigenvalues of L g are k_FO)."""
    dt = 1e-4  # fine step, so the discrete rate is the continuous one
    out = _kinematic_run(k_fo, dt, 0.2, 0.2, 0.1, t_fault=0.01)
    err_w = {round(t, 6): e[1] - f[1] for t, e, f in out}
    t1, t2 = 0.01 + 2 / k_fo, 0.01 + 4 / k_fo
    ratio = err_w[round(t2, 6)] / err_w[round(t1, 6)]
    assert ratio == pytest.approx(math.exp(-k_fo * (t2 - t1)), rel=0.03)
    # and both channels have converged after 10 time constants
    t_end, e, f = out[-1]
    assert abs(e[0] - f[0]) < 1e-3 * 0.2 and abs(e[1] - f[1]) < 1e-3 * 0.1


def test_converges_at_the_control_rate():
    """At 1 kHz (the default rate), 30 ms after a step fault the estimate is within 0.5 %."""
    out = _kinematic_run(200.0, 1e-3, 0.1, -0.3, 0.15, t_fault=0.02)
    for t, e, f in out:
        if t >= 0.05:
            assert abs(e[0] - f[0]) < 5e-3 * 0.3 and abs(e[1] - f[1]) < 5e-3 * 0.15


def test_heading_wrap_is_harmless():
    obs = FaultObserver(200.0)
    traj = Circle()
    ref = traj.sample(0.0)
    obs.update(5.0, 0.0, math.pi - 1e-4, ref, 0.0, 0.0, 1e-3)
    est = obs.update(5.0, 0.0, -math.pi + 1e-4, ref, 0.0, 0.0, 1e-3)  # crossed +-pi
    assert abs(est[1]) < 0.2  # a tiny heading change (a 2 pi jump would give ~1257)
    assert wrap_pi(3 * math.pi) == pytest.approx(-math.pi)


def test_compensation_raises_the_inner_references(case2):
    """v_ref = v_cmd + dv_hat, omega_ref = omega_cmd + domega_hat (not minus)."""
    ctrl = Controller(case2.controller("ftc"), case2.trajectory, case2.dt_s)

    class Fixed:
        started = False

        def update(self, *a):
            return 0.1, 0.05

    ctrl.obs = Fixed()
    from wmr_hil.control.signals import Measurement
    ctrl.update(Measurement(0.0, 5.0, 0.0, 1.6, 1.5, 0.3, 0, 0), 0.0, 1e-3)
    assert ctrl.v_ref - ctrl.v_cmd == pytest.approx(0.1)
    assert ctrl.w_ref - ctrl.w_cmd == pytest.approx(0.05)


def test_tracks_case2_faults(case2_runs):
    """RMS estimation error after 8.05 s within 5 % of the faults' own RMS."""
    obs = case2_runs["ftc"].observer
    assert obs["rms_dv_true_mps"] > 0.1 and obs["rms_domega_true_radps"] > 0.05
    assert obs["rmse_dv_estimate_mps"] <= 0.05 * obs["rms_dv_true_mps"]
    assert obs["rmse_domega_estimate_radps"] <= 0.05 * obs["rms_domega_true_radps"]
    assert obs["false_alarm_time_s"] is None
