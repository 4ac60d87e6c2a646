"""Feedforward + PD tracking of an offline plan (paper IV-B, Fig. 12), and the plan format.

The paper runs its planned swing on the real robot as a feedforward signal (the planned
motor torques) plus a PD controller on the planned joint angles and speeds "to guarantee
the global stability". Per joint i, at time t::

    tau_i = sat_i(tau_ff,i(t) + Kp_i (theta_ref,i(t) - theta_i) + Kd_i (dtheta_ref,i(t) - dtheta_i))

with sat_i the clip to +-tau_i_max.

Interpolation between the plan's samples t_k (a plan is sampled at the planner's macro step;
a master stepping at the same grid evaluates the law exactly at the samples, and every
choice below then returns the samples themselves):

* tau_ff: the sample at or before t (zero-order hold). The plan's torques are what the
  model's plant applied, each held over [t_k, t_k+1) by the planner's own co-simulation, so
  the hold is the plan's torque signal exactly; any interpolation would smear the switches
  (saturation edges, the impact switch) over a step.
* theta_ref: cubic Hermite on (theta_k, dtheta_k), (theta_k+1, dtheta_k+1). It uses the
  speeds the plan carries, is C1 and third-order accurate, and keeps the reference angle
  consistent with the reference speed (a linear angle would have the wrong slope inside a
  step).
* dtheta_ref: linear between the samples (the plan has no accelerations to do better
  consistently).

Before the plan's first sample the first sample is held; from the last sample on, the law
holds the final posture: theta_ref = the last angles, dtheta_ref = 0, tau_ff = the last
torques (for a plan that ends settled, the model's holding torque at the finish).
Times within :data:`T_SNAP` of a sample count as that sample (the FMU's time is
t_(k-1) + h, the plan's t0 + k h: they differ by round-off).

Plan file (``golfrig plan``; written by :mod:`rigs.plan.plan_file`, read here so that the
tracking FMU, which bundles only ``fmu_src``, reads it with the same code). UTF-8 text::

    # golfrig plan
    # format_version = 1
    # <key> = <value> [<unit>]        zero or more header lines: generator, scenario, model
    time [s],tau1 [N.m],tau2 [N.m],theta1 [rad],theta2 [rad],dtheta1 [rad/s],dtheta2 [rad/s]
    0.0,-0.25,...                     one line per sample, floats as Python repr (exact)

Rules checked by :func:`parse_plan` (a :class:`PlanError` names the line): the first line is
the magic, a ``format_version`` header equal to :data:`PLAN_FORMAT_VERSION`, header lines
``key = value`` with an optional ``[unit]``, the column line exactly as above (names *and*
units), at least 2 data lines of 7 finite numbers, strictly increasing time. Blank lines are
allowed only at the end.

All functions are pure, on floats, with ``math`` and ``bisect`` only (the hot path of the
tracking FMU).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import namedtuple

from fmu_src.model.control import pseudo_energy
from fmu_src.model.dynamics import mass_matrix
from fmu_src.model.kinematics import pseudo_link
from fmu_src.model.signals import CONTROLLER_OUTPUTS, Signal

PLAN_MAGIC = "# golfrig plan"
PLAN_FORMAT_VERSION = 1
#: (column, unit) of a plan file, in file order.
PLAN_COLUMNS = (("time", "s"), ("tau1", "N.m"), ("tau2", "N.m"), ("theta1", "rad"),
                ("theta2", "rad"), ("dtheta1", "rad/s"), ("dtheta2", "rad/s"))
PLAN_HEADER_LINE = ",".join(f"{n} [{u}]" for n, u in PLAN_COLUMNS)
#: Name of the default plan inside the tracking FMU's resources.
PLAN_RESOURCE = "golfrig_plan.csv"
#: [s] a time this close to a plan sample is that sample (round-off of t_(k-1) + h).
T_SNAP = 1e-9
#: The default tuning rule (:func:`pd_gains`): per-joint natural frequency [rad/s] and
#: damping ratio [1] of the tracking-error dynamics. 30 rad/s keeps the loop an order of
#: magnitude below the 1 ms sampling and the 2 ms motor lag of the experiment's robot
#: (w (h/2 + T_m) = 0.075 rad of phase; rigs.verify.tracking_stability checks the sampled loop),
#: yet stiff enough that 0.5 N.m of static friction moves the shoulder's rest by 1.4 mrad.
BANDWIDTH = 30.0
ZETA = 1.0
#: Bound on a plan's size (lines): a 600 s plan at 1 ms has 600,001.
PLAN_MAX_ROWS = 1_000_000

Plan = namedtuple("Plan", "t tau1 tau2 th1 th2 dth1 dth2 header")
Plan.__doc__ = """An offline plan: tuples of floats per column (time [s], tau1, tau2 [N.m],
th1, th2 [rad], dth1, dth2 [rad/s]) and ``header``, a tuple of ``(key, value, unit)``
strings from the file's header block."""

