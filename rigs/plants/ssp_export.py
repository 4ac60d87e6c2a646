"""The plan travels with the FMUs: a golfrig run as an SSP 1.0 package (``.ssp``).

:func:`write_ssp` zips

* ``SystemStructure.ssd``: one system ``golfrig_swing`` with the two components, ``plant``
  (``resources/plant.fmu``, golfrig's or a vendor's) and ``controller``
  (``resources/controller.fmu``), their connectors and the six connections of
  :data:`fmu_src.model.signals.CONNECTIONS` (the other outputs are connectors too, unconnected,
  so that a tool can record them). For a vendor plant the connections carry the
  mapping's ``ssc:LinearTransformation`` (``suppressUnitConversion="true"``: the factor is
  the whole conversion, as in :func:`rigs.plants.mapping.dump_mapping`) and name the vendor's
  variables. ``ssd:DefaultExperiment`` gives the run's start and stop time; the macro step
  is an annotation (SSP 1.0 has no step field), one per host that reads one: on the
  system, OpenModelica's ``org.openmodelica`` ``oms:FixedStepMaster description="oms-ma"
  stepSize`` (OMSimulator builds the system, weakly coupled, from it and aborts without
  it); on the experiment, OSP's ``com.opensimulationplatform`` ``osp:FixedStepAlgorithm
  baseStepSize`` (read by libcosim) and golfrig's own ``org.golfrig.run`` (``stepSize``
  and a note naming the plan).
* ``resources/plant.ssv`` and ``resources/controller.ssv``: the run's parameter sets, one
  per component, bound on the component (names are the FMU's variables, the form every
  SSP tool reads; libcosim reads component bindings only): every parameter of the run, the
  plant's (golfrig's parameter set, or the mapping's vendor parameters) and the
  controller's (gains, ``v_x``, ``theta_f``, the **planned** ``E_margin``, the model
  ``model.<name>``). Every value is written with ``repr`` (round-trip exact) and the type
  the FMU declares.

Why hand-written: the project's Python environment has no SSP writer (fmpy reads SSP but
does not write it; the SSP libraries on PyPI are readers, modelling front ends or need a
JVM/.NET runtime), and the subset needed is the one :mod:`rigs.plants.mapping` already writes
and reads; this module reuses its namespaces, MIME types and number format.

Running it: an SSP tool that applies component parameter bindings and steps both FMUs at
the annotated step. Measured on the 6 s swing (docs/interop.md, scripts/interop_table.py):

* OMSimulator 3.0 (``OMSimulator --stopTime=6 --resultFile=res.mat run.ssp``, unedited)
  copies outputs to inputs along the dependency graph after each step, so the plant gets
  the command of the state it is in: golfrig's Gauss-Seidel order, ``golfrig swing``'s
  default. It reproduces that swing's finish angle and impact speed to round-off (4e-14
  m/s), with the pythonfmu FMUs (the shim finds Python through ``GOLFRIG_PYTHON`` or
  ``PATH``) and with the native FMUs; :mod:`rigs.plants.omsimulator` runs it. It ignores
  ``ssc:LinearTransformation`` (OMSimulator issue 1560): a vendor plant whose mapping
  needs factors or offsets does not run right in it.
* libcosim (``libcosimpy``, ``CosimExecution.from_ssp_file``) reads the package, its
  bindings and transformations, and steps with golfrig's ``coupling="jacobi"`` timing
  (every FMU steps, then outputs are copied: one step of input delay): it reproduces
  golfrig's Jacobi master to round-off (6e-14 m/s in the impact speed), vendor plants
  included.
* fmpy's ``fmpy.ssp.simulation.simulate_ssp`` is a basic Jacobi loop whose connectors
  start at 0 and which ignores the package's bindings and transformations (pass the
  ``.ssv`` sets as ``parameter_set``, names prefixed ``plant.``/``controller.``): golfrig's
  own plant runs to within its zero start (7e-3 m/s), a vendor plant needing
  transformations does not run right.

A Jacobi tool differs from the Gauss-Seidel swing by the one-step delay (0.5 m/s at
h = 1 ms, tests/packaging/test_libcosim.py), not by anything in the package.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from fmu_src.model.signals import CONNECTIONS, CONTROLLER_OUTPUTS, PLANT_OUTPUTS
from rigs.plants.mapping import FMU_MIME, PARAMETER_SET_MIME, SSC, SSD, SSV, _num

SSV_NAMES = {"plant": "resources/plant.ssv", "controller": "resources/controller.ssv"}
ANNOTATION = "org.golfrig.run"
#: the namespace OMSimulator declares for its ``oms:`` annotations
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"


class SspError(ValueError):
    """The run cannot be written as an SSP package (the message names what and why)."""


def _variables(fmu) -> dict:
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    return {v.name: v for v in md.modelVariables}


def _kind(fmi_type: str) -> str:
    if fmi_type in ("Real", "Float64", "Float32"):
        return "Real"
    if fmi_type in ("Boolean",):
        return "Boolean"
    if fmi_type in ("String",):
        return "String"
    return "Integer"


def _value_xml(kind: str, value) -> str:
    if kind == "Real":
        return f'<ssv:Real value="{_num(value)}"/>'
    if kind == "Boolean":
        return f'<ssv:Boolean value="{"true" if value else "false"}"/>'
    if kind == "String":
        return f"<ssv:String value={quoteattr(str(value))}/>"
    if float(value) != int(value):
        raise SspError(f"{value!r} is not an integer")
    return f'<ssv:Integer value="{int(value)}"/>'


def parameter_set(params: dict, variables: dict, name: str) -> str:
    """The ``.ssv`` text of ``params`` (FMU variable -> value); ``variables``: the FMU's
    variables by name (for the types)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name={quoteattr(name)}>',
             "  <ssv:Parameters>"]
    for full, value in params.items():
        var = full
        v = variables.get(var)
        if v is None:
            raise SspError(f"parameter '{name}.{var}': the FMU has no variable '{var}'")
        if v.causality not in ("parameter", "input"):
            raise SspError(f"parameter '{full}': '{var}' has causality {v.causality}")
        try:
            xml = _value_xml(_kind(v.type), value)
        except (SspError, TypeError, ValueError):
            raise SspError(f"parameter '{full}' = {value!r} does not fit its type "
                           f"{v.type}") from None
        lines.append(f"    <ssv:Parameter name={quoteattr(full)}>{xml}</ssv:Parameter>")
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>"]
    return "\n".join(lines) + "\n"


