"""``pose.source = "odometry"`` on the project's state estimator (issue 15): the
estimator-based wheel odometry (``bridges/can/pose.EstimatorOdometry``) against the plain
integrator it replaced (``pose.Odometry``) and the exact path, on a line and on an arc,
from the drives' velocities and from their positions; ``pose.odometry_input`` chosen,
validated and stated; CiA 402 positions across the int32 wrap of 0x6064."""

from __future__ import annotations

import math

import pytest

from wmr_hil.bridges.can.pose import EstimatorOdometry, Odometry
from wmr_hil.bridges.can.settings import load_settings
from wmr_hil.sensing.estimator import PoseEstimator
from wmr_hil.exceptions import ConfigError
from wmr_hil.seam.faults import FaultSpec
from wmr_hil.seam.reference import ReferencePlantLink

from drives_helpers import DT, INITIAL, ROBOT, link_config, make_link  # noqa: E402
from test_drives_link import run  # noqa: E402

r, RH = ROBOT.wheel_radius_m, ROBOT.half_track_m


def wheels_of(v: float, w: float) -> tuple[float, float]:
    """Wheel speeds [rad/s, the paper's sense] of body velocities v, w."""
    return (v + w * RH) / r, (v - w * RH) / r


def test_it_is_the_state_estimator_with_nothing_to_fuse():
    e = EstimatorOdometry(ROBOT, DT, 1.0, 2.0, 0.3, 0.0, 0.0)
    assert isinstance(e.est, PoseEstimator)
    assert not e.est.has_pose and not e.est.has_gyro and not e.est.fault_states
    assert (e.est.x, e.est.y, e.est.th) == (1.0, 2.0, 0.3)


@pytest.mark.parametrize("source", ["velocity", "position"])
def test_a_line_with_constant_acceleration_is_exact_and_equals_the_plain_integrator(source):
    acc, h, n = 2.0, DT, 1000
    o = Odometry(0.0, 0.0, 0.0, 0.0, 0.0)
    e = EstimatorOdometry(ROBOT, h, 0.0, 0.0, 0.0, 0.0, 0.0,
                          *((0.0, 0.0) if source == "position" else (None, None)))
    for k in range(1, n + 1):
        t = k * h
        v = acc * t
        a = o.update(v, 0.0, h)
        wl = v / r
        if source == "position":
            q = 0.5 * acc * t * t / r  # the wheel angle rolled
            b = e.update(wl, wl, h, q, q)
        else:
            b = e.update(wl, wl, h)
    want = 0.5 * acc * (n * h) ** 2
    assert a[0] == pytest.approx(want, abs=1e-12) and b[0] == pytest.approx(want, abs=1e-12)
    assert a[1] == b[1] == 0.0 and a[2] == b[2] == 0.0


@pytest.mark.parametrize("source", ["velocity", "position"])
def test_an_arc_agrees_with_the_plain_integrator_within_the_midpoint_chord_error(source):
    """On a circle the plain integrator is exact (chord); the estimator steps v h along the
    midpoint heading, longer than the chord by v h (w h)^2 / 24 per step: its distance from
    the plain integrator is at most N times that (and a real share of it: both are used)."""
    v, w, h, n = 1.0, 0.5, DT, 4000
    wl, wr = wheels_of(v, w)
    o = Odometry(0.0, 0.0, 0.0, v, w)
    e = EstimatorOdometry(ROBOT, h, 0.0, 0.0, 0.0, wl, wr,
                          *((0.0, 0.0) if source == "position" else (None, None)))
    for k in range(1, n + 1):
        a = o.update(v, w, h)
        b = (e.update(wl, wr, h, wl * k * h, wr * k * h) if source == "position"
             else e.update(wl, wr, h))
    th = w * n * h
    rc = v / w
    assert a[0] == pytest.approx(rc * math.sin(th), abs=1e-9)
    assert a[1] == pytest.approx(rc * (1.0 - math.cos(th)), abs=1e-9)
    assert a[2] == pytest.approx(th, abs=1e-12) and b[2] == pytest.approx(th, abs=1e-12)
    bound = n * v * h * (w * h) ** 2 / 24.0  # 4.2e-8 m over 4 m of arc
    d = math.hypot(b[0] - a[0], b[1] - a[1])
    assert 0.5 * bound <= d <= bound * (1.0 + 1e-6), (d, bound)


