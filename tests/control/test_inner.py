"""PID anti-windup, the nominal A^-1, and the algebraic F estimator."""

import math
import random

import pytest

from wmr_hil.control.inner import AlgebraicFEstimator, InnerLoop, InputMatrix

GAINS = dict(kp_v=150, ki_v=5.0, kd_v=0.001, kp_omega=50, ki_omega=5.0, kd_omega=0.001)


#: a proportional-only loop: the asked accelerations are the errors (a = e)
UNIT_P = dict(kp_v=1.0, ki_v=0.0, kd_v=0.0, kp_omega=1.0, ki_omega=0.0, kd_omega=0.0)


def test_input_matrix_inverts_eq17():
    A = InputMatrix(15, 2.5, 0.1, 0.5, tau_max_nm=1e9)
    loop = InnerLoop(A, UNIT_P, model_free=False)
    tl, tr = loop.update(0.7, -1.3, 0.0, 0.0, 0.0, 0.0, 1e-3)
    assert (loop.a_v, loop.a_w) == (0.7, -1.3)
    # eq. (17): a = A tau
    assert (tl + tr) / (0.1 * 15) == pytest.approx(0.7)
    assert 0.5 * (tl - tr) / (0.1 * 2.5) == pytest.approx(-1.3)
    assert (loop.int_v, loop.int_w) == pytest.approx((0.7e-3, -1.3e-3))  # not saturated


def test_saturation_clips_each_wheel():
    A = InputMatrix(15, 2.5, 0.1, 0.5, tau_max_nm=2.0)
    loop = InnerLoop(A, UNIT_P, model_free=False)
    tl, tr = loop.update(100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-3)
    assert (tl, tr) == (2.0, 2.0)
    assert (tl + tr) / (0.1 * 15) == pytest.approx(4 / 1.5)  # what the clipped torques give
    assert loop.int_v == 0.0  # saturated in the direction the error pushes: frozen


def test_anti_windup_keeps_integrator_bounded_under_saturation():
    """A velocity step far beyond what 1 N m per wheel reaches quickly."""
    A = InputMatrix(15, 2.5, 0.1, 0.5, tau_max_nm=1.0)
    loop = InnerLoop(A, GAINS, model_free=False)
    v, dt, ref = 0.0, 1e-3, 3.0
    naive = 0.0          # what an integrator without anti-windup would hold
    peak = overshoot = 0.0
    saturated_ticks = 0
    for k in range(8000):
        tl, tr = loop.update(ref, 0.0, 0.0, 0.0, v, 0.0, dt)
        saturated_ticks += abs(tl) >= 1.0
        naive += (ref - v) * dt
        v += dt * (tl + tr) / (0.1 * 15)
        peak = max(peak, abs(loop.int_v))
        overshoot = max(overshoot, v - ref)
    assert saturated_ticks > 2000          # the test really saturates
    assert naive > 3.0                     # a naive integrator winds up by seconds of error
    assert peak < 0.01                     # this one does not...
    assert overshoot < 1e-3                # ...so the released loop does not overshoot
    assert v == pytest.approx(ref, abs=1e-3)


def test_integrates_normally_when_not_saturated():
    A = InputMatrix(15, 2.5, 0.1, 0.5, tau_max_nm=1e6)
    loop = InnerLoop(A, GAINS, model_free=False)
    loop.update(1.0, 0.5, 0, 0, 0.0, 0.0, 0.01)
    loop.update(1.0, 0.5, 0, 0, 0.0, 0.0, 0.01)
    assert loop.int_v == pytest.approx(0.02) and loop.int_w == pytest.approx(0.01)


@pytest.mark.parametrize("N", [2, 5, 20, 64])
def test_estimator_exact_for_constant_F(N):
    """y' = F + w with w held per sample: the estimate equals F to rounding."""
    h = 1e-3
    F = (-2.7, 0.9)
    est = AlgebraicFEstimator(N, h)
    rng = random.Random(1)
    y = [0.3, -0.1]
    for k in range(5 * N + 300):
        F_hat = est.push_y(*y)
        if est.ready:
            assert F_hat[0] == pytest.approx(F[0], abs=1e-8)
            assert F_hat[1] == pytest.approx(F[1], abs=1e-8)
        else:
            assert F_hat == (0.0, 0.0)
        w = (rng.uniform(-5, 5), 3 * math.sin(0.01 * k))
        est.push_w(*w)
        y = [y[c] + h * (F[c] + w[c]) for c in range(2)]
    assert est.ready


def test_estimator_sliding_moments_equal_direct_sum():
    """O(1) sliding update and its periodic resync agree with the direct formula."""
    N, h = 7, 1e-3
    est = AlgebraicFEstimator(N, h)
    rng = random.Random(3)
    ys, ws = ([], []), ([], [])
    for k in range(64 * N * 2 + 13):
        yk = (rng.uniform(-1, 1), rng.uniform(-2, 2))
        for c in range(2):
            ys[c].append(yk[c])
        F_hat = est.push_y(*yk)
        if len(ys[0]) > N and len(ws[0]) >= N:
            for c in range(2):
                yw, ww = ys[c][-(N + 1):], ws[c][-N:]
                L = N * h
                iy = sum((h * (N - 2 * j)) * yw[j] * (h / 2 if j in (0, N) else h) for j in range(N + 1))
                iy += h * h / 3 * (yw[N] - yw[0])  # exact for y linear between samples
                iw = sum(ww[i] * (L * ((i + 1) ** 2 - i ** 2) * h * h / 2 - ((i + 1) ** 3 - i ** 3) * h ** 3 / 3)
                         for i in range(N))
                assert F_hat[c] == pytest.approx(-6 / L ** 3 * (iy + iw), rel=1e-9, abs=1e-9)
        wk = (rng.uniform(-3, 3), rng.uniform(-1, 1))
        for c in range(2):
            ws[c].append(wk[c])
        est.push_w(*wk)


def test_ipid_rejects_unknown_F_with_feedforward():
    """On y' = F + A u with F unknown and constant, the i-PID tracks a ramp with ~no error."""
    A = InputMatrix(15, 2.5, 0.1, 0.5, tau_max_nm=1e6)
    est = AlgebraicFEstimator(20, 1e-3)
    loop = InnerLoop(A, dict(kp_v=12, ki_v=0, kd_v=0, kp_omega=12, ki_omega=0, kd_omega=0), True, est)
    v = w = 0.0
    dt = 1e-3
    for k in range(3000):
        t = k * dt
        tl, tr = loop.update(0.5 * t, 0.2 * t, 0.5, 0.2, v, w, dt)
        v += dt * ((tl + tr) / (0.1 * 15) - 1.7)   # F_v = -1.7 m/s^2 (e.g. drag)
        w += dt * (0.5 * (tl - tr) / (0.1 * 2.5) + 0.4)
    assert loop.F_v == pytest.approx(-1.7, abs=1e-6)
    assert loop.F_w == pytest.approx(0.4, abs=1e-6)
    assert abs(0.5 * 3.0 - v) < 2e-3 and abs(0.2 * 3.0 - w) < 2e-3