def _openmodelica_system(h: float) -> list[str]:
    """The system's ``org.openmodelica`` annotation: OMSimulator builds a system only from
    it (without it: ``[NewSystem] internal error``, then a null-string abort). Its fixed-step
    master ``oms-ma`` (``description`` names it; without it the same abort) makes the
    system weakly coupled (co-simulation) and steps it at ``stepSize``. The ``oms:`` and
    ``ssc:`` prefixes are matched literally (not by namespace), so they are fixed here."""
    return ["    <ssd:Annotations>",
            '      <ssc:Annotation type="org.openmodelica">',
            f'        <oms:Annotations xmlns:oms="{OMS_NS}">',
            "          <oms:SimulationInformation>",
            f'            <oms:FixedStepMaster description="oms-ma" stepSize="{_num(h)}"/>',
            "          </oms:SimulationInformation>",
            "        </oms:Annotations>",
            "      </ssc:Annotation>",
            "    </ssd:Annotations>"]


def system_structure(connections, connectors, *, t_end: float, h: float,
                     name: str = "golfrig_swing", note: str = "") -> str:
    """The ``SystemStructure.ssd`` text.

    ``connections``: ``(src_comp, src_var, dst_comp, dst_var, factor, offset)``;
    ``connectors``: component -> [(variable, kind, type)].
    """
    q = quoteattr
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<ssd:SystemStructureDescription xmlns:ssd="{SSD}" xmlns:ssc="{SSC}"',
           f'    version="1.0" name={q(name)} generationTool="golfrig rigs.plants.ssp_export">',
           f"  <ssd:System name={q(name)}>",
           "    <ssd:Elements>"]
    for comp, conns in connectors.items():
        out.append(f'      <ssd:Component name={q(comp)} type="{FMU_MIME}" '
                   f'source="resources/{comp}.fmu">')
        out.append("        <ssd:Connectors>")
        for var, kind, typ in conns:
            out.append(f"          <ssd:Connector name={q(var)} kind={q(kind)}>"
                       f"<ssc:{typ}/></ssd:Connector>")
        out += ["        </ssd:Connectors>", "        <ssd:ParameterBindings>",
                f'          <ssd:ParameterBinding type="{PARAMETER_SET_MIME}" '
                f'source="{SSV_NAMES[comp]}"/>',
                "        </ssd:ParameterBindings>", "      </ssd:Component>"]
    out += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for sc, sv, dc, dv, factor, offset in connections:
        ends = (f"startElement={q(sc)} startConnector={q(sv)} endElement={q(dc)} "
                f"endConnector={q(dv)}")
        if (factor, offset) == (1.0, 0.0):
            out.append(f"      <ssd:Connection {ends}/>")
        else:
            out.append(f'      <ssd:Connection {ends} suppressUnitConversion="true">')
            out.append(f'        <ssc:LinearTransformation factor="{_num(factor)}" '
                       f'offset="{_num(offset)}"/>')
            out.append("      </ssd:Connection>")
    out += ["    </ssd:Connections>", *_openmodelica_system(h), "  </ssd:System>",
            f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{_num(t_end)}">',
            "    <ssd:Annotations>",
            # no attribute on osp:Algorithm: libcosim takes each of its XML children,
            # attributes included, for an algorithm
            '      <ssc:Annotation type="com.opensimulationplatform"',
            '          xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">',
            f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{_num(h)}"/>'
            "</osp:Algorithm>",
            "      </ssc:Annotation>",
            f'      <ssc:Annotation type="{ANNOTATION}">',
            f'        <golfrig:run xmlns:golfrig="urn:golfrig:run" stepSize="{_num(h)}"'
            f" note={q(note)}/>",
            "      </ssc:Annotation>",
            "    </ssd:Annotations>",
            "  </ssd:DefaultExperiment>",
            "</ssd:SystemStructureDescription>"]
    return "\n".join(out) + "\n"


