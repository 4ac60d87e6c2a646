"""golfrig's C shim (``native/golfrig_shim.c``) in front of the Python side of an FMU: whether
it is there (:func:`shim_in_front`), the layout of its shared I/O block (``IO_*``,
:func:`shim_io`) and :class:`SharedIO`, the glue's side of that block: mapping the
inputs and outputs into it, taking the inputs the shim stored, publishing outputs and
keeping the block current (see :mod:`fmu_src.runtime.fmi_glue`, "The thinnest path")."""

from __future__ import annotations

import ctypes
import math
import os
import sys


def _shim_library(resources, model_identifier: str):
    """The loaded shim library in front of an instance of ``model_identifier`` whose
    resources folder is ``resources`` (see :func:`shim_in_front`), or None. Never raises."""
    if not resources or not sys.platform.startswith("linux") or not model_identifier:
        return None
    try:
        res = os.fspath(resources)
        if res.startswith("file://"):
            res = res[len("file://"):]
        res = os.path.normpath(res)
        lib_dir = os.path.join(os.path.dirname(res), "binaries", "linux64")
        shim = os.path.join(lib_dir, f"{model_identifier}.so")
        if not os.path.isfile(os.path.join(lib_dir, f"{model_identifier}_pythonfmu.so")):
            return None
        with open(os.path.join(res, "golfrig_build.txt"), encoding="utf-8") as f:
            if "shim = true" not in f.read():
                return None
        lib = ctypes.CDLL(shim, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)  # OSError: not loaded
        if hasattr(lib, "fmi2DoStep") and not hasattr(lib, "finalizePythonInterpreter"):
            return lib
        return None
    except Exception:  # noqa: BLE001 - never let an exception reach pythonfmu's wrapper
        return None


#: The shim's I/O block (``gr_io`` in ``native/golfrig_shim.c``): eight int32 (size,
#: enabled, feedthrough, outputs_valid, inputs_dirty, computed, law_n_out, reserved), five
#: pointers (the core's output function and its packed arguments pc, pm, poly, prev), the
#: input and output positions of value references 0 .. IO_NVR - 1 (int16, 1 + index, 0:
#: not mapped), then IO_N doubles of inputs and IO_N of outputs.
IO_NVR, IO_N = 512, 32
IO_ENABLED, IO_FEEDTHROUGH, IO_VALID, IO_DIRTY, IO_COMPUTED, IO_LAW_N = 1, 2, 3, 4, 5, 6
IO_LAW, IO_PC, IO_PM, IO_POLY, IO_PREV = range(5)
_IO_HEADER = 8 * 4 + 5 * 8
_IO_IN = _IO_HEADER + 2 * IO_NVR * 2
_IO_SIZE = _IO_IN + 2 * IO_N * 8


def shim_io(lib):
    """``(flags, in_pos, out_pos, inputs, outputs, law)``: ctypes views of the I/O block the
    shim ``lib`` hands to the instance it is making (``golfrig_shim_io``), or None (no
    such shim, not called while an instance is made, a block of another size). Only from
    a slave's ``__init__``. Never raises."""
    try:
        fn = getattr(lib, "golfrig_shim_io", None)
        if fn is None:
            return None
        fn.restype = ctypes.c_void_p
        fn.argtypes = []
        addr = fn()
        if not addr:
            return None
        flags = (ctypes.c_int32 * 8).from_address(addr)
        if flags[0] != _IO_SIZE:
            return None
        return (flags, (ctypes.c_int16 * IO_NVR).from_address(addr + _IO_HEADER),
                (ctypes.c_int16 * IO_NVR).from_address(addr + _IO_HEADER + 2 * IO_NVR),
                (ctypes.c_double * IO_N).from_address(addr + _IO_IN),
                (ctypes.c_double * IO_N).from_address(addr + _IO_IN + 8 * IO_N),
                (ctypes.c_void_p * 5).from_address(addr + 8 * 4))
    except Exception:  # noqa: BLE001 - never let an exception reach pythonfmu's wrapper
        return None


def shim_in_front(resources, model_identifier: str) -> bool:
    """Whether golfrig's C shim (``native/``) is the FMI front end of an instance of
    ``model_identifier`` whose resources folder is ``resources``: the FMU's build record
    says it was shimmed, pythonfmu's own library lies beside the shim as
    ``<id>_pythonfmu.so``, and the shim, ``binaries/linux64/<id>.so`` of the same folder,
    is loaded in this process (``dlopen`` with ``RTLD_NOLOAD``: nothing is loaded here) and
    is not pythonfmu's library (it does not export ``finalizePythonInterpreter``). Then
    every call reaching the Python side went through the shim's checks of value
    references, types, finiteness, ranges and the FMI state. Never raises; False when in
    doubt (the Python side then keeps every check)."""
    return _shim_library(resources, model_identifier) is not None


