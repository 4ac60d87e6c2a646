"""The one parameter table of golfrig.

Every physical and controller parameter is declared once here, with its unit,
description, default, bounds and source. The table drives

* the FMU variable declarations and start values (``plant_fmu/``, ``controller_fmu/``),
* the post-build ``modelDescription.xml`` units and ``min``/``max`` (``build_fmus.py``),
* validation of user input (:func:`make_params`), and
* the parameter tables in the README and ``golfrig --help``.

Sources: "paper" is Sakai et al., *Motion Planning for a High-speed Manipulator with
Mechanical Joint Stops based on Target Dynamics and PCH System*; "model R<n>" is the
numbered reading in ``docs/model.md``.

Values are stored in SI units (angles in rad). The parameter sets are immutable
``namedtuple`` instances, so the hot path reads them as plain attributes and two FMU
instances in one interpreter cannot share a mutable parameter object.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

DEG = math.pi / 180.0


class ParameterError(ValueError):
    """A parameter or input value outside its allowed range.

    The message names the variable, the value and the allowed range.
    """

    def __init__(self, name: str, value, lo: float, hi: float, unit: str = ""):
        self.name, self.value, self.lo, self.hi, self.unit = name, value, lo, hi, unit
        u = f" {unit}" if unit and unit != "1" else ""
        super().__init__(f"{name} = {value!r}{u} is outside the allowed range [{lo}, {hi}]{u}")


@dataclass(frozen=True)
class Param:
    """One row of the parameter table."""

    name: str
    unit: str  # SI unit string as written into modelDescription.xml ("1" for dimensionless)
    default: float
    min: float
    max: float
    description: str
    source: str

    def check(self, value) -> float:
        """Return ``value`` as float, or raise :class:`ParameterError`."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParameterError(self.name, value, self.min, self.max, self.unit) from None
        if not (self.min <= v <= self.max):  # also rejects NaN
            raise ParameterError(self.name, value, self.min, self.max, self.unit)
        return v


_P = Param
INF = math.inf

