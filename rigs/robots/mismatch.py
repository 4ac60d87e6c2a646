"""The "real" robot's departures from the controller's model (issue 11 and 23 defaults).

:data:`MISMATCH_TABLE` declares each departure like a parameter (name, unit, default,
bounds, source); :func:`mismatch` checks a set of them and :func:`robot_overrides` turns one
into plant parameter overrides on top of the model. Used by the experiment, the campaigns
and the tracking-loop stability.

Issue 23 adds the robot's sensing and drives: ``delay`` (the sensor delay and the command
delay, each, in seconds: whole macro steps), ``velocity_estimate`` (one of
:data:`VELOCITY_ESTIMATES`; the plant's code is its index) and a torque-constant error per
motor (``motor_constant_error1``, ``motor_constant_error2``; :func:`mismatch_record` writes
them as the pair ``motor_constant_error``).
"""

from __future__ import annotations

from fmu_src.model.params import PLANT_TABLE, Param

#: The robot's departures from the model (issue 11 defaults), checked like parameters.
MISMATCH_TABLE = (
    Param("mass_error", "1", 0.10, -0.9, 10.0,
          "relative error of the club mass m2 (robot = model * (1 + error))", "issue 11"),
    Param("inertia_error", "1", 0.10, -0.9, 10.0,
          "relative error of the club inertia I2 (robot = model * (1 + error))", "issue 11"),
    Param("tau_s1", "N.m", 0.5, 0.0, 1e3, "shoulder static friction", "issue 11"),
    Param("tau_s2", "N.m", 0.05, 0.0, 1e3, "wrist static friction", "issue 11"),
    Param("motor_lag", "s", 2e-3, 0.0, 1.0, "motor torque lag", "issue 11"),
    Param("encoder_counts", "1", 2.0 ** 16, 0.0, 2.0 ** 32, "encoder counts per turn",
          "issue 11"),
    Param("delay", "s", 1e-3, 0.0, 0.1,
          "sensor delay and command delay, each (whole macro steps)", "issue 23"),
    Param("velocity_estimate", "1", 1.0, 0.0, 2.0,
          "measured speeds: 0 exact, 1 filtered difference of the encoder angles, 2 observer",
          "issue 23"),
    Param("motor_constant_error1", "1", 0.03, -0.5, 0.5,
          "shoulder torque-constant error (applied = saturated command * (1 + error))",
          "issue 23"),
    Param("motor_constant_error2", "1", -0.03, -0.5, 0.5,
          "wrist torque-constant error (the weaker wrist: the hard case)", "issue 23"),
)
MISMATCH = {p.name: p for p in MISMATCH_TABLE}
NO_MISMATCH = dict(mass_error=0.0, inertia_error=0.0, tau_s1=0.0, tau_s2=0.0, motor_lag=0.0,
                   encoder_counts=0.0, delay=0.0, velocity_estimate="exact",
                   motor_constant_error1=0.0, motor_constant_error2=0.0)
#: ``velocity_estimate`` by name; the plant parameter's code is the index
VELOCITY_ESTIMATES = ("exact", "difference", "observer")


def velocity_estimate_name(value) -> str:
    """A name of :data:`VELOCITY_ESTIMATES` from a name or the plant's code (0, 1, 2)."""
    if isinstance(value, str):
        if value not in VELOCITY_ESTIMATES:
            raise ValueError(f"velocity_estimate = {value!r}; allowed "
                             f"{list(VELOCITY_ESTIMATES)}")
        return value
    code = MISMATCH["velocity_estimate"].check(value)
    if code != int(code):
        raise ValueError(f"velocity_estimate = {value!r}: a code 0, 1 or 2, or one of "
                         f"{list(VELOCITY_ESTIMATES)}")
    return VELOCITY_ESTIMATES[int(code)]


def mismatch(**overrides) -> dict:
    """The mismatch of :data:`MISMATCH_TABLE` with ``overrides`` (``tau_c1``/``tau_c2``, the
    Coulomb levels, default to the static ones), each value checked."""
    unknown = set(overrides) - set(MISMATCH) - {"tau_c1", "tau_c2"}
    if unknown:
        raise TypeError(f"unknown mismatch(es) {sorted(unknown)}; known: "
                        f"{sorted(MISMATCH) + ['tau_c1', 'tau_c2']}")
    out = {n: p.check(overrides.get(n, p.default)) for n, p in MISMATCH.items()
           if n != "velocity_estimate"}
    out["velocity_estimate"] = velocity_estimate_name(
        overrides.get("velocity_estimate", MISMATCH["velocity_estimate"].default))
    rows = {r.name: r for r in PLANT_TABLE}
    for i in ("1", "2"):
        out[f"tau_c{i}"] = rows[f"tau_c{i}"].check(overrides.get(f"tau_c{i}",
                                                                 out[f"tau_s{i}"]))
    return out


def robot_overrides(model, mm: dict) -> dict:
    """Plant parameter overrides (names of :data:`PLANT_TABLE`) of the robot: ``model`` (a
    PlantParams) with the mismatch ``mm`` of :func:`mismatch`."""
    return dict(m2=model.m2 * (1.0 + mm["mass_error"]), I2=model.I2 * (1.0 + mm["inertia_error"]),
                tau_s1=mm["tau_s1"], tau_s2=mm["tau_s2"], tau_c1=mm["tau_c1"],
                tau_c2=mm["tau_c2"], motor_lag=mm["motor_lag"],
                encoder_counts=mm["encoder_counts"], sensor_delay=mm["delay"],
                command_delay=mm["delay"],
                velocity_estimate=float(VELOCITY_ESTIMATES.index(mm["velocity_estimate"])),
                motor_constant_error1=mm["motor_constant_error1"],
                motor_constant_error2=mm["motor_constant_error2"])


def mismatch_record(mm: dict) -> dict:
    """``mm`` as ``experiment.json`` records it: ``delay`` [s], ``velocity_estimate`` (its
    name) and the pair ``motor_constant_error`` (shoulder, wrist) beside the rest."""
    out = {k: v for k, v in mm.items() if not k.startswith("motor_constant_error")}
    out["motor_constant_error"] = [mm["motor_constant_error1"], mm["motor_constant_error2"]]
    return out
