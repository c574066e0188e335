"""The tick's fast paths against the plain code they stand in for, bit for bit.

- ``Controller.update`` with the circle's reference from ``Circle.sampler`` (its constants
  resolved once) against the same update on ``Circle.sample``; the controller's stale and
  out-of-order branches against :func:`_reference_update`, the tick written as the
  specification (the parts called one by one on named fields);
- the FMU link's ``exchange`` (unprototyped ctypes calls on arguments converted once, the
  identity mapping's measurement from one unpack) against ``exchange_prototyped`` (the
  prototyped calls, the measurement built field by field).

Whole case 1 and case 2 runs for pid, ipid and ftc, on the reference plant and on the FMU
(FMI 2.0 and 3.0): every tick's measurement, reference and controller state, and every
metric, are equal (``==``: the same arithmetic in the same order gives the same floats,
so no tolerance is needed). The stale and out-of-order branches, which the ideal sensing
of these cases never takes, are driven directly.
"""

import math
import random

import pytest

from wmr_hil.bridges.fmu.exchange import FmuExchange
from wmr_hil.control.controllers import Controller
from wmr_hil.run.runner import run_scenario
from wmr_hil.control.signals import Measurement
from wmr_hil.control.trajectories import Circle, FigureEight


def _plain_sampler(self):
    return self.sample


def _reference_update(c, m, t, dt):
    """The controller's tick as its specification: the parts (observer, outer law, inner
    loop) called one by one on the measurement's named fields and ``traj.sample``."""
    ref = c.traj.sample(t)
    c.ref = ref
    x, y, th, v, w = m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps
    dv, dw = c.dv_hat, c.dw_hat
    fresh = m.t_s > c._mt
    if fresh:
        c._mt = m.t_s
        mp = c._meas_pose
        if mp is not None and (x, y, th) == mp and (v != 0.0 or w != 0.0):
            fresh = False
        else:
            c._meas_pose = (x, y, th)
    if fresh:
        c._pose = (x, y, th)
        if c.obs is not None:
            dv, dw = c.obs.update(x, y, th, ref, v, w, t - c._obs_t if c.obs.started else dt)
            c._obs_t = t
    else:
        c.stale_ticks += 1
        px, py, pth = c._pose if c._pose is not None else (x, y, th)
        x = px + (v - dv) * math.cos(pth) * dt
        y = py + (v - dv) * math.sin(pth) * dt
        th = pth + (w - dw) * dt
        c._pose = (x, y, th)
    v_cmd, w_cmd, v_cmd_d, w_cmd_d = c.outer.update(x, y, th, ref, v - dv, w - dw)
    v_ref, w_ref = v_cmd + dv, w_cmd + dw
    tl, tr = c.inner.update(v_ref, w_ref, v_cmd_d, w_cmd_d, v, w, dt)
    c.v_cmd, c.w_cmd, c.v_ref, c.w_ref = v_cmd, w_cmd, v_ref, w_ref
    c.dv_hat, c.dw_hat = dv, dw
    c.tau_l, c.tau_r = tl, tr
    return tl, tr


def _state(c):
    inn = c.inner
    return (c.tau_l, c.tau_r, c.v_cmd, c.w_cmd, c.v_ref, c.w_ref, c.dv_hat, c.dw_hat,
            inn.F_v, inn.F_w, inn.int_v, inn.int_w, inn.a_v, inn.a_w, c.outer.e1x, c.outer.e1y,
            c.stale_ticks, c._pose) + tuple(c.ref)


class Trace:
    def __init__(self):
        self.rows = []

    def tick(self, k, t, m, ctrl, ex, ey, eth):
        self.rows.append((k, t) + tuple(m) + _state(ctrl))

    def close(self, result):
        pass


def _run(sc, controller, plant, opts):
    tr = Trace()
    res = run_scenario(sc, controller, plant, opts, telemetry=tr)
    assert res.completed, res.stop_reason
    return res, tr.rows


def _assert_same(fast, plain):
    (res_f, rows_f), (res_p, rows_p) = fast, plain
    assert len(rows_f) == len(rows_p) == res_p.ticks
    for a, b in zip(rows_f, rows_p):
        assert a == b, f"tick {b[0]}: first field that differs: " + next(
            f"#{i}: {x!r} != {y!r}" for i, (x, y) in enumerate(zip(a, b)) if x != y)
    assert res_f.metrics == res_p.metrics
    assert res_f.observer == res_p.observer


PLANTS = [("reference", None),
          pytest.param("fmu", {"plant_config": "wmr_plant_fmi2"}, marks=pytest.mark.fmu),
          pytest.param("fmu", {"plant_config": "wmr_plant_fmi3"}, marks=pytest.mark.fmu)]


@pytest.mark.slow
@pytest.mark.parametrize("plant,opts", PLANTS, ids=["reference", "fmi2", "fmi3"])
@pytest.mark.parametrize("controller", ["pid", "ipid", "ftc"])
@pytest.mark.parametrize("case", ["case1", "case2"])
def test_fast_tick_equals_plain_tick(request, monkeypatch, case, controller, plant, opts):
    sc = request.getfixturevalue(case)
    assert Circle.sampler is not Circle.sample
    assert FmuExchange.exchange is not FmuExchange.exchange_prototyped
    fast = _run(sc, controller, plant, opts)
    with monkeypatch.context() as mp:
        mp.setattr(Circle, "sampler", _plain_sampler)
        mp.setattr(FmuExchange, "exchange", FmuExchange.exchange_prototyped)
        plain = _run(sc, controller, plant, opts)
    _assert_same(fast, plain)


