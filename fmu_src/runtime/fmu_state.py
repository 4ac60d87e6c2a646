"""The FMU state of golfrig's FMU classes (:mod:`fmu_src.runtime.fmi_glue`): what a saved
state holds, its serialized form (header, length, CRC-32, JSON: :func:`state_to_bytes`,
:func:`state_from_bytes`) and :class:`SavedState`, the glue's fmi2Get/Set/Serialize/
DeSerializeFMUstate, which checks a restored state field by field and never raises."""

from __future__ import annotations

import json
import math
import struct
import zlib


def _freeze(value):
    """Lists (from a JSON round trip of an FMU state) back to tuples, recursively."""
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


# ---------------------------------------------------------------- serialized FMU state
#: Serialized FMU state: a 20-byte header, then the state as UTF-8 JSON (floats as repr:
#: the round trip is bit-identical). Header (little endian): magic b"GRFU", format version
#: (uint16), reserved 0 (uint16), payload length [bytes] (uint64), CRC-32 (zlib) of the
#: payload (uint32). The CRC detects truncation and corruption, not forgery: a payload is
#: also checked field by field before it is restored (:meth:`GlueSlave._set_fmu_state`).
STATE_MAGIC = b"GRFU"
STATE_VERSION = 1
STATE_HEADER = struct.Struct("<4sHHQI")
STATE_MAX_BYTES = 1 << 20  # a golfrig state is < 2 kB; more is not a state of ours


class InvalidState(dict):
    """What :meth:`GlueSlave._fmu_state_from_bytes` returns for bytes that are not a valid
    serialized state: ``{"invalid": reason}``. pythonfmu hands it back to ``_set_fmu_state``,
    which refuses it with that reason (nothing may raise on the way: see
    :mod:`fmu_src.runtime.fmi_glue`)."""


def state_to_bytes(state) -> bytes:
    """Header + JSON payload of ``state`` (a dict of JSON-able values); never raises (an
    unserializable state gives a header-only blob that deserializes as invalid)."""
    try:
        payload = json.dumps(state, separators=(",", ":")).encode("utf-8")
    except Exception:  # never let an exception reach pythonfmu's wrapper
        payload = b""
    return STATE_HEADER.pack(STATE_MAGIC, STATE_VERSION, 0, len(payload),
                             zlib.crc32(payload)) + payload


def state_from_bytes(data):
    """The state dict of a blob made by :func:`state_to_bytes`, or an :class:`InvalidState`
    saying what is wrong with it; never raises."""
    try:
        data = bytes(data)
        n = len(data)
        h = STATE_HEADER.size
        if n < h:
            return InvalidState(invalid=f"{n} bytes is shorter than the {h}-byte header of "
                                        f"a golfrig FMU state")
        magic, version, _, length, crc = STATE_HEADER.unpack_from(data)
        if magic != STATE_MAGIC:
            return InvalidState(invalid=f"magic {magic!r} is not {STATE_MAGIC!r}: not a "
                                        f"golfrig FMU state")
        if version != STATE_VERSION:
            return InvalidState(invalid=f"format version {version} is not the supported "
                                        f"{STATE_VERSION}")
        if length != n - h or length > STATE_MAX_BYTES:
            return InvalidState(invalid=f"payload length {length} bytes in the header, "
                                        f"{n - h} bytes present (allowed: equal, at most "
                                        f"{STATE_MAX_BYTES}): truncated or padded")
        payload = data[h:]
        if zlib.crc32(payload) != crc:
            return InvalidState(invalid=f"CRC-32 of the payload is {zlib.crc32(payload):#010x},"
                                        f" the header says {crc:#010x}: corrupted")
        state = json.loads(payload.decode("utf-8"))
        if not isinstance(state, dict) or isinstance(state.get("invalid"), str):
            return InvalidState(invalid=f"the payload is a JSON {type(state).__name__}, "
                                        f"not a golfrig state object")
        return state
    except Exception as exc:  # RecursionError, UnicodeDecodeError, JSONDecodeError, ...
        return InvalidState(invalid=f"the payload does not decode: {type(exc).__name__}")