def test_positions_keep_the_distance_exact_over_lost_cycles_where_velocities_cannot():
    """Wall clock: a cycle of 5 ms among 1 ms ones, on a line with a speed that is not a
    polynomial. From the positions the distance rolled is exact whatever the cycle; from the
    speeds at the cycles' ends the trapezoid is off."""
    def q_of(t):  # wheel angle [rad]; speed 10 (1 - cos t) rad/s
        return 10.0 * (t - math.sin(t))

    def wq(t):
        return 10.0 * (1.0 - math.cos(t))

    dts = [DT] * 200 + [5e-3] + [DT] * 200 + [5e-3] * 50
    ep = EstimatorOdometry(ROBOT, DT, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ev = EstimatorOdometry(ROBOT, DT, 0.0, 0.0, 0.0, 0.0, 0.0)
    t = 0.0
    for h in dts:
        t += h
        bp = ep.update(wq(t), wq(t), h, q_of(t), q_of(t))
        bv = ev.update(wq(t), wq(t), h)
    want = r * q_of(t)
    assert bp[0] == pytest.approx(want, abs=1e-12)
    assert abs(bv[0] - want) > 1e-8  # the trapezoid's error of a curved speed over 5 ms steps


def test_no_time_passed_integrates_nothing():
    e = EstimatorOdometry(ROBOT, DT, 0.0, 0.0, 0.0, 10.0, 10.0, 0.0, 0.0)
    assert e.update(10.0, 10.0, 0.0, 5.0, 5.0) == (0.0, 0.0, 0.0)
    x, _, _ = e.update(10.0, 10.0, DT, 0.01, 0.01)
    assert x == pytest.approx(r * 0.01, abs=1e-15)


# -- the link config and the run ---------------------------------------------------------------

@pytest.mark.parametrize("profile, sections, want", [
    ("odrive", {}, "position"),                     # Pos_Estimate in every encoder frame
    ("odrive", {"pose": {"odometry_input": "velocity"}}, "velocity"),
    ("cia402", {}, "velocity"),                     # shipped: no TPDO2
    ("cia402", {"cia402": {"position": True}}, "position"),
    ("cia402", {"cia402": {"position": True}, "pose": {"odometry_input": "velocity"}}, "velocity"),
])
def test_the_odometry_input_is_chosen_stated_and_tracks_like_the_reference(tmp_path, profile,
                                                                           sections, want):
    pose = {"source": "odometry", **sections.pop("pose", {})}
    link = make_link(tmp_path, profile, sections={"pose": pose, **sections})
    d = link.describe()
    assert d["pose_source"] == "odometry" and d["odometry_input"] == want
    assert "PoseEstimator" in d["pose_estimator"]
    faults = [FaultSpec("tau_right", "bias", 0.3, 1.0, value=0.4)]
    res = run(link, faults=faults)
    ref = run(ReferencePlantLink(ROBOT, INITIAL, DT), faults=faults)
    assert res.completed
    assert res.metrics["rmse_position_m"] == pytest.approx(ref.metrics["rmse_position_m"], rel=5e-3)


def test_cia402_positions_are_unwrapped_across_the_int32_wrap(tmp_path):
    """Drives whose 0x6064 starts 0.001 motor turn below 2^31 increments: the left wheel
    (direction +1, rolling forward) wraps to -2^31 within the first cycles; the odometry
    sums the steps modulo 2^32 and the run tracks as the reference does (a jump of 2^32
    increments, 3.3e4 wheel turns, would throw it off by kilometres)."""
    counts = 2 ** 17  # the shipped EDS's 0x608F encoder increments per motor turn
    start = (2 ** 31 - 131) / counts
    link = make_link(tmp_path, "cia402", sections={"pose": {"source": "odometry"},
                                                   "cia402": {"position": True},
                                                   "sim": {"position_start_turns": start}})
    assert link.profile.odometry_input == "position"
    faults = [FaultSpec("tau_right", "bias", 0.3, 1.0, value=0.4)]
    res = run(link, faults=faults)
    ref = run(ReferencePlantLink(ROBOT, INITIAL, DT), faults=faults)
    assert res.completed
    prof = link.profile
    assert prof.position_raw[0] < 0 < prof._pos_sum[0], (prof.position_raw, prof._pos_sum)
    assert res.metrics["rmse_position_m"] == pytest.approx(ref.metrics["rmse_position_m"], rel=5e-3)


@pytest.mark.parametrize("profile, body, want", [
    ("odrive", 'source = "odometry"\nodometry_input = "gps"',
     "pose.odometry_input: must be one of auto, velocity, position, got 'gps'"),
    ("cia402", 'source = "odometry"\nodometry_input = "position"',
     "pose.odometry_input: 'position' needs the drives' position every cycle: set "
     "cia402.position = true (0x6064 in TPDO2), got cia402.position = false"),
    ("odrive", 'source = "can"\nodometry_input = "velocity"',
     "pose.odometry_input: only for pose.source = \"odometry\""),
    ("odrive", 'source = "odometry"\nodometry_input = 1',
     "pose.odometry_input: expected a non-empty string, got 1"),
])
def test_a_bad_odometry_input_names_the_field_the_value_and_what_was_expected(tmp_path, profile,
                                                                              body, want):
    f = link_config(tmp_path, profile, pose={"source": None, "odometry_input": None})
    text = f.read_text(encoding="utf-8").replace("[pose]\n", f"[pose]\n{body}\n")
    f.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_settings(f)
    assert want in str(ei.value), str(ei.value)


def test_a_bad_simulated_start_position_is_named(tmp_path):
    f = link_config(tmp_path, "cia402", sim={"position_start_turns": "far"})
    with pytest.raises(ConfigError, match="sim.position_start_turns"):
        load_settings(f)


@pytest.mark.parametrize("profile, sections, want", [
    ("odrive", {}, "from the drives' positions (pose.odometry_input = auto)"),
    ("cia402", {}, "from the drives' velocities (pose.odometry_input = auto)"),
    ("cia402", {"cia402": {"position": True}}, "from the drives' positions (pose.odometry_input = auto)"),
])
def test_validate_states_what_odometry_will_integrate(tmp_path, profile, sections, want):
    from conftest import run_cli
    f = link_config(tmp_path, profile, pose={"source": "odometry"}, **sections)
    code, out, err = run_cli("validate", str(f))
    assert code == 0, err
    assert f"pose from odometry on the state estimator, {want}" in out, out
