"""HIL stub FMU of golfrig: the plant's interface, with the robot behind a UDP link.

Same inputs and outputs as the plant FMU (:data:`fmu_src.model.signals.PLANT_INPUTS` /
``PLANT_OUTPUTS``: names, types, units), so a master swaps it for ``GolfrigPlant`` without
any other change; the plant's physical parameters are the robot's and are not variables here.
``exitInitializationMode`` arms the robot (or :mod:`rigs.hil.emulator`) and reads its start
state; each ``doStep`` sends the torque inputs and returns the freshest measured state
(:class:`rigs.hil.link.HilLink`), or plays back ``replay_file`` (:class:`~rigs.hil.link.
ReplayLink`). Own parameters and health outputs: :data:`rigs.hil.link.STUB_PARAMETERS`,
:data:`~rigs.hil.link.HEALTH_OUTPUTS`. A link failure refuses the step with the reason logged
as an fmi2Error message (:mod:`fmu_src.runtime.fmi_glue` error policy: fmi2Discard through plain
pythonfmu, fmi2Error through the C shim ``build_fmus.build()`` ships). One such failure is
the latency limit (``max_rtt``, ``max_late_steps``): it also disarms the robot (safe state,
brakes) and counts in ``latency_trips``; every later step is refused. With ``key_file``
(the robot's ``--key``) every frame is authenticated (HMAC-SHA256) and a hostile frame fails
the step the same way; without it the link is unauthenticated and the stub logs a warning.

Capabilities (set at build time, :func:`build_fmus.capabilities`): the robot cannot roll back
or take a variable step, and the local UDP port allows one instance per process. The FMU state calls
are refused even if a master ignores the flags. The FMU bundles ``fmu_src`` *and* ``rigs``.
"""

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from fmu_src.model.signals import PLANT_INPUTS, PLANT_OUTPUTS
from fmu_src.runtime import fmi_glue
from rigs.hil import wire
from rigs.hil.link import (
    HEALTH_OUTPUTS,
    STUB_PARAMETERS,
    HilLink,
    LinkConfig,
    LinkError,
    ReplayLink,
)

_KIND = {"Real": (Real, float), "Integer": (Integer, int), "String": (String, str)}


class GolfrigHilStub(fmi_glue.GlueSlave):
    """Plant interface in front of a robot (or its emulator) reached over UDP."""

    OUTPUTS_DEPEND_ON_INPUTS = False
    INITIAL_DEPENDENCIES = {s.name: ("*",) for s in PLANT_OUTPUTS + HEALTH_OUTPUTS}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "golfrig HIL stub: the plant interface over a UDP link to a robot"
        self._cfg = {v.name: v.default for v in STUB_PARAMETERS}
        for v in STUB_PARAMETERS:
            kind, _ = _KIND[v.type]
            self._units[v.name] = v.unit  # for interface() -> build_fmus.py post-processing
            self.register_variable(kind(
                v.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=fmi_glue.describe(v.description, v.unit),
                getter=lambda n=v.name: self._cfg[n],
                setter=lambda x, v=v: self._set_config(v, x)), nested=False)
        self.register_inputs(PLANT_INPUTS)
        self.register_outputs(PLANT_OUTPUTS)
        self.register_outputs(HEALTH_OUTPUTS)
        self._link = None
        self._state = None  # latest wire.State from the robot

    def _set_config(self, var, value):
        if self._initialized:
            self._reject(var.name, f"{var.name} is a fixed parameter: it can be set only "
                                   f"before exitInitializationMode; {value!r} rejected")
            return
        try:
            self._cfg[var.name] = _KIND[var.type][1](value)
        except (TypeError, ValueError):
            self._reject(var.name, f"{var.name} = {value!r} is not a valid {var.type}")

    def _initialize(self):
        cfg = LinkConfig(**self._cfg)  # ValueError names the bad parameter
        link = ReplayLink(cfg, self._time) if cfg.replay_file else HilLink(cfg)
        if getattr(link, "auth", "") == "none":
            self.log("HIL link without key_file: unauthenticated (anyone who can reach "
                     f"{cfg.endpoint_host}:{cfg.endpoint_port} from this address commands the "
                     "robot); fit for loopback only (docs/safety.md)", Fmi2Status.warning)
        try:
            self._state = link.open()
        except BaseException:
            link.close()
            raise
        self._link = link

    def _step(self, current_time, step_size):
        period = self._cfg["period"]
        if abs(step_size - period) > 1e-9 * period:
            raise ValueError(f"step size h = {step_size!r} s must equal period = {period!r} s"
                             f" (the robot's tick; no variable step size)")
        tau1, tau2 = self.inputs()
        try:
            self._state = self._link.exchange(tau1, tau2, current_time + step_size)
        except LinkError:
            self._out = None  # publish the health that led to the failure
            raise

    def _compute_outputs(self):
        st, hl = self._state, self._link.health if self._link else None
        out = {} if st is None else st._asdict()
        out["saturated"] = bool(st.status & wire.ST_SATURATED) if st else False
        for s in PLANT_OUTPUTS:
            out.setdefault(s.name, 0.0)
        for v in HEALTH_OUTPUTS:
            out[v.name] = getattr(hl, v.name) if hl else v.default
        return out

    def terminate(self):
        if self._link is not None:
            self._link.close()
            self._link = None

    def _get_fmu_state(self):
        self._error("getFMUstate: the HIL stub has no restorable state (the robot is "
                    "physical; canGetAndSetFMUstate = false)")
        return {"model": self.modelName, "restorable": False}

    def _set_fmu_state(self, state):
        self._reject("FMU state", "setFMUstate: the HIL stub cannot roll back the robot "
                                  "(canGetAndSetFMUstate = false); the next doStep is refused")