def _specs(case1):
    return [case1.controller(n) for n in ("pid", "ipid", "ftc")]


@pytest.mark.parametrize("traj", [Circle(radius_m=3.0, rate_radps=-0.4, phase_rad=0.7,
                                         center_x_m=1.0, center_y_m=-2.0), FigureEight()],
                         ids=["circle", "figure8"])
def test_stale_and_out_of_order_measurements_same_as_specified(case1, traj):
    """Held poses while the wheels turn, repeated and older time stamps, uneven ticks:
    the dead-reckoning and observer-hold branches, and the observer's variable step."""
    rng = random.Random(7)
    for spec in _specs(case1):
        dt = case1.dt_s
        fast, plain = Controller(spec, traj, dt), Controller(spec, traj, dt)
        x, y, th, v, w = 0.3, -0.2, 0.5, 0.0, 0.0
        t_m = 0.0
        last = None
        for k in range(3000):
            t = k * dt
            r = rng.random()
            if r < 0.05 and last is not None:
                m = last                                       # the same sample again
            elif r < 0.08 and last is not None:
                m = last._replace(t_s=last.t_s - dt)            # out of order
            elif r < 0.12 and last is not None:
                t_m = t
                m = last._replace(t_s=t, v_mps=v, omega_radps=w)  # pose held, wheels turn
            else:
                if r > 0.97:
                    continue                                   # a lost tick: uneven observer step
                t_m = t
                m = Measurement(t_m, x, y, th, v, w, 0.0, 0.0)
            last = m
            a = fast.update(m, t, dt)
            b = _reference_update(plain, m, t, dt)
            assert a == b and _state(fast) == _state(plain), (spec.name, k)
            # crude unicycle with a lossy wheel, driven by the torques
            v += (a[0] + a[1]) * 0.5 * dt - 0.001 * v
            w += (a[0] - a[1]) * 2.0 * dt - 0.001 * w
            x += 0.9 * v * math.cos(th) * dt
            y += 0.9 * v * math.sin(th) * dt
            th += 0.95 * w * dt
        assert fast.stale_ticks == plain.stale_ticks > 100


def test_circle_sampler_equals_sample():
    for traj in (Circle(), Circle(radius_m=2.5, rate_radps=-0.7, phase_rad=1.1, center_x_m=-3.0,
                                  center_y_m=0.25)):
        s = traj.sampler()
        for k in range(0, 200_000, 997):
            t = k * 1e-3
            assert s(t) == traj.sample(t) and type(s(t)) is type(traj.sample(t))
    with pytest.raises(ValueError, match="reference speed is zero"):
        Circle(radius_m=0.0).sampler()(0.0)


def _exchange_trace(cfg, initial, channels, n=1500, dt=1e-3, prototyped=False):
    from wmr_hil.bridges.fmu import FmuLink
    from wmr_hil.control.params import RobotParams
    schedule = {200: ("v_loss_frac", 0.25), 400: ("omega_loss_frac", 0.3), 600: ("delta_mass_kg", 3.0),
                650: ("delta_inertia_kgm2", -0.5), 900: ("v_loss_frac", 0.0)}
    with FmuLink(RobotParams(), initial, cfg) as link:
        ex = link.exchange_prototyped if prototyped else link.exchange
        rows = [tuple(link.start())]
        for k in range(n):
            if k in schedule and schedule[k][0] in channels:
                link.set_plant_input(*schedule[k])
            t = k * dt
            m = ex(3.0 * math.sin(2.0 * t) + 1.0, 2.0 * math.cos(3.0 * t) - 0.5 * (t > 0.7), dt)
            assert type(m) is Measurement
            rows.append(tuple(m))
    return rows


@pytest.mark.fmu
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("step", [None, 0.0005, 0.00025])
def test_fast_exchange_equals_prototyped_exchange(version, step):
    """The identity mapping, one or several doSteps per exchange, channels changing."""
    import tomllib

    from wmr_hil.control.params import InitialState
    from wmr_hil.resources import config_path
    data = tomllib.loads(config_path("plants", f"wmr_plant_fmi{version[0]}.toml").read_text())
    if step is not None:
        data["fmu"]["communication_step_s"] = step
    init = InitialState(x_m=0.4, y_m=-0.2, theta_rad=0.3, v_mps=0.1, omega_radps=-0.05)
    chans = {"v_loss_frac", "omega_loss_frac", "delta_mass_kg", "delta_inertia_kgm2"}
    fast = _exchange_trace(data, init, chans)
    assert fast == _exchange_trace(data, init, chans, prototyped=True)
    assert fast[-1][1] != fast[0][1]  # it moved


@pytest.mark.fmu
def test_fast_exchange_equals_prototyped_on_a_third_party_mapping(monkeypatch):
    """Scaled, reordered outputs (mm, deg, rpm), wheel speeds swapped: through _read."""
    from pathlib import Path

    from wmr_hil.seam.fmubuild import cached_fmu
    from wmr_hil.control.params import InitialState
    third = Path(__file__).resolve().parents[1] / "fmu_thirdparty"
    monkeypatch.setenv("WMR_HIL_ACME_FMU", str(cached_fmu(third, "3.0")))
    init = InitialState(x_m=0.4, y_m=-0.2, theta_rad=0.3)
    chans = {"delta_mass_kg", "delta_inertia_kgm2"}
    fast = _exchange_trace(third / "thirdparty.toml", init, chans)
    assert fast == _exchange_trace(third / "thirdparty.toml", init, chans, prototyped=True)