def write_ssp(path, plant_fmu, controller_fmu, plant_params: dict, controller_params: dict,
              *, h: float, t_end: float, mapping=None, note: str = "") -> Path:
    """Write the run as an SSP package at ``path`` (atomically); returns the path.

    ``plant_params``/``controller_params``: FMU variable -> value (golfrig's names, or for a
    vendor plant with ``mapping`` the vendor's, normally ``mapping.parameters``). Raises
    :class:`SspError` for a parameter the FMU does not have or a value that does not fit.
    """
    from rigs.outputs.atomic import atomic_write_bytes

    variables = {"plant": _variables(plant_fmu), "controller": _variables(controller_fmu)}
    conns, used = [], {"plant": {}, "controller": {}}
    for (sc, sv), (dc, dv) in CONNECTIONS:
        factor, offset = 1.0, 0.0
        if mapping is not None:
            if sc == "plant":
                lk = mapping.outputs[sv]
                sv, factor, offset = lk.name, lk.scale, lk.offset
            else:
                lk = mapping.inputs[dv]
                dv, factor, offset = lk.name, lk.scale, lk.offset
        for comp, var, kind in ((sc, sv, "output"), (dc, dv, "input")):
            v = variables[comp].get(var)
            if v is None:
                raise SspError(f"the {comp} FMU has no variable '{var}'")
            used[comp][var] = (kind, _kind(v.type))
        conns.append((sc, sv, dc, dv, factor, offset))
    # the other outputs too (unconnected): an SSP tool can record them
    extra = {"controller": [s.name for s in CONTROLLER_OUTPUTS],
             "plant": ([lk.name for lk in mapping.outputs.values()] if mapping is not None
                       else [s.name for s in PLANT_OUTPUTS])}
    for comp, names in extra.items():
        for var in names:
            v = variables[comp].get(var)
            if v is not None and var not in used[comp] and v.causality == "output":
                used[comp][var] = ("output", _kind(v.type))
    connectors = {c: [(var, k, t) for var, (k, t) in vs.items()] for c, vs in used.items()}
    ssv = {"plant": parameter_set(plant_params, variables["plant"], "plant"),
           "controller": parameter_set(controller_params, variables["controller"],
                                       "controller")}
    ssd = system_structure(conns, connectors, t_end=t_end, h=h, note=note)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for comp, text in ssv.items():
            z.writestr(SSV_NAMES[comp], text)
        z.write(plant_fmu, "resources/plant.fmu")
        z.write(controller_fmu, "resources/controller.fmu")
    return atomic_write_bytes(Path(path), buf.getvalue())


def swing_ssp(path, sc, plant_fmu, controller_fmu, mapping=None, plant_params=None) -> Path:
    """:func:`write_ssp` of a planned :class:`rigs.plan.scenarios.Scenario` (its E_margin is in
    ``sc.pc`` after :func:`rigs.plan.scenarios.plan`). ``plant_params``: the plant FMU's
    parameters (default golfrig's set ``sc.pm``; a vendor plant: ``mapping.parameters``)."""
    from rigs.plan.scenarios import fmu_parameters

    pp, cp = fmu_parameters(sc)
    if mapping is not None or plant_params is not None:
        pp = dict(plant_params if plant_params is not None else mapping.parameters)
    note = (f"golfrig swing, {sc.mode} mode, v_x = {sc.pc.v_x} m/s, planned E_margin = "
            f"{sc.pc.E_margin!r}")
    return write_ssp(path, plant_fmu, controller_fmu, pp, cp, h=sc.h, t_end=sc.t_end,
                     mapping=mapping, note=note)
