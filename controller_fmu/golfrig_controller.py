"""Controller FMU of golfrig: the target-dynamics + PCH energy controller (paper III-IV).

Direct feedthrough: the outputs are :func:`fmu_src.control.control_law` of the *current*
inputs (the measured joint state), evaluated lazily when an output is read after an input
or parameter changed. A Gauss-Seidel master therefore reads the plant's y_k, sets them
here, reads u_k and sets it on the plant before stepping both. The controller's copy of the
plant model is the ``model.<name>`` parameter set (docs/model.md R12); the energy polynomial
:func:`fmu_src.control.polynomial` is computed once per parameter change. ``do_step`` only
checks that the law can be evaluated for the current inputs and commits the torques it
commanded: planned mode bounds the next command's change by the model's slew limits
(``model.tau1_rate_max``, ``model.tau2_rate_max``; fix 5), so the previous command and the
step since then are controller state (``STATE_ATTRS``, saved by get/setFMUstate). Before
the first step there is no previous command (magnitude limits only). Outputs read after a
step without new inputs (or parameters) are the committed command of that step, not the
law applied again with it as the previous command. Built by ``build_fmus.py``.
"""

from fmu_src import fmi_glue
from fmu_src.control import ControlOutput, control_law, polynomial
from fmu_src.params import CONTROLLER_TABLE, PLANT_TABLE, ControllerParams, PlantParams
from fmu_src.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, MODEL_PREFIX

_INPUTS = tuple(s.name for s in CONTROLLER_INPUTS)
_GEOMETRY = (MODEL_PREFIX + "l1", MODEL_PREFIX + "l2")
_NAMES = tuple(s.name for s in CONTROLLER_OUTPUTS)
_I_TAU1, _I_TAU2 = _NAMES.index("tau1"), _NAMES.index("tau2")


class GolfrigController(fmi_glue.GlueSlave):
    """Energy controller of eqs. (15), (20), (22) with its own plant model."""

    OUTPUTS_DEPEND_ON_INPUTS = True
    INITIAL_DEPENDENCIES = {
        s.name: _INPUTS + (_GEOMETRY if s.name in ("theta", "dtheta", "phase") else ("*",))
        for s in CONTROLLER_OUTPUTS
    }

    STATE_ATTRS = ("_prev", "_last", "_pending")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "golfrig controller: target dynamics + PCH energy control"
        self.register_parameters(CONTROLLER_TABLE)
        self.register_parameters(PLANT_TABLE, prefix=MODEL_PREFIX)
        self.register_inputs(CONTROLLER_INPUTS)
        self.register_outputs(CONTROLLER_OUTPUTS)
        self._prev = None  # (tau1, tau2, dt) commanded at the last step, or None
        self._last = None  # (inputs, pc, pm, law output) of the last committed command
        self._pending = None  # the same for the outputs computed most recently

    def _initialize(self):
        self._prev = self._last = self._pending = None

    def _compute_outputs(self):
        pc = self.params(ControllerParams)
        pm = self.params(PlantParams, MODEL_PREFIX)
        x = self.inputs()
        last = self._last
        if last is not None and last[0] == x and last[1] == pc and last[2] == pm:
            # no new measurement since the last step: the command stays the one committed
            # (a master that reads the outputs right after doStep, e.g. libcosim, sees the
            # command of the step, not the law applied a second time to the same inputs)
            return dict(zip(ControlOutput._fields, last[3]))
        poly = self.memo("polynomial", polynomial, pc, pm)
        out = control_law(*x, pc, pm, poly, self._prev)
        self._pending = (x, tuple(pc), tuple(pm), tuple(out))
        return out._asdict()

    def _step(self, current_time, step_size):
        out = self.require_outputs()  # a law that fails for the current inputs fails the step
        self._prev = (float(out[_I_TAU1]), float(out[_I_TAU2]), float(step_size))
        self._last = self._pending
