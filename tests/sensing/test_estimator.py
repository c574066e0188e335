"""The state estimator (wmr_hil/sensing/estimator.py): consistency (NEES, NIS), latency by replay,
multirate fusion, the fault states and their modes."""

import math
from dataclasses import replace

import pytest

from conftest import SCENARIOS
from wmr_hil.config.scenario import load_scenario
from wmr_hil.sensing.detection import chi2_isf
from wmr_hil.sensing.estimator import EstimatorSpec, PoseEstimator
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlant
from wmr_hil.sensing.sensors import PRESETS, EncoderSpec, GyroSpec, PoseSourceSpec, SensorModel, SensorSpec

ROBOT = RobotParams()
DT = 1e-3
LIDAR = PRESETS["lidar"]


def _open_loop(spec, est_spec=EstimatorSpec(), T=6.0, seed=0, kv=0.0, start=math.inf,
               sample_at=None, keep=False):
    """A plant on a circle (constant torques from a rolling start), sensed by ``spec``
    and estimated: (estimator, [(t, truth, estimate, covariance)] at ``sample_at``)."""
    spec = spec.with_seed(seed)
    p = ReferencePlant(ROBOT, InitialState(v_mps=1.5, omega_radps=0.3))
    sm = SensorModel(spec, ROBOT, DT)
    est = PoseEstimator(est_spec, spec, ROBOT, DT, InitialState())
    m = sm.start(p.measurement())
    rows = []
    for k in range(int(round(T / DT))):
        t = k * DT
        est.step(m, t, DT)
        if keep or (sample_at is not None and abs(t - sample_at) < 0.5 * DT):
            rows.append((t, (p.x, p.y, p.th, p.kv * p.v), est.state(),
                         est.covariance() if not keep else None))
        p.kv = kv if t >= start else 0.0
        p.step(0.0, 0.0, DT)  # no torque, no friction: v and omega stay (a circle)
        m = sm.sense(p.measurement())
    return est, rows


def _nees(truth, state, P, n=3):
    import numpy as np
    e = np.array([truth[0] - state[0], truth[1] - state[1],
                  (truth[2] - state[2] + math.pi) % (2 * math.pi) - math.pi])
    return float(e @ np.linalg.solve(np.array(P)[:n, :n], e))


@pytest.mark.slow
def test_nees_within_its_bounds_over_independent_fault_free_runs():
    """Monte Carlo NEES (Bar-Shalom): M independent fault-free lidar runs, the pose error
    at one instant against the estimator's covariance; M * mean ~ chi^2(3 M)."""
    M = 24
    vals = []
    for seed in range(M):
        _, rows = _open_loop(LIDAR, T=4.0, seed=seed, sample_at=3.5)
        t, truth, state, P = rows[0]
        vals.append(_nees(truth, state, P))
    mean = sum(vals) / M
    lo, hi = chi2_isf(0.995, 3 * M) / M, chi2_isf(0.005, 3 * M) / M
    assert lo <= mean <= hi, (mean, lo, hi)


def test_nis_within_its_bounds_on_a_fault_free_closed_loop_run(case1):
    """NIS of the gyro (1 dof) and the pose (3 dof) on case 1 (model error, no fault) with
    lidar sensing, closed loop: the time average of N white innovations is
    chi^2(N dof) / N under a consistent filter (99.9 % two-sided bounds)."""
    from wmr_hil.seam.faults import FaultLayer
    from wmr_hil.run.loop import run_loop
    from wmr_hil.seam.reference import ReferencePlantLink
    from wmr_hil.run.runner import build_metrics
    from wmr_hil.run.sensing import build_controller, sensor_model
    sc = case1.with_sensors("lidar")
    spec = sc.controller("ftc_obs")
    link = ReferencePlantLink(sc.robot, sc.initial, sc.rk4_step_s)
    layer = FaultLayer(link, sc.faults, sc.dt_s, spec.model, sensors=sensor_model(sc, spec))
    ctrl = build_controller(sc, spec, layer)
    gyro, pose = [], []

    class Tap:
        def tick(self, k, t, m, c, ex, ey, eth):
            if t >= 2.0:
                if c.est.gyro_nis is not None:
                    gyro.append(c.est.gyro_nis)
                if c.est.pose_nis is not None:
                    pose.append(c.est.pose_nis)

        def close(self, result):
            pass

    run_loop(link, ctrl, layer, sc.dt_s, 20.0, build_metrics(sc), telemetry=Tap())
    assert not ctrl.est.fault_mode and ctrl.detector.episodes == []
    for vals, dof in ((gyro, 1), (pose, 3)):
        n = len(vals)
        mean = sum(vals) / n
        lo, hi = chi2_isf(0.9995, n * dof) / n, chi2_isf(0.0005, n * dof) / n
        assert lo <= mean <= hi, (dof, n, mean, lo, hi)
    assert len(gyro) == 3600 and len(pose) == 360  # 200 Hz and 20 Hz over 18 s