Reference = namedtuple("Reference", "th1 th2 dth1 dth2 tau1_ff tau2_ff")
Reference.__doc__ = """The plan at one instant: reference angles [rad], speeds [rad/s] and
feedforward torques [N.m]."""

TrackingOutput = namedtuple(
    "TrackingOutput",
    "tau1 tau2 tau1_ff tau2_ff tau1_pd tau2_pd theta1_ref theta2_ref dtheta1_ref "
    "dtheta2_ref saturated tau2_over")
TrackingOutput.__doc__ = """Result of :func:`tracking_law`: commands after the limit
(tau1, tau2 [N.m]), their feedforward and PD parts, the reference, whether a limit clipped
(saturated), and what the wrist limit removed (tau2_over [N.m])."""


#: Outputs of the tracking FMU: the energy controller's contract (so the master, the vendor
#: mapping and the HIL stub take it unchanged; theta, dtheta, E, E_star, phase,
#: comp_active and tau2_over reinterpreted as :data:`CONTRACT_MEANING` says), then its own.
TRACKING_OUTPUTS = CONTROLLER_OUTPUTS + (
    Signal("tau1_ff", "Real", "N.m", "shoulder feedforward torque of the plan"),
    Signal("tau2_ff", "Real", "N.m", "wrist feedforward torque of the plan"),
    Signal("tau1_pd", "Real", "N.m", "shoulder PD torque (before the limit)"),
    Signal("tau2_pd", "Real", "N.m", "wrist PD torque (before the limit)"),
    Signal("theta1_ref", "Real", "rad", "shoulder reference angle"),
    Signal("theta2_ref", "Real", "rad", "wrist reference angle"),
    Signal("dtheta1_ref", "Real", "rad/s", "shoulder reference speed"),
    Signal("dtheta2_ref", "Real", "rad/s", "wrist reference speed"),
)
#: What the energy controller's outputs mean on the tracking FMU.
CONTRACT_MEANING = {
    "theta": "pseudo-link angle (5) of the measured state",
    "dtheta": "pseudo-link speed (5) of the measured state",
    "E": "pseudo energy (14) of the measured state",
    "E_star": "pseudo energy (14) of the reference state",
    "phase": "0 before the plan's impact time, 1 from it on",
    "comp_active": "a command limit clipped the PD + feedforward sum",
    "tau2_over": "wrist torque the limit removed",
}


class PlanError(ValueError):
    """A plan that cannot be used; ``line`` is the 1-based line number (0: the whole file)."""

    def __init__(self, source: str, line: int, msg: str):
        self.source, self.line = source, line
        where = f"{source} line {line}" if line else source
        super().__init__(f"{where}: {msg}")