#: Plant: the robot arm, its joint stops and its actuators (docs/model.md, "Plant parameters").
PLANT_TABLE: tuple[Param, ...] = (
    _P("l1", "m", 0.55, 0.05, 5.0, "arm length, shoulder to wrist", "model R1"),
    _P("l2", "m", 0.50, 0.05, 5.0, "club length, wrist to club head", "model R1"),
    _P("m1", "kg", 3.47, 1e-3, 100.0, "arm mass", "docs/model.md (plausible)"),
    _P("lc1", "m", 0.274, 0.0, 5.0, "shoulder to arm centre of mass", "docs/model.md (plausible)"),
    _P("I1", "kg.m2", 0.031, 0.0, 100.0, "arm inertia about its centre of mass",
       "docs/model.md (plausible)"),
    _P("m2", "kg", 0.329, 1e-3, 100.0, "gripper + club mass", "docs/model.md (plausible)"),
    _P("lc2", "m", 0.310, 0.0, 5.0, "wrist to club centre of mass", "docs/model.md (plausible)"),
    _P("I2", "kg.m2", 0.0203, 1e-6, 100.0,
       "gripper + club inertia about its centre of mass (incl. wrist rotor)",
       "docs/model.md (plausible)"),
    _P("d1", "N.m.s/rad", 0.064, 0.0, 100.0, "shoulder viscous friction", "docs/model.md"),
    _P("d2", "N.m.s/rad", 0.082, 0.0, 100.0, "wrist viscous friction", "docs/model.md"),
    _P("g", "m/s2", 9.81, 0.0, 20.0, "gravitational acceleration", "standard"),
    _P("sigma", "rad", 2.81 * DEG, 0.05 * DEG, 90 * DEG,
       "joint-stop angle scale sigma of eq. (2)", "model R5"),
    _P("cw_theta_lim", "rad", -120 * DEG, -math.pi, 0.0,
       "clockwise stop start angle theta_stlim", "paper eq. (2)"),
    _P("cw_b0", "N.m", -0.002708, -10.0, 0.0, "clockwise stop b0", "paper eq. (2)"),
    _P("cw_b1", "1", 1.904, 0.0, 100.0, "clockwise stop b1", "paper eq. (2)"),
    _P("ccw_theta_lim", "rad", 120 * DEG, 0.0, math.pi,
       "counter-clockwise stop start angle theta_stlim", "paper eq. (2)"),
    _P("ccw_b0", "N.m", 0.001315, 0.0, 10.0, "counter-clockwise stop b0", "paper eq. (2)"),
    _P("ccw_b1", "1", -2.035, -100.0, 0.0, "counter-clockwise stop b1", "paper eq. (2)"),
    _P("c_stop", "N.m.s/rad", 0.0, 0.0, 100.0,
       "shock-absorber damping inside the stop regions (not in eq. 2)", "model R5"),
    _P("tau1_max", "N.m", 100.0, 0.0, 1e4, "shoulder motor torque limit", "paper II.C"),
    _P("tau2_max", "N.m", 10.0, 0.0, 1e4, "wrist motor torque limit", "paper II.C"),
    _P("tau1_rate_max", "N.m/s", 2e4, 1e-3, 1e9,
       "shoulder drive slew-rate limit (default: a full +-100 N.m reversal in 10 ms); "
       "honoured by the planned-mode allocation, not enforced by the plant",
       "golfrig fix 5 (issue 10)"),
    _P("tau2_rate_max", "N.m/s", 2e3, 1e-3, 1e9,
       "wrist drive slew-rate limit (default: a full +-10 N.m reversal in 10 ms); "
       "honoured by the planned-mode allocation, not enforced by the plant",
       "golfrig fix 5 (issue 10)"),
    _P("theta1_min", "rad", -190 * DEG, -4 * math.pi, 0.0,
       "shoulder range, lower end (reported, not enforced)", "paper II.C"),
    _P("theta1_max", "rad", 210 * DEG, 0.0, 4 * math.pi,
       "shoulder range, upper end (reported, not enforced)", "paper II.C"),
    # -- a robot that is not the model (issue 11): every row's default switches it off, so
    #    the paper's simulation is unchanged; see fmu_src.model.dynamics "Non-ideal robot".
    _P("tau_c1", "N.m", 0.0, 0.0, 1e3, "shoulder Coulomb (kinetic dry) friction",
       "golfrig (paper IV-A: unmodelled static friction)"),
    _P("tau_c2", "N.m", 0.0, 0.0, 1e3, "wrist Coulomb (kinetic dry) friction",
       "golfrig (paper IV-A: unmodelled static friction)"),
    _P("tau_s1", "N.m", 0.0, 0.0, 1e3,
       "shoulder static (breakaway) friction; acts where it exceeds tau_c1 (Stribeck)",
       "golfrig (paper IV-A: unmodelled static friction)"),
    _P("tau_s2", "N.m", 0.0, 0.0, 1e3,
       "wrist static (breakaway) friction; acts where it exceeds tau_c2 (Stribeck)",
       "golfrig (paper IV-A: unmodelled static friction)"),
    _P("w_stribeck", "rad/s", 0.1, 1e-4, 100.0,
       "Stribeck speed: static friction decays to Coulomb as exp(-(dtheta/w_stribeck)^2)",
       "golfrig"),
    _P("w_stick", "rad/s", 0.01, 1e-4, 10.0,
       "regularisation speed of the dry-friction sign, tanh(dtheta/w_stick)", "golfrig"),
    _P("motor_lag", "s", 0.0, 0.0, 1.0,
       "first-order motor torque lag (current-loop time constant), both motors; 0 = none",
       "golfrig"),
    _P("encoder_counts", "1", 0.0, 0.0, 2.0 ** 32,
       "encoder counts per turn quantising the measured angles; 0 = ideal", "golfrig"),
    # -- the emulated robot's sensing and drives (issue 23): every default is the ideal
    #    plant, bit for bit; see fmu_src.model.integrate "Sensing" and plant_fmu/golfrig_plant.py
    _P("motor_constant_error1", "1", 0.0, -0.5, 0.5,
       "shoulder torque-constant error: the applied torque is the saturated command times "
       "(1 + error) (the drive limits the current, the motor's k_t is off)",
       "golfrig, issue 23 (data-sheet k_t tolerance, typically +-5..10 %)"),
    _P("motor_constant_error2", "1", 0.0, -0.5, 0.5,
       "wrist torque-constant error: the applied torque is the saturated command times "
       "(1 + error)", "golfrig, issue 23 (data-sheet k_t tolerance, typically +-5..10 %)"),
    _P("sensor_delay", "s", 0.0, 0.0, 0.1,
       "measurement delay in whole macro steps: the outputs are the measurement of "
       "round(sensor_delay / h) steps ago (refused if not a whole number of steps)",
       "golfrig, issue 23 (1-2 ms of a fieldbus cycle and the drive's sampling)"),
    _P("command_delay", "s", 0.0, 0.0, 0.1,
       "command delay in whole macro steps: the motors apply the command of "
       "round(command_delay / h) steps ago, zero before the first (refused if not whole)",
       "golfrig, issue 23 (1-2 ms of a fieldbus cycle and the drive's sampling)"),
    _P("velocity_estimate", "1", 0.0, 0.0, 2.0,
       "measured joint speeds: 0 = exact, 1 = backward difference of the encoder angles "
       "through a first-order filter velocity_filter, 2 = observer (alpha-beta, double "
       "pole at observer_bandwidth)", "golfrig, issue 23"),
    _P("velocity_filter", "s", 2e-3, 0.0, 1.0,
       "time constant of the first-order filter on the differenced speeds (0 = none; exact "
       "discretisation, gain 1 - exp(-h/T))",
       "golfrig, issue 23 (500 rad/s, above the 30 rad/s PD bandwidth)"),
    _P("observer_bandwidth", "rad/s", 300.0, 1.0, 1e5,
       "velocity observer: the error dynamics' double pole (discrete: z = exp(-w h))",
       "golfrig, issue 23 (10 x the 30 rad/s PD bandwidth)"),
)

