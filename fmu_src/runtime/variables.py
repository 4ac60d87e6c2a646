"""The variables of golfrig's FMU classes (:mod:`fmu_src.runtime.fmi_glue`): parameters
registered from a :mod:`fmu_src.model.params` table, inputs and outputs from a
:mod:`fmu_src.model.signals` list (the unit in every description), the validated parameter
namedtuples and a memo of values derived from them, setters that reject a bad value
with a logged error instead of raising, and the reads and writes of lists of value
references, planned once per list (:class:`Variables`)."""

from __future__ import annotations

import math
import struct
from functools import partial
from operator import itemgetter

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from fmu_src.model.params import TABLES, ParameterError, make_params
from fmu_src.runtime.shim import IO_DIRTY

_MSG_MAX = 2000  # characters of one logged message
_KIND = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_NULL = {Real: math.nan, Integer: 0, Boolean: False, String: ""}
_CONVERT = {Real: float, Integer: int, Boolean: bool, String: str}


def describe(text: str, unit: str) -> str:
    """Description with its unit appended: ``"arm mass [kg]"`` (no bracket without a unit)."""
    return f"{text} [{unit}]" if unit else text


class Variables:
    """Registration, parameters, setters and value access of
    :class:`fmu_src.runtime.fmi_glue.GlueSlave` (a mixin of it)."""

    # ----------------------------------------------------------------- registration
    def register_parameters(self, table, prefix: str = "", fixed=()) -> None:
        """Register every row of ``table`` as a parameter ``prefix + row.name``.

        Rows named in ``fixed`` get variability ``fixed`` (settable only before
        ``exitInitializationMode``), the others ``tunable``. Start values are the defaults.
        """
        for row in table:
            name = prefix + row.name
            is_fixed = row.name in fixed
            self._values[name] = row.default
            self._rows[name] = (row, is_fixed)
            self._units[name] = row.unit
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed if is_fixed else Fmi2Variability.tunable,
                description=describe(row.description, row.unit),
                getter=partial(self._values.__getitem__, name),
                setter=partial(self._set_parameter, name)), nested=False)

    def register_inputs(self, signals) -> None:
        """Register real inputs (start value 0) from a :mod:`fmu_src.model.signals` list."""
        for s in signals:
            self._values[s.name] = 0.0
            self._units[s.name] = s.unit
            self.register_variable(_KIND[s.type](
                s.name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=describe(s.description, s.unit),
                getter=partial(self._values.__getitem__, s.name),
                setter=partial(self._set_input, s.name)), nested=False)
            if _KIND[s.type] is Real:
                self._real_input_vr[len(self.vars) - 1] = s.name
        self._input_names += tuple(s.name for s in signals)
        # the shim block's inputs (the Real ones, in registration order) as one tuple
        self._io_unpack_in = struct.Struct(f"{len(self._real_input_vr)}d").unpack_from
        names = self._input_names
        self._pick_inputs = (itemgetter(*names) if len(names) > 1
                             else lambda values: tuple(values[n] for n in names))

    def register_outputs(self, signals) -> None:
        """Register outputs (initial = calculated); reads go through :meth:`outputs`."""
        start = len(self._output_names)
        for i, s in enumerate(signals, start):
            kind = _KIND[s.type]
            self._units[s.name] = s.unit
            self.register_variable(kind(
                s.name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                variability=(Fmi2Variability.continuous if kind is Real
                             else Fmi2Variability.discrete),
                description=describe(s.description, s.unit),
                getter=partial(self._output, i),
                setter=partial(self._set_output, s.name)), nested=False)
            self._out_pos.setdefault(kind, {})[len(self.vars) - 1] = i
        self._output_names += tuple(s.name for s in signals)
        # the outputs into the shim block's doubles and back, in one call each
        block = struct.Struct(f"{len(self._output_names)}d")
        self._io_unpack_out, self._io_pack_out = block.unpack_from, block.pack_into
        self._output_kinds += tuple(_KIND[s.type] for s in signals)
        self._real_outputs = tuple(i for i, k in enumerate(self._output_kinds) if k is Real)
        reals = self._real_outputs
        self._pick_reals = (itemgetter(*reals) if len(reals) > 1
                            else lambda out: tuple(out[i] for i in reals))
        names = self._output_names
        self._pick_outputs = (itemgetter(*names) if len(names) > 1
                              else lambda res: tuple(res[n] for n in names))

    # ----------------------------------------------------------------- access
    def interface(self) -> dict[str, dict]:
        """Per registered variable: ``unit`` and, for parameters, ``min``, ``max``, ``start``.

        ``build_fmus.py`` writes these into ``modelDescription.xml``.
        """
        info = {}
        for var in self.vars.values():
            d = {"unit": self._units[var.name]}
            if var.name in self._rows:
                row = self._rows[var.name][0]
                d.update(min=row.min, max=row.max, start=row.default)
            info[var.name] = d
        return info

    def params(self, cls, prefix: str = ""):
        """The validated parameter namedtuple ``cls`` from the ``prefix``-ed parameters."""
        key = (cls, prefix)
        p = self._cache.get(key)
        if p is None:
            p = self._cache[key] = make_params(
                cls, **{r.name: self._values[prefix + r.name] for r in TABLES[cls]})
        return p

    def memo(self, key, fn, *args):
        """``fn(*args)``, computed once until a parameter changes (e.g. the polynomial)."""
        try:
            return self._cache[key]
        except KeyError:
            value = self._cache[key] = fn(*args)
            return value

    def value(self, name: str):
        """Current value of a parameter or input."""
        return self._values[name]

    def inputs(self) -> tuple:
        """Current input values in registration order."""
        return self._pick_inputs(self._values)

    # ----------------------------------------------------------------- logging, setters
    def _error(self, msg: str) -> None:
        if len(msg) > _MSG_MAX:  # a crafted state or input must not flood the host's log
            msg = msg[:_MSG_MAX] + " [...]"
        self.log(msg.replace("%", "%%"), Fmi2Status.error)

    def _reject(self, name: str, msg: str) -> None:
        self._rejected[name] = msg
        self._error(msg)

    def _accept(self, name: str, value) -> None:
        self._rejected.pop(name, None)
        self._values[name] = value

    def _set_parameter(self, name: str, value) -> None:
        row, fixed = self._rows[name]
        unit = f" {row.unit}" if row.unit != "1" else ""
        old = self._values[name]
        if fixed and self._initialized:
            self._reject(name, f"{name} is a fixed parameter: it can be set only before "
                               f"exitInitializationMode; {value!r}{unit} rejected, value kept "
                               f"at {old!r}{unit}")
            return
        try:
            v = row.check(value)  # the table's bounds (NaN is outside them)
        except ParameterError as exc:
            self._reject(name, f"{exc}; value kept at {old!r}{unit}")
            return
        self._accept(name, v)
        self._cache.clear()
        self._out = None
        self._fresh = True

    def _set_input(self, name: str, value) -> None:
        unit = self._units[name]
        try:
            v = float(value)
            ok = math.isfinite(v)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            self._reject(name, f"input {name} = {value!r} {unit} is not finite: allowed range "
                               f"(-inf, inf) {unit}; value kept at {self._values[name]!r} {unit}")
            return
        self._accept(name, v)
        self._fresh = True
        if self.OUTPUTS_DEPEND_ON_INPUTS:
            self._out = None

    def _set_output(self, name: str, value) -> None:
        self._reject(name, f"{name} is an output of {self.modelName}: it cannot be set "
                           f"({value!r} rejected; allowed: parameters and inputs)")

    def _output(self, i: int):
        return self.outputs()[i]

    # value access: never raise (an exception would be fmi2Fatal, see fmu_src.runtime.fmi_glue)
    def _get_plan(self, vrs, kind):
        """``(picker, conversion)`` for reading the outputs ``vrs`` of ``kind`` from the
        output tuple, or None if one of them is not such an output (made once per list of
        references; the master reads the same lists every step)."""
        pos_of = self._out_pos.get(kind)
        if pos_of is None:
            return None
        try:
            pos = [pos_of[vr] for vr in vrs]
        except (KeyError, TypeError):
            return None
        if not pos:
            return None
        if len(pos) == 1:
            i = pos[0]

            def pick(out):
                return (out[i],)
        else:
            pick = itemgetter(*pos)
        # Real outputs are finite numbers (checked in outputs()); pythonfmu converts them
        return pick, (None if kind is Real else _CONVERT[kind])

    def _get(self, vrs, kind):
        key = (kind, tuple(vrs))
        plan = self._get_plans.get(key)
        if plan is None:
            plan = self._get_plan(vrs, kind)
            if plan is not None:
                self._get_plans[key] = plan
        if plan is not None:  # fast path of the per-step calls: outputs only
            out = self._out if self._out is not None else self.outputs()
            pick, conv = plan
            return list(pick(out)) if conv is None else list(map(conv, pick(out)))
        conv, out = _CONVERT[kind], []
        for vr in vrs:
            var = self.vars.get(vr)
            if isinstance(var, kind):
                out.append(conv(var.getter()))
            else:
                self._error(self._bad_reference("get", vr, kind))
                out.append(_NULL[kind])
        return out

    def _set_plan(self, vrs):
        """Input names of the Real value references ``vrs``, or None if one is not a Real
        input (made once per list of references)."""
        try:
            names = tuple(self._real_input_vr[vr] for vr in vrs)
        except (KeyError, TypeError):
            return None
        return names or None

    def _set(self, vrs, values, kind):
        if kind is Real:  # fast path of the per-step calls: floats to Real inputs
            key = tuple(vrs)
            names = self._set_plans.get(key)
            if names is None:
                names = self._set_plan(key)
                if names is not None:
                    self._set_plans[key] = names
            if names is not None and len(names) == len(values):
                vals = self._values
                if self._shim:  # the shim let only finite Reals through
                    for name, v in zip(names, values):
                        vals[name] = v
                    done = True
                else:
                    try:
                        batch = [float(v) for v in values]
                    except (TypeError, ValueError):
                        batch = None
                    done = batch is not None and all(map(math.isfinite, batch))
                    if done:
                        for name, v in zip(names, batch):
                            vals[name] = v
                if done:
                    rejected = self._rejected
                    if rejected:  # a valid value of a rejected input clears its rejection
                        for name in names:
                            rejected.pop(name, None)
                    self._fresh = True
                    if self.OUTPUTS_DEPEND_ON_INPUTS:
                        self._out = None
                    return
        for vr, value in zip(vrs, values):
            var = self.vars.get(vr)
            if isinstance(var, kind):
                var.setter(value)
            else:
                self._reject(f"valueReference {vr}", self._bad_reference("set", vr, kind, value))

    def _bad_reference(self, op, vr, kind, value=None) -> str:
        valid = [r for r, v in self.vars.items() if isinstance(v, kind)]
        what = f" = {value!r}" if op == "set" else ""
        return (f"{op}{kind.__name__}: valueReference {vr!r}{what} is not a {kind.__name__} "
                f"variable of {self.modelName}; allowed references: {valid}")

    # the per-step calls: a plan made once per list of references, then no further lookups;
    # the list a call gave last is compared first (a master reads and writes the same lists
    # every step), which needs neither a tuple nor a hash of it
    def _get_kind(self, vrs, kind, cast):
        flags = self._io_flags
        if flags is not None and flags[IO_DIRTY]:  # inputs the shim stored: take them
            self._io_sync()
        last = self._last_get[kind]
        if vrs == last[0]:
            pick = last[1]
        else:
            plan = self._get_plans.get((kind, tuple(vrs)))
            if plan is None:
                return self._get(vrs, kind)
            pick = plan[0]
            self._last_get[kind] = (list(vrs), pick)
        out = self._out
        values = pick(out if out is not None else self.outputs())
        return list(values) if cast is None else list(map(cast, values))

    def get_real(self, vrs):
        read = self._direct_read
        if read is not None and self._io_flags[IO_DIRTY]:
            out = read(vrs)
            if out is not None:
                return out
        return self._get_kind(vrs, Real, None)

    def get_integer(self, vrs):
        return self._get_kind(vrs, Integer, int)

    def get_boolean(self, vrs):
        return self._get_kind(vrs, Boolean, bool)

    def get_string(self, vrs):
        if self._io_flags is not None:
            self._io_sync()
        return self._get(vrs, String)

    def set_real(self, vrs, values):
        if self._io_flags is not None:  # after the inputs the shim stored, before the block
            self._io_sync()
            self._set_real(vrs, values)
            self._io_after(inputs=True)
        else:
            self._set_real(vrs, values)

    def _set_real(self, vrs, values):
        if self._shim and not self._rejected:  # shim-checked finite Reals: just store them
            last = self._last_set_real
            if vrs == last[0]:
                names = last[1]
            else:
                names = self._set_plans.get(tuple(vrs))
                if names is not None:
                    self._last_set_real = (list(vrs), names)
            if names is not None and len(names) == len(values):
                any(map(self._values.__setitem__, names, values))  # see _io_sync
                self._fresh = True
                if self.OUTPUTS_DEPEND_ON_INPUTS:
                    self._out = None
                return
        self._set(vrs, values, Real)

    def set_integer(self, vrs, values):
        self._set_io(vrs, values, Integer)

    def set_boolean(self, vrs, values):
        self._set_io(vrs, values, Boolean)

    def set_string(self, vrs, values):
        self._set_io(vrs, values, String)

    def _set_io(self, vrs, values, kind):
        if self._io_flags is not None:
            self._io_sync()
            self._set(vrs, values, kind)
            self._io_after(inputs=True)
        else:
            self._set(vrs, values, kind)