# ------------------------------------------------------------------------------ the format
def parse_plan(text: str, source: str = "plan") -> Plan:
    """Read and check a plan file's text (see the module docstring); raise
    :class:`PlanError` naming the line of the first problem."""
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines or lines[0].strip() != PLAN_MAGIC:
        got = lines[0][:60] if lines else "an empty file"
        raise PlanError(source, 1, f"expected the first line {PLAN_MAGIC!r}, got {got!r}: "
                                   f"not a golfrig plan")
    header, where, i = [], {}, 1
    while i < len(lines) and lines[i].startswith("#"):
        body = lines[i][1:].strip()
        key, sep, rest = body.partition("=")
        if not sep or not key.strip():
            raise PlanError(source, i + 1, f"header line {lines[i][:80]!r} is not "
                                           f"'# key = value [unit]'")
        rest = rest.strip()
        unit = ""
        if rest.endswith("]") and " [" in rest:
            rest, unit = rest[:-1].rsplit(" [", 1)
        header.append((key.strip(), rest.strip(), unit))
        where.setdefault(key.strip(), (i + 1, rest.strip()))
        i += 1
    if "format_version" not in where:
        raise PlanError(source, i + 1, "no '# format_version = ...' header line before the "
                                       "column line")
    n_v, version = where["format_version"]
    if version != str(PLAN_FORMAT_VERSION):
        raise PlanError(source, n_v, f"format_version = {version!r}; this reader supports "
                                     f"{PLAN_FORMAT_VERSION}")
    if i >= len(lines):
        raise PlanError(source, i + 1, f"missing the column line {PLAN_HEADER_LINE!r}")
    _check_columns(lines[i], source, i + 1)
    data = lines[i + 1:]
    if len(data) < 2:
        raise PlanError(source, i + 2, f"{len(data)} data line(s); a plan needs at least 2")
    if len(data) > PLAN_MAX_ROWS:
        raise PlanError(source, i + 2, f"{len(data)} data lines; at most {PLAN_MAX_ROWS}")
    cols = [[] for _ in PLAN_COLUMNS]
    t_prev = -math.inf
    for n, line in enumerate(data, i + 2):
        fields = line.split(",")
        if len(fields) != len(PLAN_COLUMNS):
            raise PlanError(source, n, f"{len(fields)} fields, expected {len(PLAN_COLUMNS)} "
                                       f"({PLAN_HEADER_LINE})")
        for (name, unit), col, f in zip(PLAN_COLUMNS, cols, fields):
            try:
                v = float(f)
            except ValueError:
                raise PlanError(source, n, f"{name} = {f.strip()[:40]!r} is not a number"
                                ) from None
            if not math.isfinite(v):
                raise PlanError(source, n, f"{name} = {v!r} {unit} is not finite (allowed "
                                           f"range (-inf, inf) {unit})")
            col.append(v)
        t = cols[0][-1]
        if not t > t_prev:
            raise PlanError(source, n, f"time = {t!r} s is not after the previous line's "
                                       f"{t_prev!r} s: time must increase strictly")
        t_prev = t
    return Plan(*(tuple(c) for c in cols), tuple(header))


def _check_columns(line: str, source: str, n: int) -> None:
    got = [c.strip() for c in line.split(",")]
    if len(got) != len(PLAN_COLUMNS):
        raise PlanError(source, n, f"column line has {len(got)} columns, expected "
                                   f"{PLAN_HEADER_LINE!r}")
    for c, (name, unit) in zip(got, PLAN_COLUMNS):
        cname, _, cunit = c.partition(" [")
        if cname != name:
            raise PlanError(source, n, f"column {c!r} where {name} [{unit}] is expected")
        if not cunit.endswith("]"):
            raise PlanError(source, n, f"column {name} has no unit; expected "
                                       f"'{name} [{unit}]'")
        if cunit[:-1] != unit:
            raise PlanError(source, n, f"column {name} is in {'[' + cunit!r} (quoted: the "
                                       f"file's own text); the format requires [{unit}]")


def format_plan(plan: Plan) -> str:
    """The file text of ``plan`` (floats as repr: the round trip is exact)."""
    head = [PLAN_MAGIC, f"# format_version = {PLAN_FORMAT_VERSION}"]
    for key, value, unit in plan.header:
        if key == "format_version":
            continue
        head.append(f"# {key} = {value}" + (f" [{unit}]" if unit else ""))
    head.append(PLAN_HEADER_LINE)
    cols = (plan.t, plan.tau1, plan.tau2, plan.th1, plan.th2, plan.dth1, plan.dth2)
    body = [",".join(map(repr, row)) for row in zip(*cols)]
    return "\n".join(head + body) + "\n"