#: Plant start state and integrator settings (plant FMU only).
PLANT_SETUP_TABLE: tuple[Param, ...] = (
    _P("theta1_0", "rad", 0.0, -4 * math.pi, 4 * math.pi, "initial shoulder angle",
       "address posture"),
    _P("theta2_0", "rad", 0.0, -math.pi, math.pi, "initial wrist angle", "address posture"),
    _P("dtheta1_0", "rad/s", -0.01, -100.0, 100.0,
       "initial shoulder speed (the push that starts the swing)", "model R8"),
    _P("dtheta2_0", "rad/s", 0.0, -100.0, 100.0, "initial wrist speed", "address posture"),
    _P("h_int_max", "s", 1e-3, 1e-6, 1e-2,
       "largest RK4 substep of the plant's internal integrator", "golfrig (accuracy test)"),
)

#: Controller gains and targets (paper section IV unless stated).
CONTROLLER_TABLE: tuple[Param, ...] = (
    _P("omega", "rad/s", 5.18, 0.01, 100.0, "target-dynamics natural frequency", "paper IV"),
    _P("K_e", "s/rad2", 0.04, 0.0, 100.0, "pre-impact energy gain of eq. (6)", "paper IV"),
    _P("K_ef", "s/rad2", 0.7604, 0.0, 100.0, "post-impact energy gain of eq. (18)",
       "paper IV"),
    _P("K_H", "N.m.s2/rad3", -0.1448, -100.0, 100.0, "pre-impact PCH gain of eq. (15)",
       "paper IV"),
    _P("K_Hf", "N.m.s2/rad3", 0.2327, -100.0, 100.0, "post-impact PCH gain of eq. (20)",
       "paper IV"),
    _P("theta_f", "rad", 4.1061, 0.1, 3 * math.pi, "desired finish pseudo-link angle",
       "paper IV"),
    _P("q", "1/rad", 2.5, 0.0, 100.0, "finish smoothing rate of theta_f(1-exp(-q theta))",
       "paper IV"),
    _P("v_x", "m/s", 27.0, 0.1, 100.0, "requested club-head hitting speed", "paper IV"),
    _P("a", "1/s2", 0.0, -1e4, 1e4, "cubic coefficient of E_f* (eq. 17)", "paper IV"),
    _P("b", "1/s2", 5.7847, -1e4, 1e4,
       "quadratic coefficient of E_f* (eq. 17); derived unless abc_given", "paper IV"),
    _P("c", "rad/s2", 1.7611, -1e4, 1e4, "linear coefficient of E_f* (eq. 17)", "paper IV"),
    _P("abc_given", "1", 0.0, 0.0, 1.0,
       "1: use a, b, c as given; 0: derive b from the constraint of (17)", "golfrig"),
    _P("mode", "1", 1.0, 0.0, 1.0, "0 = literal paper law, 1 = planned (with golfrig's fixes)",
       "golfrig"),
    _P("E_margin", "1", 1.0, 0.5, 2.5,
       "planned mode: factor on the target energy E_i* (offline-corrected)", "golfrig fix 1"),
    _P("E_post_margin", "1", 1.0, 0.5, 2.0,
       "planned mode: factor on E_i* where the post-impact polynomial (17) starts (1: the "
       "energy reached at impact, not the margined pre-impact target)", "golfrig fix 1"),
    _P("dE_finish", "rad2/s2", 10.0, 0.0, 100.0,
       "planned mode: finish level below omega^2 theta_f^2/2; damps the finish by "
       "K_ef*dE_finish", "golfrig fix 3"),
    _P("err_floor_share", "1", 0.5, 0.0, 0.99,
       "planned mode: after impact the energy error of (18) is taken as at least this share "
       "of dE_finish, so the energy term damps (K_ef*share*dE_finish) and never pumps; "
       "below 1 the floor stays under the rest value dE_finish - 0.02 and the linearised "
       "finish is unchanged", "golfrig fix 6"),
    _P("K_pre", "1/s2", 1600.0, 0.0, 1e4,
       "planned mode: posture stiffness of the null-space wrist term in the backswing",
       "golfrig fix 2"),
    _P("D_pre", "1/s", 80.0, 0.0, 1e3,
       "planned mode: posture damping of the null-space wrist term in the backswing",
       "golfrig fix 2"),
    _P("theta2_pre", "rad", -140 * DEG, -math.pi, math.pi,
       "planned mode: wrist angle the null-space term steers to in the backswing",
       "golfrig fix 2"),
    _P("theta1_margin", "rad", 5 * DEG, 0.0, math.pi,
       "planned mode: the backswing posture keeps the shoulder this far inside theta1_min",
       "golfrig fix 2"),
    _P("K_post", "1/s2", 100.0, 0.0, 1e4,
       "planned mode: posture stiffness of the null-space wrist term", "golfrig fix 2"),
    _P("D_post", "1/s", 20.0, 0.0, 1e3,
       "planned mode: posture damping of the null-space wrist term", "golfrig fix 2"),
    _P("alloc_hold_T", "s", 0.0, 0.0, 10.0,
       "planned mode: where no posture target is set (the downswing), the allocation's "
       "preferred shoulder torque is the last command weighted exp(-h/alloc_hold_T) and the "
       "PCH torque the rest (the least torque change; 0 = off; 9.5 ms: 0.9 per 1 ms step)",
       "golfrig fix 5"),
    _P("theta_back", "rad", 0.0, 0.0, 3 * math.pi,
       "planned mode: top of the backswing the energy target aims at; while theta falls "
       "(dtheta < 0) the pre-impact target is at most omega^2 theta_back^2/2 (0 = off)",
       "golfrig fix 7"),
    _P("pre_posture_first", "1", 0.0, 0.0, 1.0,
       "planned mode: 1 = in the backswing the allocation meets the wrist posture target "
       "first and the target acceleration of (6) second (0 = the other way round)",
       "golfrig fix 8"),
    _P("post_posture_first", "1", 0.0, 0.0, 1.0,
       "planned mode: 1 = after impact the allocation meets the wrist posture target first "
       "and the target acceleration of (18) second (0 = the other way round)",
       "golfrig fix 9"),
    _P("K_rel", "1/s2", 0.0, 0.0, 1e4,
       "planned mode: stiffness of the wrist's PD to theta2 = 0 in the downswing (the "
       "controlled release; 0 with D_rel = 0: off, the paper's free release)",
       "golfrig fix 10"),
    _P("D_rel", "1/s", 0.0, 0.0, 1e3,
       "planned mode: damping of the wrist's PD to theta2 = 0 in the downswing (the "
       "controlled release)", "golfrig fix 10"),
    _P("theta2_post", "rad", 119 * DEG, -math.pi, math.pi,
       "planned mode: wrist angle the null-space term steers to after impact (1 deg inside "
       "the free range: the rest point is off the stop's kink)", "golfrig fix 2"),
    _P("speed_loop", "1", 1.0, 0.0, 1.0,
       "planned mode: 1 = the head-speed loop (fix 11): the backswing pumps at least at "
       "pump_ratio times the critical rate and the downswing regulates the energy the "
       "measured state needs for v_x at impact; 0 = off (the open-loop margin only)",
       "golfrig, issue 21"),
    _P("pump_ratio", "1", 1.3, 0.0, 10.0,
       "planned mode, speed_loop: the backswing's energy term pumps from rest at least at "
       "this multiple of the critical rate 2 omega (K_e E_pre >= 2 pump_ratio omega)",
       "golfrig, issue 21"),
    _P("K_v", "s/rad2", 0.1, 0.0, 100.0,
       "planned mode, speed_loop: downswing energy gain toward the impact-speed energy "
       "v_x^2 / (2 l^2) + E_st of the measured wrist angle", "golfrig, issue 21"),
    _P("theta_w", "rad", 0.5, 0.0, 10.0,
       "planned mode, speed_loop: over the last theta_w of the downswing the loop's "
       "target blends in the measured pseudo-link length l (0 = l1 + l2 throughout)",
       "golfrig, issue 21"),
    _P("theta_m", "rad", 0.0, 0.0, 10.0,
       "planned mode, speed_loop: over the last theta_m of the downswing the loop's "
       "target blends into the energy v_x needs with the wrist extrapolated to impact "
       "(the trim), so a robot ahead of the model's swing brakes before impact (0 = off)",
       "golfrig, issue 21"),
    _P("trim_gain", "1", 3.0, 1.0, 100.0,
       "planned mode, speed_loop, theta_m > 0: the downswing gain K_v rises over the trim "
       "window to trim_gain K_v at impact", "golfrig, issue 21"),
    _P("start_push", "rad/s", 0.5, 0.0, 100.0,
       "planned mode: the backswing starts itself: while E < start_push^2 and theta falls "
       "(or rests) the target acceleration is at most -start_rate (start_push + dtheta), "
       "so the swing does not hang on the start state's push (0 = off)",
       "golfrig, issue 21"),
    _P("start_rate", "1/s", 10.0, 0.0, 1e4,
       "planned mode: rate of the start push (start_rate start_push rad/s2 from rest)",
       "golfrig, issue 21"),
    _P("theta_top", "rad", 2.4, 0.0, 3 * math.pi,
       "planned mode, speed_loop: top of the backswing where theta_back = 0 (the energy "
       "target while theta falls is at most omega^2 theta_top^2/2; 0 = none)",
       "golfrig, issue 21"),
)

