"""The motion probe: a plant mapping checked against the plant's own motion at start.

Before a run uses a single measurement, :class:`~.link.FmuLink` drives the freshly
initialized FMU open loop for ``2 * PHASE_STEPS`` steps of 1 ms (turning on the spot,
then driving ahead while it still turns), resets it and initializes it again. Three independent accounts of the
motion must then agree:

- the **pose** (x, y, heading) differentiated: heading rate, position rate;
- the **body velocities** the mapping gives (v, omega, or the wheel speeds through the
  robot file's r and R);
- the **commands** integrated through the robot file's rigid body (eq. 9: v' = S/(r m),
  omega' = R D/(r I), S and D the torque sum and difference), loosely: a plant of another
  make may have friction or motor lag, so this account only has to agree within a factor
  ``NOMINAL`` and in sign.

Heading rate against omega and position rate against v along the heading are kinematics,
exact for any plant without slip: they must agree within ``tolerance`` (2 %). Where two
accounts disagree, the third says which one is wrong, and the ratio says how: a known
factor (degrees for radians, mm for m, rpm for rad/s, the track for the half-track, a
sign) is named with the mapping field and the scale that fixes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

#: steps per probe phase, and the probe's accelerations (what the robot file's rigid body
#: gives for the probe torques): turning on the spot, then driving ahead
PHASE_STEPS = 40
PROBE_ACCEL_MPS2 = 1.0
PROBE_YAW_ACCEL_RADPS2 = 60.0
#: the commands' account agrees within this factor (friction, motor lag, a payload)
NOMINAL = 3.0
#: the default kinematic tolerance (relative); ``[checks] tolerance`` in a mapping
TOLERANCE = 0.02
#: the share of the forward speed a position axis must see to be checked
EXCITED = 0.02

_D2R = math.pi / 180.0
_RPM = 2.0 * math.pi / 60.0
#: (factor, what it looks like): ours = factor x what it should be
_FACTORS = (
    (1.0 / _D2R, "degrees taken for radians"), (_D2R, "radians taken for degrees"),
    (1000.0, "milli-units taken for units (mm for m, mm/s for m/s, mN.m for N.m)"),
    (1e-3, "units taken for milli-units (m for mm, N.m for mN.m)"),
    (1.0 / _RPM, "rpm taken for rad/s"), (_RPM, "rad/s taken for rpm"),
    (2.0, "the half-track taken for the track (or a factor 2)"),
    (0.5, "the track taken for the half-track (or a factor 1/2)"),
)


def probe_torques(robot) -> list[tuple[float, float]]:
    """The probe's (tau_left, tau_right) [N m] per step, from the robot file."""
    r, R, m, I = robot.wheel_radius_m, robot.half_track_m, robot.mass_kg, robot.inertia_kgm2
    tv = 0.5 * PROBE_ACCEL_MPS2 * r * m            # S = 2 tv: v' = PROBE_ACCEL_MPS2
    tw = 0.5 * PROBE_YAW_ACCEL_RADPS2 * r * I / R  # D = 2 tw: omega' = PROBE_YAW_ACCEL
    return [(tw, -tw)] * PHASE_STEPS + [(tv, tv)] * PHASE_STEPS


def known_factor(f: float, rel: float = 0.03) -> str | None:
    """What a ratio ``f`` (ours / what it should be) looks like, if it is a known factor."""
    if abs(f + 1.0) <= rel:
        return "a flipped sign (a mirrored motor or encoder, or an angle counted clockwise)"
    for k, what in _FACTORS:
        if abs(abs(f) / k - 1.0) <= rel:
            return what if f > 0 else f"a flipped sign and {what}"
    return None


def _ratio(a: Sequence[float], b: Sequence[float]) -> float | None:
    """Least-squares slope of ``a`` on ``b`` (None: ``b`` has no excitation)."""
    den = sum(y * y for y in b)
    if not den > 0.0:
        return None
    return sum(x * y for x, y in zip(a, b)) / den


def _rms(a: Sequence[float]) -> float:
    return math.sqrt(sum(x * x for x in a) / max(1, len(a)))


def _nominal(a: float | None) -> bool:
    return a is not None and 1.0 / NOMINAL < a < NOMINAL


@dataclass(frozen=True)
class Fields:
    """What the mapping says about each signal (for the diagnosis)."""

    measured: dict[str, float]      # mapped measurement -> its scale
    commands: dict[str, float]      # tau_left_nm / tau_right_nm -> scale
    track_param: str | None = None  # the parameter set from robot.half_track_m
    mass_param: str | None = None
    inertia_param: str | None = None

    def source(self, pair: str) -> str:
        """The mapping field(s) that give omega (``pair = "omega"``) or v."""
        k = "omega_radps" if pair == "omega" else "v_mps"
        if k in self.measured:
            return f"measurements.{k}"
        return "measurements.wheel_left_radps and wheel_right_radps (" + pair + " is derived from them)"

    def fix(self, key: str, f: float) -> str:
        s = self.measured.get(key)
        return "" if s is None else f"; fix: scale = {s / f:.6g} (now {s:g})"