# ------------------------------------------------------------------------------ the law
def reference(plan: Plan, t: float) -> Reference:
    """The plan at time ``t`` [s], interpolated as the module docstring says."""
    ts = plan.t
    k = bisect_right(ts, t + T_SNAP) - 1
    if k < 0:
        return Reference(plan.th1[0], plan.th2[0], plan.dth1[0], plan.dth2[0],
                         plan.tau1[0], plan.tau2[0])
    if k >= len(ts) - 1:  # at or after the last sample: hold the final posture
        return Reference(plan.th1[-1], plan.th2[-1], 0.0, 0.0, plan.tau1[-1], plan.tau2[-1])
    dt = ts[k + 1] - ts[k]
    s = (t - ts[k]) / dt
    if s <= T_SNAP / dt:  # on the sample (within round-off)
        return Reference(plan.th1[k], plan.th2[k], plan.dth1[k], plan.dth2[k],
                         plan.tau1[k], plan.tau2[k])
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    th1 = (h00 * plan.th1[k] + h10 * dt * plan.dth1[k] + h01 * plan.th1[k + 1]
           + h11 * dt * plan.dth1[k + 1])
    th2 = (h00 * plan.th2[k] + h10 * dt * plan.dth2[k] + h01 * plan.th2[k + 1]
           + h11 * dt * plan.dth2[k + 1])
    w1 = plan.dth1[k] + s * (plan.dth1[k + 1] - plan.dth1[k])
    w2 = plan.dth2[k] + s * (plan.dth2[k + 1] - plan.dth2[k])
    return Reference(th1, th2, w1, w2, plan.tau1[k], plan.tau2[k])


def tracking_law(t: float, th1: float, th2: float, dth1: float, dth2: float, plan: Plan,
                 g) -> TrackingOutput:
    """Feedforward + PD torque commands at time ``t`` [s] for the measured joint state.

    Parameters
    ----------
    t : float [s]                   time of the measurement
    th1, th2 : float [rad]          measured angles; dth1, dth2 : float [rad/s] speeds
    plan : Plan                     the offline plan
    g : TrackingParams              Kp1, Kd1, Kp2, Kd2 and the limits tau1_max, tau2_max
    """
    r = reference(plan, t)
    pd1 = g.Kp1 * (r.th1 - th1) + g.Kd1 * (r.dth1 - dth1)
    pd2 = g.Kp2 * (r.th2 - th2) + g.Kd2 * (r.dth2 - dth2)
    u1, u2 = r.tau1_ff + pd1, r.tau2_ff + pd2
    tau1 = min(max(u1, -g.tau1_max), g.tau1_max)
    tau2 = min(max(u2, -g.tau2_max), g.tau2_max)
    return TrackingOutput(tau1, tau2, r.tau1_ff, r.tau2_ff, pd1, pd2, r.th1, r.th2, r.dth1,
                          r.dth2, tau1 != u1 or tau2 != u2, u2 - tau2)


def diagnostics(th1: float, th2: float, dth1: float, dth2: float, ref_th1: float,
                ref_th2: float, ref_dth1: float, ref_dth2: float, omega: float, pm):
    """``(theta, dtheta, E, E_ref)``: the pseudo link (5) of the measured state and the
    pseudo energies (14) of the measured and the reference state [rad, rad/s, rad2/s2]."""
    theta, dtheta = pseudo_link(th1, th2, dth1, dth2, pm)
    th_r, w_r = pseudo_link(ref_th1, ref_th2, ref_dth1, ref_dth2, pm)
    return (theta, dtheta, pseudo_energy(theta, dtheta, th2, omega, pm),
            pseudo_energy(th_r, w_r, ref_th2, omega, pm))


# ------------------------------------------------------------------------------ tuning rule
def pd_gains(th2_finish: float, pm, bandwidth: float, zeta: float) -> tuple[float, ...]:
    """Default PD gains ``(Kp1, Kd1, Kp2, Kd2)`` from the model: each joint, taken alone
    with the inertia M_ii of the finish posture (wrist angle ``th2_finish`` [rad]), gets the
    error dynamics M_ii e'' + Kd_i e' + Kp_i e = 0 with natural frequency ``bandwidth``
    [rad/s] and damping ratio ``zeta`` [1]: Kp_i = M_ii w^2, Kd_i = 2 zeta M_ii w."""
    m11, _, m22 = mass_matrix(th2_finish, pm)
    w = bandwidth
    return m11 * w * w, 2.0 * zeta * m11 * w, m22 * w * w, 2.0 * zeta * m22 * w


def impact_time(plan: Plan, pm) -> float:
    """Time [s] of the plan's impact: the first upward crossing of the pseudo-link angle
    through 0 after the start (linear between samples); ``inf`` if there is none."""
    prev = None
    for k, t in enumerate(plan.t):
        th = pseudo_link(plan.th1[k], plan.th2[k], plan.dth1[k], plan.dth2[k], pm)[0]
        if prev is not None and prev[1] < 0.0 <= th and t > 0.0:
            return prev[0] + (t - prev[0]) * (-prev[1]) / (th - prev[1])
        prev = (t, th)
    return math.inf