def test_a_delayed_pose_gives_the_estimate_of_an_undelayed_one_once_it_is_in():
    """Latency by replay: the same readings with the pose 30 ms late give, at every tick
    where no pose is still in flight, the estimate the undelayed pose gave (to rounding);
    in flight, the delayed estimate is the undelayed one of the pose before, dead-reckoned."""
    late = replace(LIDAR, pose=replace(LIDAR.pose, latency_s=0.030))
    now = replace(LIDAR, pose=replace(LIDAR.pose, latency_s=0.0))
    _, a = _open_loop(now, T=3.0, keep=True, kv=0.2, start=1.0)
    _, b = _open_loop(late, T=3.0, keep=True, kv=0.2, start=1.0)
    checked = 0
    worst_in_flight = 0.0
    for k, ((t, _, sa, _), (_, _, sb, _)) in enumerate(zip(a, b)):
        in_flight = k % 50 < 30  # a pose taken < 30 ms (ticks) ago is not in yet
        d = max(abs(p - q) for p, q in zip(sa, sb))
        if in_flight:
            worst_in_flight = max(worst_in_flight, d)
        else:
            assert d < 1e-9, (t, d)
            checked += 1
    assert checked > 1000
    assert worst_in_flight > 1e-4  # the test can tell: while in flight they differ


def test_a_pose_older_than_the_history_is_counted_not_fused():
    spec = replace(LIDAR, pose=replace(LIDAR.pose, latency_s=0.2))
    est, _ = _open_loop(spec, est_spec=EstimatorSpec(history_s=0.1), T=1.0)
    assert est.n_too_old == est.n_pose > 10


def test_multirate_fusion_counts():
    est, _ = _open_loop(LIDAR, T=2.0)
    # pose at 20 Hz taken 0 .. 1.95 s, delivered 30 ms later, before 2 s: 39 of them
    # (the one taken at 1.95 s arrives at 1.98 s); gyro at 200 Hz from 5 ms
    assert est.n_pose == 40 and est.n_gyro == 399


def test_fault_states_track_a_velocity_loss_once_declared():
    """A 20 % velocity loss from 1 s: the fault states find it (declared through the
    detector in the controller; here by hand at the onset)."""
    spec = LIDAR.with_seed(2)
    p = ReferencePlant(ROBOT, InitialState(v_mps=1.5, omega_radps=0.3))
    sm = SensorModel(spec, ROBOT, DT)
    est = PoseEstimator(EstimatorSpec(), spec, ROBOT, DT, InitialState())
    m = sm.start(p.measurement())
    errs = []
    for k in range(6000):
        t = k * DT
        est.step(m, t, DT)
        if k == 1000:
            est.declare_fault()
        if t > 4.0:
            errs.append(est.dv - 0.2 * p.v)
        p.kv = 0.2 if t >= 1.0 else 0.0
        p.step(0.0, 0.0, DT)
        m = sm.sense(p.measurement())
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    mean = sum(errs) / len(errs)
    assert abs(mean) < 0.01 and rms < 0.1  # of 0.3 m/s: unbiased, agile (hence noisy)
    assert est.fault_mode
    est.clear_fault()
    assert not est.fault_mode and est.dv == est.dw == est.a == 0.0


def test_without_fault_states_the_losses_stay_zero():
    est, _ = _open_loop(LIDAR, est_spec=EstimatorSpec(fault_states=False), T=2.0, kv=0.2,
                        start=0.5)
    est.declare_fault()  # the pose's process noise is what can follow a fault then
    assert est.dv == est.dw == 0.0 and est.fault_mode
    assert est.q[0] == EstimatorSpec().q_xy_fault_m2ps and est.q[3] == 0.0


def test_ideal_readings_are_fused_every_tick():
    """A plain Measurement (ideal sensing) is the true pose every tick: the estimate
    follows it to within the ideal sigma."""
    p = ReferencePlant(ROBOT, InitialState(v_mps=1.0, omega_radps=0.2))
    est = PoseEstimator(EstimatorSpec(), None, ROBOT, DT, InitialState())
    for k in range(2000):
        m = p.measurement()
        x, y, th = est.step(m, k * DT, DT)
        p.step(0.1, 0.05, DT)
    assert math.hypot(x - m.x_m, y - m.y_m) < 1e-4 and est.n_pose == 2000