def diagnose(samples: Sequence, torques: Sequence[tuple[float, float]], robot, dt_s: float,
             fields: Fields, tolerance: float = TOLERANCE) -> list[str]:
    """Every disagreement between the pose, the body velocities and the commands over the
    probe; ``samples`` are the N + 1 measurements (the first before any step)."""
    r, R, m, I = robot.wheel_radius_m, robot.half_track_m, robot.mass_kg, robot.inertia_kgm2
    wp, wm, wmod, vx, vy, vmx, vmy, vmod, vm = [], [], [], [], [], [], [], [], []
    ax, ay = [], []
    v_mod, w_mod = samples[0].v_mps, samples[0].omega_radps
    v_end_a = w_a = None
    wl, wr, wlb, wrb = [], [], [], []
    for k in range(1, len(samples)):
        a, b = samples[k - 1], samples[k]
        tl, tr = torques[k - 1]
        dv, dw = (tl + tr) / (r * m) * dt_s, R * (tl - tr) / (r * I) * dt_s
        vmid, wmid = v_mod + 0.5 * dv, w_mod + 0.5 * dw
        v_mod, w_mod = v_mod + dv, w_mod + dw
        dth = math.remainder(b.theta_rad - a.theta_rad, 2.0 * math.pi)
        th = a.theta_rad + 0.5 * dth
        v_bar, w_bar = 0.5 * (a.v_mps + b.v_mps), 0.5 * (a.omega_radps + b.omega_radps)
        wp.append(dth / dt_s); wm.append(w_bar); wmod.append(wmid)
        c, s = math.cos(th), math.sin(th)
        ax.append((b.x_m - a.x_m) / dt_s); ay.append((b.y_m - a.y_m) / dt_s)
        vx.append(v_bar * c); vy.append(v_bar * s); vmx.append(vmid * c); vmy.append(vmid * s)
        vm.append(v_bar); vmod.append(vmid)
        wl.append(b.wheel_left_radps); wr.append(b.wheel_right_radps)
        wlb.append((b.v_mps + R * b.omega_radps) / r); wrb.append((b.v_mps - R * b.omega_radps) / r)
        if k == PHASE_STEPS:  # turning on the spot so far: omega / commanded, and any drive
            v_end_a = b.v_mps - samples[0].v_mps
            dw_mod = w_mod - samples[0].omega_radps
            w_a = (b.omega_radps - samples[0].omega_radps) / dw_mod if dw_mod else None
    out: list[str] = []
    probe = f"over a {len(torques) * dt_s:g} s open-loop probe at start"
    a_w, a_v = _ratio(wm, wmod), _ratio(vm, vmod)       # body vs commands
    a_th = _ratio(wp, wmod)                             # pose vs commands
    k_th = _ratio(wp, wm)                               # pose vs body (kinematics)
    theta_ok = k_th is not None and abs(k_th - 1.0) <= tolerance
    if not theta_ok and k_th is not None:
        k_y = _ratio(ay, vy) if _rms(vy) >= EXCITED * _rms(vm) else None
        if (abs(k_th + 1.0) <= tolerance and k_y is not None and abs(k_y - 1.0) <= tolerance
                and _nominal(a_w)):  # the heading is right, and the robot turns the other way
            out.append(f"commands.tau_left_nm / tau_right_nm and the wheel speeds: the robot turns the "
                       f"other way than commanded {probe}, while the wheel speeds say it turns as "
                       "commanded: looks like the plant's wheel convention is the usual one (right wheel "
                       "faster turns left) and both are mapped as ours; fix: map tau_left_nm and "
                       "wheel_left_radps to the plant's right wheel, and the right ones to its left")
        elif _nominal(a_w) and not _nominal(a_th):
            what = known_factor(k_th)
            out.append(f"measurements.theta_rad: the heading turns {k_th:.6g} x as fast as "
                       f"{fields.source('omega')} says (and as the commands give) {probe}"
                       + (f": looks like {what}" if what else "") + fields.fix("theta_rad", k_th))
        elif _nominal(a_th) and not _nominal(a_w) or (_nominal(a_th) and _nominal(a_w)
                                                      and abs(math.log(abs(a_w))) > abs(math.log(abs(a_th)))):
            f = 1.0 / k_th
            what = known_factor(f)
            src = fields.source("omega")
            fix = fields.fix("omega_radps", f)
            if "omega_radps" not in fields.measured and what is not None and abs(abs(f) - 1.0) > 0.1:
                fix = (f"; fix: the wheel scales divided by {f:.6g}" if fields.track_param is None
                       or abs(abs(f) - 2.0) > 0.06 and abs(abs(f) - 0.5) > 0.03 else
                       f"; check parameters.{fields.track_param} (set from robot.half_track_m: "
                       "the separation of the wheels is 2 R)")
            elif "omega_radps" not in fields.measured and f < 0:
                fix = ("; fix: swap wheel_left_radps and wheel_right_radps (the paper's left wheel "
                       "is the usual right one), or negate the scale of a mirrored one")
            out.append(f"{src}: omega is {f:.6g} x the heading rate {probe}"
                       + (f": looks like {what}" if what else "") + fix)
        else:
            out.append(f"measurements.theta_rad and {fields.source('omega')} disagree {probe}: "
                       f"heading rate = {k_th:.6g} x omega, and neither follows the commands "
                       f"(heading rate / commanded = {a_th!r}, omega / commanded = {a_w!r})")
    if theta_ok:
        for key, pos, body, mod in (("x_m", ax, vx, vmx), ("y_m", ay, vy, vmy)):
            if _rms(body) < EXCITED * _rms(vm):
                continue  # this axis barely moved along the probe's heading
            k_p, a_p = _ratio(pos, body), _ratio(pos, mod)
            # against the forward speed, not this axis's share of it: an integrator's absolute
            # tolerance on a small displacement is no mapping error
            miss = _rms([p - q for p, q in zip(pos, body)])
            if k_p is None or abs(k_p - 1.0) <= tolerance or miss <= tolerance * _rms(vm):
                continue
            if _nominal(a_v) and not _nominal(a_p):
                what = known_factor(k_p)
                out.append(f"measurements.{key}: the position moves {k_p:.6g} x as fast as "
                           f"{fields.source('v')} says {probe}" + (f": looks like {what}" if what else "")
                           + fields.fix(key, k_p))
            else:
                f = 1.0 / k_p
                what = known_factor(f)
                out.append(f"{fields.source('v')}: v is {f:.6g} x the position's rate along the heading "
                           f"({key}) {probe}" + (f": looks like {what}" if what else "")
                           + fields.fix("v_mps", f))
                break
    if not out and "wheel_left_radps" in fields.measured and "v_mps" in fields.measured:
        out += _wheels(wl, wr, wlb, wrb, fields, tolerance, probe)
    if not out:  # pose and body agree: do both follow the commands?
        out += _commands(a_v, a_w, w_a, v_end_a, fields, probe)
    return out