PlantParams = namedtuple("PlantParams", [p.name for p in PLANT_TABLE])
PlantParams.__doc__ = "Immutable plant parameter set (SI units); see :data:`PLANT_TABLE`."
PlantSetup = namedtuple("PlantSetup", [p.name for p in PLANT_SETUP_TABLE])
PlantSetup.__doc__ = "Plant start state and integrator settings; see :data:`PLANT_SETUP_TABLE`."
ControllerParams = namedtuple("ControllerParams", [p.name for p in CONTROLLER_TABLE])
ControllerParams.__doc__ = "Immutable controller parameter set; see :data:`CONTROLLER_TABLE`."

TABLES = {PlantParams: PLANT_TABLE, PlantSetup: PLANT_SETUP_TABLE,
          ControllerParams: CONTROLLER_TABLE}
BY_NAME: dict[str, Param] = {p.name: p for t in TABLES.values() for p in t}

#: The heavier robot variant of docs/model.md ("heavy club").
HEAVY_CLUB = dict(m1=6.98, lc1=0.161, I1=0.170, m2=0.855, lc2=0.447, I2=0.0277,
                  d1=0.219, d2=0.0615, sigma=6.0 * DEG)


def make_params(cls, **overrides):
    """Build a validated parameter set of type ``cls`` from defaults plus ``overrides``.

    Raises :class:`ParameterError` for an out-of-range value and ``TypeError`` for an
    unknown name.
    """
    table = TABLES[cls]
    names = {p.name for p in table}
    unknown = set(overrides) - names
    if unknown:
        raise TypeError(f"unknown {cls.__name__} parameter(s): {sorted(unknown)}; "
                        f"known: {sorted(names)}")
    return cls(*(p.check(overrides.get(p.name, p.default)) for p in table))


