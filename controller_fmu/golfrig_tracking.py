"""Tracking controller FMU of golfrig: the offline plan as feedforward + PD (paper IV-B).

Same signal contract as the energy controller (joint state in, tau1/tau2 out, the same
diagnostic outputs, see :data:`fmu_src.model.tracking.CONTRACT_MEANING`), so the master, a vendor
mapping and the HIL stub take it unchanged. Direct feedthrough: the outputs are
:func:`fmu_src.model.tracking.tracking_law` of the current inputs at the instance's time (the end
of the last step). The plan is read at ``exitInitializationMode`` from ``plan_file`` if set,
else from ``resources/golfrig_plan.csv`` (the default plan written by ``build_fmus.py``);
an unreadable or malformed plan fails that call with the reader's message (the line).
The controller's model (``model.<name>``) gives the geometry of the pseudo-link and energy
diagnostics. Built by ``build_fmus.py``.
"""

import os

from pythonfmu import Fmi2Causality, Fmi2Variability, String

from fmu_src.model.params import PLANT_TABLE, TRACKING_TABLE, PlantParams, TrackingParams
from fmu_src.model.signals import CONTROLLER_INPUTS, MODEL_PREFIX
from fmu_src.model.tracking import (
    PLAN_RESOURCE,
    TRACKING_OUTPUTS,
    diagnostics,
    impact_time,
    parse_plan,
    tracking_law,
)
from fmu_src.runtime import fmi_glue

_INPUTS = tuple(s.name for s in CONTROLLER_INPUTS)


class GolfrigTracking(fmi_glue.GlueSlave):
    """Feedforward + PD on an offline plan, per joint, with the motors' limits."""

    OUTPUTS_DEPEND_ON_INPUTS = True
    INITIAL_DEPENDENCIES = {s.name: _INPUTS + ("*",) for s in TRACKING_OUTPUTS}
    STATE_ATTRS = ("_plan_file",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "golfrig tracking controller: offline plan as feedforward + PD"
        self.register_parameters(TRACKING_TABLE)
        self.register_parameters(PLANT_TABLE, prefix=MODEL_PREFIX)
        self._plan_file = ""  # the plan itself is memoised: read again after any change
        self._units["plan_file"] = ""
        self.register_variable(String(
            "plan_file", start="", causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.fixed,
            description="plan file (golfrig plan format); empty: the plan in the resources",
            getter=lambda: self._plan_file, setter=self._set_plan_file), nested=False)
        self.register_inputs(CONTROLLER_INPUTS)
        self.register_outputs(TRACKING_OUTPUTS)

    def _set_plan_file(self, value):
        if self._initialized:
            self._reject("plan_file", f"plan_file is a fixed parameter: it can be set only "
                                      f"before exitInitializationMode; {value!r} rejected")
            return
        self._accept_plan_file(str(value))

    def _accept_plan_file(self, value):
        self._rejected.pop("plan_file", None)
        self._plan_file, self._out = value, None
        self._cache.clear()

    def _read_plan(self):
        """``(Plan, its impact time [s])`` from ``plan_file`` or the resources."""
        path = self._plan_file or (os.path.join(self.resources, PLAN_RESOURCE)
                                   if self.resources else "")
        if not path:
            raise ValueError("no plan: plan_file is empty and the FMU has no resources folder")
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except OSError as exc:
            raise ValueError(f"plan_file = {path!r}: cannot be read: {exc}") from None
        plan = parse_plan(text, os.path.basename(path))
        return plan, impact_time(plan, self.params(PlantParams, MODEL_PREFIX))

    def _initialize(self):
        self.memo("plan", self._read_plan)  # a bad plan fails exitInitializationMode

    def _compute_outputs(self):
        plan, t_hit = self.memo("plan", self._read_plan)
        g = self.params(TrackingParams)
        pm = self.params(PlantParams, MODEL_PREFIX)
        x = self.inputs()
        out = tracking_law(self._time, *x, plan, g)
        theta, dtheta, E, E_ref = diagnostics(*x, out.theta1_ref, out.theta2_ref,
                                              out.dtheta1_ref, out.dtheta2_ref, g.omega, pm)
        res = out._asdict()
        res.update(theta=theta, dtheta=dtheta, E=E, E_star=E_ref,
                   phase=int(self._time >= t_hit), comp_active=bool(out.saturated))
        return res

    def _step(self, current_time, step_size):
        self.require_outputs()  # a law that fails for the current inputs fails the step

    def _check_state_attrs(self, attrs):
        if not isinstance(attrs["_plan_file"], str):
            return f"_plan_file = {attrs['_plan_file']!r} is not a string"
        return None