class SharedIO:
    """The shim's I/O block as :class:`fmu_src.runtime.fmi_glue.GlueSlave` uses it (a mixin
    of it: ``_io`` and ``_io_flags`` are None without a block, and every method here then
    does nothing)."""

    def _publish_quiet(self) -> None:
        """:meth:`outputs` computed now and published to the shim's I/O block if that
        succeeds; on any failure nothing happens (no message: the outputs stay stale and
        the read that needs them computes them, logs and reports as :meth:`outputs`)."""
        flags = self._io_flags
        flags[IO_VALID] = 0
        try:
            out = self._compute_outputs()
            if type(out) is not tuple or len(out) != len(self._output_names) \
                    or not math.isfinite(sum(self._pick_reals(out))):
                return
        except Exception:  # noqa: BLE001 - reported where the outputs are read
            return
        self._out, self._out_error = out, None
        self._io_pack_out(self._io[4], 0, *out)
        flags[IO_VALID] = 1

    def _io_enable(self) -> None:
        """Map the inputs and outputs into the shim's I/O block (once) and let the shim
        serve them while this instance is initialized with no pending rejection."""
        flags = self._io_flags
        if flags is None:
            return
        if not self._io_names:
            _, in_pos, out_pos = self._io[:3]
            names = tuple(self._real_input_vr.values())
            if len(names) > IO_N or len(self._output_names) > IO_N:
                self._io = self._io_flags = None  # too big for the block: no shared I/O
                self._direct_step = self._direct_read = None  # (they work on the block)
                return
            for vr, name in self._real_input_vr.items():
                if 0 <= vr < IO_NVR:
                    in_pos[vr] = names.index(name) + 1
            for pos_of in self._out_pos.values():
                for vr, i in pos_of.items():
                    if 0 <= vr < IO_NVR:
                        out_pos[vr] = i + 1
            flags[IO_FEEDTHROUGH] = int(self.OUTPUTS_DEPEND_ON_INPUTS)
            self._io_names = names
        self._io_after(inputs=True)

    def _io_after(self, inputs: bool = False) -> None:
        """At the end of every call here that can change the outputs or the refusals:
        the block's outputs are valid iff the cached ones are (every computation of them
        publishes them: :meth:`outputs`), and the shim may serve calls iff this instance
        is initialized with no pending rejection. ``inputs``: the call may have set inputs
        here; the block's inputs are made the current ones again (they always are: a
        compiled core may read them there)."""
        flags = self._io_flags
        if flags is not None:
            flags[IO_COMPUTED] = 0  # taken by _io_sync, or not from the current inputs
            if self._io_law is not None:
                self._io_law()
            if inputs and self._io_names:
                values = self._values
                self._io[3][:len(self._io_names)] = [values[k] for k in self._io_names]
            flags[IO_VALID] = int(self._out is not None and self._out_error is None)
            flags[IO_ENABLED] = int(self._initialized and not self._rejected)

    def _io_sync(self) -> None:
        """Take the inputs the shim stored in its I/O block since the last call here."""
        flags = self._io_flags
        if flags is not None and flags[IO_DIRTY]:
            flags[IO_DIRTY] = 0
            # any(map(setitem)): a third of dict.update(zip(...))'s time for a few items
            any(map(self._values.__setitem__, self._io_names, self._io_unpack_in(self._io[3])))
            self._fresh = True
            if self.OUTPUTS_DEPEND_ON_INPUTS:
                if flags[IO_COMPUTED]:  # the shim computed them from these inputs
                    flags[IO_COMPUTED] = 0
                    self._out = self._io_unpack_out(self._io[4])
                    self._out_error = None
                else:
                    self._out = None
                    flags[IO_VALID] = 0

    def _io_views(self) -> None:
        """``_io_in``, ``_io_out``: the shim's I/O block's input and output arrays as
        memoryviews of doubles, for a subclass's direct step or read (item stores and
        loads without ctypes' per-item conversion)."""
        self._io_in = memoryview(self._io[3]).cast("B").cast("d")
        self._io_out = memoryview(self._io[4]).cast("B").cast("d")