def plant_params(**overrides) -> PlantParams:
    """Validated :class:`PlantParams`; ``variant="heavy"`` selects :data:`HEAVY_CLUB`."""
    variant = overrides.pop("variant", "light")
    if variant not in ("light", "heavy"):
        raise ParameterError("variant", variant, "light", "heavy")
    base = dict(HEAVY_CLUB) if variant == "heavy" else {}
    base.update(overrides)
    return make_params(PlantParams, **base)


def controller_params(**overrides) -> ControllerParams:
    """Validated :class:`ControllerParams`."""
    return make_params(ControllerParams, **overrides)


def plant_setup(**overrides) -> PlantSetup:
    """Validated :class:`PlantSetup`."""
    return make_params(PlantSetup, **overrides)


#: Feedforward + PD tracking controller (paper IV-B, issue 11; fmu_src.model.tracking). The PD
#: defaults are the tuning rule :func:`fmu_src.model.tracking.pd_gains` (bandwidth
#: ``fmu_src.model.tracking.BANDWIDTH`` = 30 rad/s, damping ratio ``ZETA`` = 1, inertia of the
#: default model at the finish wrist angle theta2_post), rounded to 4 digits;
#: ``golfrig stability --controller tracking`` prints the rule and the sampled loop's poles.
TRACKING_TABLE: tuple[Param, ...] = (
    _P("Kp1", "N.m/rad", 349.7, 0.0, 1e5, "shoulder PD stiffness",
       "tuning rule (fmu_src.model.tracking.pd_gains)"),
    _P("Kd1", "N.m.s/rad", 23.31, 0.0, 1e4, "shoulder PD damping",
       "tuning rule (fmu_src.model.tracking.pd_gains)"),
    _P("Kp2", "N.m/rad", 46.73, 0.0, 1e5, "wrist PD stiffness",
       "tuning rule (fmu_src.model.tracking.pd_gains)"),
    _P("Kd2", "N.m.s/rad", 3.115, 0.0, 1e4, "wrist PD damping",
       "tuning rule (fmu_src.model.tracking.pd_gains)"),
    _P("tau1_max", "N.m", 100.0, 0.0, 1e4, "shoulder command limit (the motor's)", "paper II.C"),
    _P("tau2_max", "N.m", 10.0, 0.0, 1e4, "wrist command limit (the motor's)", "paper II.C"),
    _P("omega", "rad/s", 5.18, 0.01, 100.0,
       "omega of the pseudo energy (14) in the E and E_star diagnostics", "paper IV"),
)
TrackingParams = namedtuple("TrackingParams", [p.name for p in TRACKING_TABLE])
TrackingParams.__doc__ = "Immutable tracking-controller parameter set; see :data:`TRACKING_TABLE`."
TABLES[TrackingParams] = TRACKING_TABLE  # registered once, at import (make_params)


def tracking_params(**overrides) -> TrackingParams:
    """Validated :class:`TrackingParams`."""
    return make_params(TrackingParams, **overrides)