class SavedState:
    """FMU state save and restore of :class:`fmu_src.runtime.fmi_glue.GlueSlave` (a mixin
    of it: the instance's parameters, inputs, flags and ``STATE_ATTRS``)."""

    def _get_fmu_state(self):
        """Everything that defines the instance's future: parameters, inputs, pending
        rejections, time, step count, initialization flag and ``STATE_ATTRS``.

        Caches (parameter tuples, memo, outputs) are not saved: they are pure functions of
        the saved values and are recomputed, bit-identically, after a restore. Inputs the
        shim stored in its I/O block are taken first: they are part of the state.
        """
        if self._io_flags is not None:
            self._io_sync()
        self._pull_state()
        return {"model": self.modelName, "values": dict(self._values),
                "rejected": dict(self._rejected), "initialized": self._initialized,
                "time": self._time, "n_steps": self._n_steps,
                "attrs": {a: getattr(self, a) for a in self.STATE_ATTRS}}

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        """fmi2SerializeFMUstate (pythonfmu calls it on the class): see :func:`state_to_bytes`."""
        return state_to_bytes(state)

    @staticmethod
    def _fmu_state_from_bytes(data):
        """fmi2DeSerializeFMUstate (on the class, so nothing can be logged here): a state
        dict, or an :class:`InvalidState` that :meth:`_set_fmu_state` refuses with its
        reason. Never raises: pythonfmu would report fmi2Fatal, drop the instance and pass
        the exception's text (with the bytes in it) to the host's logger as a printf format."""
        return state_from_bytes(data)

    def _check_state(self, state):
        """``(values, attrs, flags)`` of a saved state, each field checked; raises
        ``ValueError``/``KeyError``/``TypeError`` naming the bad field."""
        if isinstance(state, InvalidState):
            raise ValueError(f"the serialized state was rejected: {state['invalid']}")
        if not isinstance(state, dict):
            raise TypeError(f"the state is a {type(state).__name__}, not a dict")
        if state["model"] != self.modelName:
            raise ValueError(f"the state belongs to {state['model']!r}")
        values = {}
        for k in self._values:
            v = state["values"][k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError(f"values[{k!r}] = {v!r} is not a number")
            if k in self._rows:
                v = self._rows[k][0].check(v)  # the table's bounds
            elif not math.isfinite(v):
                raise ValueError(f"input {k} = {v!r} is not finite")
            values[k] = float(v)
        rejected = state["rejected"]
        if not (isinstance(rejected, dict)
                and all(isinstance(m, str) for m in rejected.values())):
            raise TypeError("rejected is not a mapping of variable names to messages")
        time, n_steps = state["time"], state["n_steps"]
        if isinstance(time, bool) or not isinstance(time, (int, float)) \
                or not math.isfinite(time):
            raise ValueError(f"time = {time!r} s is not a finite number")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 0:
            raise ValueError(f"n_steps = {n_steps!r} is not a count")
        if not isinstance(state["initialized"], bool):
            raise TypeError(f"initialized = {state['initialized']!r} is not a boolean")
        attrs = {a: _freeze(state["attrs"][a]) for a in self.STATE_ATTRS}
        problem = self._check_state_attrs(attrs)
        if problem:
            raise ValueError(problem)
        return values, attrs, (dict(rejected), state["initialized"], float(time), n_steps)

    def _check_state_attrs(self, attrs) -> str | None:
        """Subclass hook: why the restored ``STATE_ATTRS`` values are invalid, or None."""
        return None

    def _set_fmu_state(self, state):
        if self._io_flags is not None:  # inputs set before the restore are overwritten by it
            self._io_sync()
            self._restore_fmu_state(state)
            self._io_after(inputs=True)
        else:
            self._restore_fmu_state(state)

    def _restore_fmu_state(self, state):
        try:
            values, attrs, flags = self._check_state(state)
        except Exception as exc:  # never let an exception reach pythonfmu's wrapper
            self._error(f"setFMUstate: not a valid {self.modelName} state, instance left "
                        f"unchanged: {type(exc).__name__}: {exc}")
            return
        self._values.update(values)  # in place: the getters hold this dict
        self._rejected, self._initialized, self._time, self._n_steps = flags
        for a, v in attrs.items():
            setattr(self, a, v)
        self._state_restored()
        self._cache.clear()
        self._out = self._out_error = None
