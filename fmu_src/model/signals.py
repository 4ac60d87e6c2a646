"""Canonical signal names of golfrig's FMUs: the one list the FMUs, ``build_fmus.py`` and
the master read.

Each entry is ``(name, type, unit, description)``; ``type`` is ``"Real"``, ``"Integer"`` or
``"Boolean"``. Parameters are not listed here: they come from :mod:`fmu_src.model.params`.
The controller registers its copy of the plant model as ``model.<plant parameter>``.
"""

from __future__ import annotations

from collections import namedtuple

Signal = namedtuple("Signal", "name type unit description")

#: Plant inputs: the motor torque commands.
PLANT_INPUTS = (
    Signal("tau1", "Real", "N.m", "shoulder motor torque command"),
    Signal("tau2", "Real", "N.m", "wrist motor torque command"),
)

#: Plant outputs: the measured joint state and diagnostics.
PLANT_OUTPUTS = (
    Signal("theta1", "Real", "rad", "shoulder angle from the downward vertical, CCW positive"),
    Signal("theta2", "Real", "rad", "wrist angle relative to the arm, CCW positive"),
    Signal("dtheta1", "Real", "rad/s", "shoulder angular velocity"),
    Signal("dtheta2", "Real", "rad/s", "wrist angular velocity"),
    Signal("tau_st", "Real", "N.m", "passive joint-stop torque on the wrist (eq. 2)"),
    Signal("v_head", "Real", "m/s", "club-head speed |v|"),
    Signal("v_head_x", "Real", "m/s", "horizontal club-head velocity"),
    Signal("tau1_applied", "Real", "N.m", "shoulder torque after actuator saturation"),
    Signal("tau2_applied", "Real", "N.m", "wrist torque after actuator saturation"),
    Signal("saturated", "Boolean", "", "an actuator clipped its command in the last step"),
)

#: Controller inputs: the measured joint state (connected to the plant outputs by name).
CONTROLLER_INPUTS = PLANT_OUTPUTS[:4]

#: Controller outputs: torque commands and diagnostics.
CONTROLLER_OUTPUTS = (
    Signal("tau1", "Real", "N.m", "shoulder torque command (after compensation and limit)"),
    Signal("tau2", "Real", "N.m", "wrist torque command (after limit)"),
    Signal("theta", "Real", "rad", "pseudo-link angle (eq. 5)"),
    Signal("dtheta", "Real", "rad/s", "pseudo-link angular velocity (eq. 5)"),
    Signal("E", "Real", "rad2/s2", "pseudo energy (eq. 14)"),
    Signal("E_star", "Real", "rad2/s2", "target pseudo energy (eq. 10 / 17)"),
    Signal("phase", "Integer", "", "0 = pre-impact law (15), 1 = post-impact law (20)"),
    Signal("comp_active", "Boolean", "", "torque compensation (22) active"),
    Signal("tau2_over", "Real", "N.m", "part of the wrist torque moved to the shoulder (22)"),
)

#: How the master connects the two FMUs: (from FMU, output) -> (to FMU, input).
CONNECTIONS = (
    (("controller", "tau1"), ("plant", "tau1")),
    (("controller", "tau2"), ("plant", "tau2")),
    (("plant", "theta1"), ("controller", "theta1")),
    (("plant", "theta2"), ("controller", "theta2")),
    (("plant", "dtheta1"), ("controller", "dtheta1")),
    (("plant", "dtheta2"), ("controller", "dtheta2")),
)

#: Prefix of the controller's model parameters (model R12).
MODEL_PREFIX = "model."