def _wheels(wl, wr, wlb, wrb, fields: Fields, tolerance: float, probe: str) -> list[str]:
    """Both pairs mapped: each wheel speed against the one v and omega give."""
    coefs = {}
    for key, meas in (("wheel_left_radps", wl), ("wheel_right_radps", wr)):
        # least squares of the measured wheel on the two wheels v and omega give
        saa, sbb, sab = sum(a * a for a in wlb), sum(b * b for b in wrb), sum(a * b for a, b in zip(wlb, wrb))
        sya, syb = sum(y * a for y, a in zip(meas, wlb)), sum(y * b for y, b in zip(meas, wrb))
        det = saa * sbb - sab * sab
        if not det > 1e-12 * saa * sbb:
            return []
        coefs[key] = ((sya * sbb - syb * sab) / det, (syb * saa - sya * sab) / det)
    (ll, lr), (rl, rr) = coefs["wheel_left_radps"], coefs["wheel_right_radps"]
    if abs(lr) > abs(ll) and abs(rl) > abs(rr):
        return [f"measurements.wheel_left_radps and wheel_right_radps: swapped wheels {probe} (the left "
                f"wheel speed is {lr:.4g} x the right wheel's that v and omega give, the right {rl:.4g} x "
                "the left's); fix: swap them (the paper's left wheel is the usual right one)"]
    out = []
    for key, own, other in (("wheel_left_radps", ll, lr), ("wheel_right_radps", rr, rl)):
        if abs(own - 1.0) <= tolerance and abs(other) <= tolerance:
            continue
        what = known_factor(own)
        out.append(f"measurements.{key}: {own:.6g} x the wheel speed v_mps and omega_radps give "
                   f"(robot.wheel_radius_m, robot.half_track_m) {probe}"
                   + (f": looks like {what}" if what else "") + fields.fix(key, own))
    return out


def _commands(a_v, a_w, w_a, v_end_a, fields: Fields, probe: str) -> list[str]:
    if a_v is None or a_w is None or (_nominal(a_v) and _nominal(a_w)):
        return []
    cmd = "commands.tau_left_nm / tau_right_nm"
    if w_a is not None and abs(w_a) < 1.0 / NOMINAL and v_end_a:
        side = "tau_left_nm" if v_end_a < 0 else "tau_right_nm"
        return [f"commands.{side}: opposite torques drive the robot instead of turning it on the spot "
                f"{probe} (v = {v_end_a:.4g} m/s, omega / commanded = {w_a:.3g}): looks like a "
                f"mirrored motor; fix: negate commands.{side}'s scale (now {fields.commands[side]:g})"]
    if _nominal(a_v) and a_w < -1.0 / NOMINAL:
        return [f"{cmd}: a left-minus-right torque yaws the robot the wrong way {probe} (omega / "
                f"commanded = {a_w:.3g}): looks like swapped wheels (the plant's convention is the usual "
                f"one, right wheel faster turns left); fix: map tau_left_nm to the other motor and "
                f"tau_right_nm to the other, and the wheel speeds likewise"]
    if a_v < -1.0 / NOMINAL and a_w < -1.0 / NOMINAL:
        return [f"{cmd}: both torques drive the robot backwards {probe} (v / commanded = {a_v:.3g}): "
                "looks like flipped signs; fix: negate both commands' scales"]
    what_v, what_w = known_factor(a_v), known_factor(a_w)
    if abs(a_v / a_w - 1.0) < 0.2:
        return [f"{cmd}: the robot accelerates {a_v:.4g} x as much as the robot file's mass and inertia "
                f"give for the commanded torques {probe}" + (f": looks like {what_v}" if what_v else "")
                + f"; fix: divide both commands' scales by {a_v:.6g}"]
    out = []
    if not _nominal(a_v):
        p = f"parameters.{fields.mass_param}" if fields.mass_param else "the plant's mass"
        out.append(f"{p}: the plant accelerates {a_v:.4g} x as much as robot.mass_kg gives {probe}"
                   + (f": looks like {what_v}" if what_v else ""))
    if not _nominal(a_w):
        p = f"parameters.{fields.inertia_param}" if fields.inertia_param else "the plant's inertia"
        out.append(f"{p}: the plant's yaw accelerates {a_w:.4g} x as much as robot.inertia_kgm2 "
                   f"gives {probe}" + (f": looks like {what_w}" if what_w else ""))
    return out


def probe_link(link) -> list[str]:
    """Drive a started :class:`~.link.FmuLink` open loop and check its mapping against the
    motion (the caller resets the FMU afterwards)."""
    mp = link.mapping
    step = mp.communication_step_s
    dt = 1e-3 if step is None else step * max(1, round(1e-3 / step))
    torques = probe_torques(link.robot)
    samples = [link._read(0.0)]
    for tl, tr in torques:
        samples.append(link.exchange(tl, tr, dt))
    refs = {p.ref: k for k, p in mp.parameters.items() if p.ref is not None}
    fields = Fields({k: s.scale for k, s in mp.measurements.items()},
                    {k: s.scale for k, s in mp.commands.items()},
                    refs.get("robot.half_track_m"), refs.get("robot.mass_kg"),
                    refs.get("robot.inertia_kgm2"))
    return diagnose(samples, torques, link.robot, dt, fields, mp.probe_tolerance)


def check_initial(link, m) -> None:
    """Refuse to run from a pose the FMU was not given (an unmapped initial.* field)."""
    from wmr_hil.exceptions import LinkConfigError

    ini = link.initial
    for k in ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps"):
        want, got = getattr(ini, k), getattr(m, k)
        err = abs(got - want)
        if k == "theta_rad":
            err = abs(math.remainder(got - want, 2 * math.pi))
        if err > 1e-9 * (1.0 + abs(want)):
            raise LinkConfigError(
                f"{link.mapping.source}: initial.{k} = {want!r} but FMU '{link.fmu_file.name}' starts at "
                f"{k} = {got!r}; map the FMU parameter that sets it to \"initial.{k}\" in [parameters]")


def probe_at_start(link) -> None:
    """Instantiate and initialize ``link``'s FMU, probe it, leave it at zero torque (and
    initialized) for start() to reset; raise FmuMappingError (exit 2) naming every field
    that disagrees."""
    from wmr_hil.exceptions import LinkInitializationError, PlantError

    from .mapping import FmuMappingError

    from wmr_hil.exceptions import BadInputError

    try:
        link._instantiate()
        link._initialize()
    except BadInputError:
        raise
    except (LinkInitializationError, PlantError):
        return  # not the probe's to judge: start() meets (and reports) it again
    problems = probe_link(link)
    link.command_zero()  # and left initialized: a release terminates it first, start() resets it
    if problems:
        raise FmuMappingError(problems, source=link.mapping.source)
    link._probed_for = (repr(link.robot), repr(link.initial))
