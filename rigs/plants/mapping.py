"""Mapping a vendor's FMU onto golfrig's contract, read from an SSP 1.0 ``.ssd`` file.

A mapping says, for each contract signal (:mod:`rigs.plants.contract`), which vendor variable
carries it and with which linear conversion, and which vendor parameters to set::

    inputs:   vendor_value   = scale * contract_value + offset     (tau1, tau2)
    outputs:  contract_value = scale * vendor_value   + offset     (theta1, ..., optional)

The file is an SSP 1.0 System Structure Description (namespace
``http://ssp-standard.org/SSP1/SystemStructureDescription``), the subset golfrig reads:

* ``ssd:SystemStructureDescription`` (``version`` 1.x) with one ``ssd:System``. The
  system's ``ssd:Connectors`` are the **contract side**: connector names are contract
  signal names, ``kind`` is the contract causality, an optional ``ssc:Real unit`` must be
  the contract unit.
* ``ssd:Elements`` with exactly one ``ssd:Component`` (the vendor FMU; ``source`` its URI,
  ``type`` the FMU MIME type). Its ``ssd:Connectors`` are the vendor variables used.
* ``ssd:Connections``: each connects a system connector (no ``startElement`` or
  ``endElement`` on that end) to a component connector. The data flows by the connectors'
  ``kind`` (both ``input``: system -> component; both ``output``: component -> system),
  not by start/end. An optional ``ssc:LinearTransformation factor offset`` gives
  ``target = factor * source + offset``. Unless ``suppressUnitConversion="true"``, when
  both connectors declare a unit and they differ, the unit conversion (from the
  ``ssd:Units`` definitions, ``ssc:Unit``/``ssc:BaseUnit``) is applied first, as SSP 1.0
  specifies.
* ``ssd:ParameterBindings`` on the component (names as in the FMU) or on the system (names
  ``<component>.<variable>``), inline ``ssd:ParameterValues`` holding an
  ``ssv:ParameterSet`` (``ssv:Real``/``ssv:Integer``/``ssv:Boolean``/``ssv:String``), or
  ``source`` naming an ``.ssv`` file next to the ``.ssd``; ``prefix`` is honoured.

Not read (a :class:`MappingError` says so rather than ignoring it): nested systems,
signal dictionaries, several components, ``ssm:ParameterMapping``, Boolean/Integer/
Enumeration mapping transformations, ``sourceBase="component"``, ``.ssp`` archives.
Geometry and annotations are ignored. Two things the contract needs cannot be said in
SSP 1.0 and live in :mod:`rigs.plants.contract` instead: the sign convention/zero position of a
signal (SSP units carry no direction or datum, so a sign flip or an offset must be an
explicit LinearTransformation), and the capability flags of the FMU.

A component connector without a ``unit`` gets no automatic conversion here; an SSP tool
would take the FMU variable's unit instead. :func:`rigs.plants.check_plant.check_plant` reads the
FMU and reports that case (declare the unit, or set ``suppressUnitConversion``).

Errors name the file, the line and the element (``acme.ssd:42: ssd:Connection: ...``).
"""

from __future__ import annotations

import math
import re
import xml.parsers.expat as expat
from collections import namedtuple
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from fmu_src.model.params import PLANT_TABLE as _PLANT_TABLE
from rigs.plants import contract as _contract

Link = namedtuple("Link", "name scale offset")
Link.__doc__ = """A vendor variable carrying one contract signal, with its linear conversion.

name : str      vendor variable name
scale : float   inputs: vendor = scale*contract + offset; outputs: contract = scale*vendor + offset
offset : float  in the target's unit
"""

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
_PREFIX = {SSD: "ssd", SSC: "ssc", SSV: "ssv"}
FMU_MIME = "application/x-fmu-sharedlibrary"
PARAMETER_SET_MIME = "application/x-ssp-parameter-set"
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


class MappingError(ValueError):
    """A mapping file golfrig cannot use; the message names the file, line and element."""

    def __init__(self, message: str, path=None, node=None, line=None):
        self.path, self.line = path, getattr(node, "line", line)
        self.element = node.label if node is not None else None
        where = f"{path}" if path is not None else "<mapping>"
        if self.line is not None:
            where += f":{self.line}"
        if self.element:
            where += f": {self.element}"
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True)
class Mapping:
    """A vendor FMU mapped onto the contract of ``role``; see the module docstring.

    The master reads ``parameters``, ``inputs`` and ``outputs``; the rest is for the
    checker's messages.
    """

    parameters: dict = field(default_factory=dict)   # vendor variable -> value
    inputs: dict = field(default_factory=dict)       # contract input -> Link
    outputs: dict = field(default_factory=dict)      # contract output -> Link
    role: str = "plant"
    component: str = "plant"                         # ssd:Component name
    source: str | None = None                        # its source URI (the FMU)
    path: str | None = None                          # the .ssd file
    vendor_units: dict = field(default_factory=dict)   # vendor connector -> declared unit
    vendor_types: dict = field(default_factory=dict)   # vendor connector -> declared type
    unit_unresolved: tuple = ()       # contract signals whose vendor unit was not declared
    parameter_units: dict = field(default_factory=dict)  # vendor parameter -> ssv unit
    lines: dict = field(default_factory=dict)        # contract signal -> line of its connection
    model: dict = field(default_factory=dict)        # golfrig plant parameter -> value
    model_links: dict = field(default_factory=dict)  # golfrig plant parameter -> Link (vendor)

    def link(self, name: str) -> Link | None:
        """The Link of contract signal ``name`` (input or output), or ``None``."""
        return self.inputs.get(name) or self.outputs.get(name)

    def to_vendor(self, name: str, value: float) -> float:
        """Contract input ``name`` [contract unit] as the vendor's value."""
        link = self.inputs[name]
        return link.scale * value + link.offset

    def to_contract(self, name: str, value: float) -> float:
        """Vendor value of contract output ``name`` in the contract's unit."""
        link = self.outputs[name]
        return link.scale * value + link.offset

    def fmu_path(self) -> Path | None:
        """The component's source resolved against the .ssd's folder (may not exist)."""
        if self.source is None:
            return None
        base = Path(self.path).parent if self.path else Path.cwd()
        return base / self.source


def identity_mapping(role: str = "plant") -> Mapping:
    """Every contract signal of ``role`` on the variable of the same name, unscaled."""
    sigs = _contract.contract(role)
    return Mapping(inputs={s.name: Link(s.name, 1.0, 0.0) for s in sigs
                           if s.causality == "input"},
                   outputs={s.name: Link(s.name, 1.0, 0.0) for s in sigs
                            if s.causality == "output"},
                   role=role)


# ------------------------------------------------------------------ a line-aware XML tree

@dataclass
class _Node:
    ns: str
    tag: str
    attrib: dict
    line: int
    children: list = field(default_factory=list)

    @property
    def label(self) -> str:
        p = _PREFIX.get(self.ns)
        return f"{p}:{self.tag}" if p else (f"{{{self.ns}}}{self.tag}" if self.ns else self.tag)

    def all(self, ns: str, tag: str) -> list:
        return [c for c in self.children if c.ns == ns and c.tag == tag]


def _parse_xml(data: bytes, path) -> _Node:
    """Parse ``data`` into :class:`_Node` s that remember their line (expat positions)."""
    parser = expat.ParserCreate(namespace_separator=" ")
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list = []
    root: list = []

    def split(name):
        ns, _, local = name.rpartition(" ")
        return ns, local

    def start(name, attrs):
        ns, local = split(name)
        node = _Node(ns, local, {split(k)[1] if split(k)[0] == "" else k: v
                                 for k, v in attrs.items()}, parser.CurrentLineNumber)
        (stack[-1].children if stack else root).append(node)
        stack.append(node)

    def end(_name):
        stack.pop()

    def no_entities(*_args):
        raise MappingError("entity declarations are not allowed in a mapping file", path)

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.EntityDeclHandler = no_entities
    try:
        parser.Parse(data, True)
    except expat.ExpatError as e:
        raise MappingError(f"not well-formed XML: {expat.errors.messages[e.code]} "
                           f"(column {e.offset + 1})", path, line=e.lineno) from None
    except LookupError as e:  # the XML declaration names an encoding Python does not know
        raise MappingError(f"the XML declaration's encoding cannot be read ({e}); SSP "
                           f"files are UTF-8", path, line=1) from None
    return root[0]


# ------------------------------------------------------------------ reading helpers

class _Reader:
    def __init__(self, path):
        self.path = path

    def error(self, msg, node=None):
        return MappingError(msg, self.path, node)

    def attr(self, node, name, default=None, required=False):
        if name in node.attrib:
            return node.attrib[name]
        if required:
            raise self.error(f"missing required attribute '{name}'", node)
        return default

    def number(self, node, name, default):
        text = self.attr(node, name)
        if text is None:
            return default
        try:
            v = float(text)
        except ValueError:
            raise self.error(f"{name} = {text!r} is not a number", node) from None
        if not math.isfinite(v):
            raise self.error(f"{name} = {text!r} must be finite", node)
        return v

    def boolean(self, node, name, default):
        text = self.attr(node, name)
        if text is None:
            return default
        if text.strip() in ("true", "1"):
            return True
        if text.strip() in ("false", "0"):
            return False
        raise self.error(f"{name} = {text!r} is not an xs:boolean (true/false/1/0)", node)

    def one(self, node, ns, tag, required=True):
        found = node.all(ns, tag)
        if len(found) > 1:
            raise self.error(f"more than one {_PREFIX[ns]}:{tag} (second at line "
                             f"{found[1].line})", node)
        if not found:
            if required:
                raise self.error(f"missing {_PREFIX[ns]}:{tag}", node)
            return None
        return found[0]

    def connector_type(self, conn):
        """(type, unit) declared inside a connector, or (None, None)."""
        types = [c for c in conn.children if c.ns == SSC and c.tag in _TYPES]
        if len(types) > 1:
            raise self.error("more than one type element", conn)
        if not types:
            return None, None
        return types[0].tag, types[0].attrib.get("unit")

    def units(self, root) -> dict:
        out = {}
        units = self.one(root, SSD, "Units", required=False)
        if units is None:
            return out
        for u in units.all(SSC, "Unit"):
            name = self.attr(u, "name", required=True)
            base = self.one(u, SSC, "BaseUnit")
            exps = {}
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                text = base.attrib.get(k, "0")
                if not re.fullmatch(r"[+-]?\d+", text.strip()):
                    raise self.error(f"{k} = {text!r} is not an integer exponent", base)
                exps[k] = int(text)
            if name in out:
                raise self.error(f"unit '{name}' defined twice", u)
            out[name] = _contract.BaseUnit(**exps, factor=self.number(base, "factor", 1.0),
                                           offset=self.number(base, "offset", 0.0))
        return out


def _parameter_set(r: _Reader, pset, prefix, params, units, owner):
    if pset.ns != SSV or pset.tag != "ParameterSet":
        raise r.error(f"expected ssv:ParameterSet (namespace {SSV}), found {pset.label}", pset)
    version = r.attr(pset, "version", required=True)
    if not re.fullmatch(r"1[.][0-9]+(-.*)?", version):
        raise r.error(f"version = {version!r}: golfrig reads SSP 1.x parameter sets", pset)
    plist = r.one(pset, SSV, "Parameters")
    for p in plist.all(SSV, "Parameter"):
        name = prefix + r.attr(p, "name", required=True)
        values = [c for c in p.children if c.ns == SSV and c.tag in _TYPES]
        if len(values) != 1:
            raise r.error(f"parameter '{name}' needs exactly one of ssv:Real, ssv:Integer, "
                          f"ssv:Boolean, ssv:String", p)
        v = values[0]
        if v.tag == "Real":
            value = r.number(v, "value", None)
            if value is None:
                raise r.error("missing required attribute 'value'", v)
            if "unit" in v.attrib:
                units[name] = v.attrib["unit"]
        elif v.tag == "Integer":
            text = r.attr(v, "value", required=True)
            if not re.fullmatch(r"[+-]?\d+", text.strip()):
                raise r.error(f"value = {text!r} is not an integer", v)
            value = int(text)
        elif v.tag == "Boolean":
            value = r.boolean(v, "value", None)
            if value is None:
                raise r.error("missing required attribute 'value'", v)
        elif v.tag == "String":
            value = r.attr(v, "value", required=True)
        else:
            raise r.error(f"ssv:{v.tag} parameters are not read by golfrig", v)
        if owner is not None:
            if not name.startswith(owner + "."):
                raise r.error(f"system-level parameter '{name}' must be named "
                              f"'{owner}.<variable>'", p)
            name = name[len(owner) + 1:]
        if name in params:
            raise r.error(f"parameter '{name}' bound twice", p)
        params[name] = value


def _bindings(r: _Reader, element, params, units, owner=None):
    pbs = r.one(element, SSD, "ParameterBindings", required=False)
    if pbs is None:
        return
    for pb in pbs.all(SSD, "ParameterBinding"):
        mime = r.attr(pb, "type", PARAMETER_SET_MIME)
        if mime != PARAMETER_SET_MIME:
            raise r.error(f"type = {mime!r}: golfrig reads {PARAMETER_SET_MIME} only", pb)
        if r.attr(pb, "sourceBase", "SSD") != "SSD":
            raise r.error("sourceBase='component' is not read by golfrig", pb)
        if pb.all(SSD, "ParameterMapping"):
            raise r.error("ssd:ParameterMapping is not read by golfrig: bind the FMU's own "
                          "names", pb.all(SSD, "ParameterMapping")[0])
        prefix = r.attr(pb, "prefix", "")
        source = r.attr(pb, "source")
        inline = r.one(pb, SSD, "ParameterValues", required=False)
        if source is not None and inline is not None:
            raise r.error("a ParameterBinding has either 'source' or inline "
                          "ssd:ParameterValues, not both", pb)
        if source is not None:
            base = Path(r.path).parent if r.path else Path.cwd()
            ssv_path = base / source
            try:
                data = ssv_path.read_bytes()
            except OSError as e:
                raise r.error(f"cannot read parameter set '{source}': {e.strerror}", pb) from None
            sub = _Reader(ssv_path)
            _parameter_set(sub, _parse_xml(data, ssv_path), prefix, params, units, owner)
        elif inline is not None:
            sets = [c for c in inline.children]
            if len(sets) != 1:
                raise r.error("ssd:ParameterValues must hold exactly one ssv:ParameterSet",
                              inline)
            _parameter_set(r, sets[0], prefix, params, units, owner)
        else:
            raise r.error("empty ParameterBinding: give 'source' or ssd:ParameterValues", pb)


def _connectors(r: _Reader, element):
    out = {}
    conns = r.one(element, SSD, "Connectors", required=False)
    for c in (conns.all(SSD, "Connector") if conns is not None else ()):
        name = r.attr(c, "name", required=True)
        kind = r.attr(c, "kind", required=True)
        if kind not in ("input", "output", "parameter", "calculatedParameter", "inout"):
            raise r.error(f"kind = {kind!r} is not an SSP connector kind", c)
        if name in out:
            raise r.error(f"connector '{name}' declared twice (first at line "
                          f"{out[name][0].line})", c)
        typ, unit = r.connector_type(c)
        out[name] = (c, kind, typ, unit)
    return out


def _read_root(r: _Reader, path: Path) -> _Node:
    """The file's root element, checked to be an SSP 1.x SystemStructureDescription."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise MappingError(f"cannot read the mapping file: {e.strerror}", path) from None
    root = _parse_xml(data, path)
    if root.tag != "SystemStructureDescription":
        raise r.error(f"root element is <{root.label}>; expected ssd:SystemStructureDescription "
                      f"(an SSP 1.0 .ssd file)", root)
    if root.ns != SSD:
        raise r.error(f"namespace {root.ns or '(none)'!r}; expected {SSD!r} (SSP 1.0)", root)
    version = r.attr(root, "version", required=True)
    if not re.fullmatch(r"1[.][0-9]+(-.*)?", version):
        raise r.error(f"version = {version!r}: golfrig reads SSP 1.x", root)
    r.attr(root, "name", required=True)
    return root


def _system_connectors(r: _Reader, system, sigs, role) -> dict:
    """The contract side: the system's connectors, each a contract signal (with its
    causality, type and unit) or, for a plant, a golfrig plant parameter."""
    sys_conns = _connectors(r, system)
    for name, (node, kind, typ, unit) in sys_conns.items():
        s = sigs.get(name)
        if kind == "parameter":
            if role != "plant" or name not in {p.name for p in _PLANT_TABLE}:
                raise r.error(f"parameter connector '{name}' is not a golfrig plant "
                              f"parameter; known: {', '.join(p.name for p in _PLANT_TABLE)}",
                              node)
            continue
        if s is None:
            raise r.error(f"unknown contract signal '{name}'; {role} signals: "
                          f"{', '.join(sigs)}", node)
        if kind != s.causality:
            raise r.error(f"'{name}' has kind = {kind!r}; the contract says {s.causality!r}",
                          node)
        if typ is not None and typ != s.type:
            raise r.error(f"'{name}' is declared ssc:{typ}; the contract type is {s.type}", node)
        if unit is not None and unit != s.unit:
            raise r.error(f"'{name}' declares unit {unit!r}; the contract unit is {s.unit!r} "
                          f"(convert on the connection instead)", node)
    return sys_conns


def _component(r: _Reader, system):
    """The vendor side, the one FMU component: ``(node, name, source, connectors)``."""
    elements = r.one(system, SSD, "Elements")
    for c in elements.children:
        if c.ns == SSD and c.tag != "Component":
            raise r.error(f"ssd:{c.tag} inside ssd:Elements is not read by golfrig: map one "
                          f"FMU as one ssd:Component", c)
    comps = elements.all(SSD, "Component")
    if len(comps) != 1:
        raise r.error(f"{len(comps)} ssd:Component elements; golfrig maps exactly one vendor "
                      f"FMU per file", elements)
    comp = comps[0]
    cname = r.attr(comp, "name", required=True)
    source = r.attr(comp, "source", required=True)
    mime = r.attr(comp, "type", FMU_MIME)
    if mime != FMU_MIME:
        raise r.error(f"type = {mime!r}: golfrig maps FMUs ({FMU_MIME}) only", comp)
    if r.attr(comp, "implementation", "any") == "ModelExchange":
        raise r.error("implementation='ModelExchange': the master steps co-simulation FMUs",
                      comp)
    return comp, cname, source, _connectors(r, comp)


def _parameter_values(r: _Reader, comp, cname, system, sys_conns, role):
    """``(vendor parameters, their units, golfrig plant parameters)`` bound on the
    component and on the system (``<component>.<variable>`` or a golfrig parameter)."""
    params: dict = {}
    param_units: dict = {}
    _bindings(r, comp, params, param_units)
    sys_params: dict = {}
    _bindings(r, system, sys_params, param_units)
    model: dict = {}
    model_names = {p.name for p in _PLANT_TABLE} if role == "plant" else set()
    for name, value in sys_params.items():
        if name.startswith(cname + "."):
            if name[len(cname) + 1:] in params:
                raise r.error(f"parameter '{name[len(cname) + 1:]}' bound twice", system)
            params[name[len(cname) + 1:]] = value
        elif name in model_names and name in sys_conns and sys_conns[name][1] == "parameter":
            model[name] = value
        else:
            raise r.error(f"system-level parameter '{name}' must be named "
                          f"'{cname}.<variable>' or be a golfrig plant parameter declared as "
                          f"a system connector of kind 'parameter'", system)
    return params, param_units, model


def _connection_ends(r: _Reader, cx, cname):
    """``(system connector, component connector)`` of a connection, checked to join the
    system to the component."""
    ends = []
    for side in ("start", "end"):
        el = r.attr(cx, side + "Element")
        cn = r.attr(cx, side + "Connector", required=True)
        ends.append((el, cn))
    sys_end = [e for e in ends if e[0] is None]
    comp_end = [e for e in ends if e[0] is not None]
    if len(sys_end) != 1:
        raise r.error("a connection must join a system connector (no element attribute) "
                      "to a connector of the component", cx)
    if comp_end[0][0] != cname:
        raise r.error(f"element {comp_end[0][0]!r} is not the component ({cname!r})", cx)
    return sys_end[0][1], comp_end[0][1]


def _transformation(r: _Reader, cx, s, cname_sig):
    """``(factor, offset)`` of the connection's LinearTransformation (1, 0 if none)."""
    trans = [c for c in cx.children if c.ns == SSC and c.tag.endswith("Transformation")]
    factor, offset = 1.0, 0.0
    if len(trans) > 1:
        raise r.error("more than one transformation on one connection", cx)
    if trans:
        t = trans[0]
        if t.tag != "LinearTransformation":
            raise r.error(f"ssc:{t.tag} is not read by golfrig (LinearTransformation only)",
                          t)
        if s.type != "Real":
            raise r.error(f"a LinearTransformation needs a Real signal; '{cname_sig}' is "
                          f"{s.type}", t)
        factor = r.number(t, "factor", 1.0)
        offset = r.number(t, "offset", 0.0)
        if factor == 0.0:
            raise r.error("factor = 0 would drop the signal", t)
    return factor, offset


def _unit_conversion(r: _Reader, cx, s, cname_sig, sunit, vunit, unit_defs):
    """``(a, b)`` converting between the system connector's unit ``sunit`` and the vendor
    connector's ``vunit`` in the signal's direction (from ssd:Units or the contract)."""
    src_u, dst_u = (sunit, vunit) if s.causality == "input" else (vunit, sunit)
    defs = []
    for u in (src_u, dst_u):
        if u in unit_defs:
            defs.append(unit_defs[u])
        elif u == s.unit and u in _contract.KNOWN_UNITS:
            defs.append(_contract.KNOWN_UNITS[u])
        else:
            raise r.error(f"unit {u!r} is not defined in ssd:Units (needed to "
                          f"convert '{cname_sig}')", cx)
    try:
        return _contract.conversion(*defs)
    except _contract.UnitError as e:
        raise r.error(f"cannot convert {src_u!r} to {dst_u!r}: {e}", cx) from None


@dataclass
class _Links:
    """What the connections map: contract signal -> Link, their lines, the vendor inputs
    driven, the signals whose vendor unit is undeclared, and golfrig parameter links."""

    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    lines: dict = field(default_factory=dict)       # contract signal -> line of its connection
    unresolved: list = field(default_factory=list)
    driven: dict = field(default_factory=dict)      # vendor input -> contract signal
    model_links: dict = field(default_factory=dict)


def _signal_connection(r: _Reader, cx, cname_sig, vname, sigs, role, sys_conns, comp_conns,
                       cname, unit_defs, out: _Links) -> None:
    """One contract signal's connection, checked and added to ``out`` as a Link."""
    if cname_sig not in sigs:
        raise r.error(f"unknown contract signal '{cname_sig}'; {role} signals: "
                      f"{', '.join(sigs)}", cx)
    if cname_sig not in sys_conns:
        raise r.error(f"system connector '{cname_sig}' is not declared in the system's "
                      f"ssd:Connectors", cx)
    if vname not in comp_conns:
        raise r.error(f"component connector '{vname}' is not declared in the "
                      f"ssd:Connectors of component {cname!r}", cx)
    s = sigs[cname_sig]
    _, vkind, vtype, vunit = comp_conns[vname]
    if vkind != s.causality:
        raise r.error(f"'{cname_sig}' ({s.causality}) is connected to '{vname}' of kind "
                      f"{vkind!r}: a system-to-component connection joins connectors of "
                      f"the same kind", cx)
    if cname_sig in out.lines:
        raise r.error(f"contract signal '{cname_sig}' is connected twice (first at line "
                      f"{out.lines[cname_sig]})", cx)
    if s.causality == "input":
        if vname in out.driven:
            raise r.error(f"vendor input '{vname}' is driven twice (also by "
                          f"'{out.driven[vname]}')", cx)
        out.driven[vname] = cname_sig
    factor, offset = _transformation(r, cx, s, cname_sig)
    a, b = 1.0, 0.0
    suppress = r.boolean(cx, "suppressUnitConversion", False)
    if s.type == "Real" and not suppress:
        sunit = sys_conns[cname_sig][3] or s.unit
        if vunit is None:
            out.unresolved.append(cname_sig)
        elif vunit != sunit:
            a, b = _unit_conversion(r, cx, s, cname_sig, sunit, vunit, unit_defs)
    link = Link(vname, factor * a, factor * b + offset)
    (out.inputs if s.causality == "input" else out.outputs)[cname_sig] = link
    out.lines[cname_sig] = cx.line


def _connections(r: _Reader, conns, sigs, role, sys_conns, comp_conns, cname,
                 unit_defs) -> _Links:
    """Every ssd:Connection: a contract signal's link or a golfrig parameter's."""
    out = _Links()
    for cx in (conns.all(SSD, "Connection") if conns is not None else ()):
        cname_sig, vname = _connection_ends(r, cx, cname)
        if cname_sig in sys_conns and sys_conns[cname_sig][1] == "parameter":
            _model_link(r, cx, cname_sig, vname, comp_conns, cname, out.model_links)
            continue
        _signal_connection(r, cx, cname_sig, vname, sigs, role, sys_conns, comp_conns, cname,
                           unit_defs, out)
    return out


def _bind_model(r: _Reader, model, model_links, params, cname, system) -> None:
    """Each bound golfrig parameter, through its link, as a vendor parameter value."""
    for name, value in model.items():
        link = model_links.get(name)
        if link is None:
            raise r.error(f"golfrig parameter '{name}' is bound but not connected to a "
                          f"parameter of component {cname!r}", system)
        if link.name in params:
            raise r.error(f"'{link.name}' is bound directly and through golfrig parameter "
                          f"'{name}'", system)
        params[link.name] = link.scale * value + link.offset


def load_mapping(path, role: str = "plant") -> Mapping:
    """Read an SSP 1.0 ``.ssd`` mapping for a vendor FMU in ``role`` ("plant"/"controller").

    Raises :class:`MappingError` naming the file, line and element for anything golfrig
    cannot use: not XML, wrong root or namespace, missing attributes, unknown contract
    signals, non-numeric factors, duplicated connections, unconnected required signals.
    """
    sigs = {s.name: s for s in _contract.contract(role)}
    path = Path(path)
    r = _Reader(path)
    root = _read_root(r, path)
    unit_defs = r.units(root)
    system = r.one(root, SSD, "System")
    r.attr(system, "name", required=True)
    sys_conns = _system_connectors(r, system, sigs, role)
    comp, cname, source, comp_conns = _component(r, system)
    params, param_units, model = _parameter_values(r, comp, cname, system, sys_conns, role)
    conns = r.one(system, SSD, "Connections", required=False)
    links = _connections(r, conns, sigs, role, sys_conns, comp_conns, cname, unit_defs)
    _bind_model(r, model, links.model_links, params, cname, system)
    missing = [s.name for s in sigs.values() if s.required and s.name not in links.lines]
    if missing:
        raise r.error(f"required contract signal(s) not connected: {', '.join(missing)}",
                      conns if conns is not None else system)
    return Mapping(parameters=params, inputs=links.inputs, outputs=links.outputs, role=role,
                   component=cname, source=source, path=str(path),
                   vendor_units={k: v[3] for k, v in comp_conns.items() if v[3] is not None},
                   vendor_types={k: v[2] for k, v in comp_conns.items() if v[2] is not None},
                   unit_unresolved=tuple(links.unresolved), parameter_units=param_units,
                   lines=links.lines, model=model, model_links=links.model_links)


def _model_link(r, cx, name, vname, comp_conns, cname, model_links):
    """A system parameter connector (a golfrig plant parameter) -> a vendor parameter:
    ``vendor = factor * golfrig + offset`` (no unit conversion: give it in the factor)."""
    if vname not in comp_conns:
        raise r.error(f"component connector '{vname}' is not declared in the "
                      f"ssd:Connectors of component {cname!r}", cx)
    if comp_conns[vname][1] != "parameter":
        raise r.error(f"golfrig parameter '{name}' is connected to '{vname}' of kind "
                      f"{comp_conns[vname][1]!r}; connect it to a parameter", cx)
    if name in model_links:
        raise r.error(f"golfrig parameter '{name}' is connected twice", cx)
    trans = [c for c in cx.children if c.ns == SSC and c.tag.endswith("Transformation")]
    factor, offset = 1.0, 0.0
    if len(trans) > 1:
        raise r.error("more than one transformation on one connection", cx)
    if trans:
        if trans[0].tag != "LinearTransformation":
            raise r.error(f"ssc:{trans[0].tag} is not read by golfrig (LinearTransformation "
                          "only)", trans[0])
        factor = r.number(trans[0], "factor", 1.0)
        offset = r.number(trans[0], "offset", 0.0)
        if factor == 0.0:
            raise r.error("factor = 0 would drop the parameter", trans[0])
    model_links[name] = Link(vname, factor, offset)


# ------------------------------------------------------------------ writing

def _num(x: float) -> str:
    return repr(float(x))


def _unit_xml(name: str, u) -> str:
    exps = " ".join(f'{k}="{getattr(u, k)}"' for k in ("kg", "m", "s", "A", "K", "mol", "cd",
                                                        "rad") if getattr(u, k))
    extra = (f' factor="{_num(u.factor)}"' if u.factor != 1.0 else "") + \
            (f' offset="{_num(u.offset)}"' if u.offset != 0.0 else "")
    return f'    <ssc:Unit name={quoteattr(name)}><ssc:BaseUnit {exps}{extra}/></ssc:Unit>'


def dump_mapping(m: Mapping, *, source: str | None = None, name: str = "golfrig-mapping") -> str:
    """The SSP 1.0 ``.ssd`` text of ``m``: explicit factors, ``suppressUnitConversion``.

    ``load_mapping`` of the result gives back ``m``'s parameters, inputs and outputs
    exactly (floats are written with ``repr``).
    """
    sigs = {s.name: s for s in _contract.contract(m.role)}
    links = [(n, lk, "input") for n, lk in m.inputs.items()] + \
            [(n, lk, "output") for n, lk in m.outputs.items()]
    for n, _, _ in links:
        if n not in sigs:
            raise MappingError(f"unknown contract signal '{n}' for role {m.role!r}")
    q = quoteattr
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<ssd:SystemStructureDescription xmlns:ssd="{SSD}"',
           f'    xmlns:ssc="{SSC}" xmlns:ssv="{SSV}"',
           f'    version="1.0" name={q(name)} generationTool="golfrig rigs.plants.mapping">',
           f'  <ssd:System name={q("golfrig_" + m.role)}>', '    <ssd:Connectors>']
    for n, _, kind in links:
        s = sigs[n]
        typ = f'<ssc:Real unit={q(s.unit)}/>' if s.type == "Real" else f'<ssc:{s.type}/>'
        out.append(f'      <ssd:Connector name={q(n)} kind="{kind}">{typ}</ssd:Connector>')
    from fmu_src.model.params import BY_NAME
    for n in m.model:
        out.append(f'      <ssd:Connector name={q(n)} kind="parameter">'
                   f'<ssc:Real unit={q(BY_NAME[n].unit)}/></ssd:Connector>')
    out.append('    </ssd:Connectors>')
    if m.model:
        out += ['    <ssd:ParameterBindings>', '      <ssd:ParameterBinding>',
                '        <ssd:ParameterValues>',
                '          <ssv:ParameterSet version="1.0" name="golfrig_parameters">',
                '            <ssv:Parameters>']
        out += [f'              <ssv:Parameter name={q(n)}><ssv:Real value="{_num(v)}"/>'
                '</ssv:Parameter>' for n, v in m.model.items()]
        out += ['            </ssv:Parameters>', '          </ssv:ParameterSet>',
                '        </ssd:ParameterValues>', '      </ssd:ParameterBinding>',
                '    </ssd:ParameterBindings>']
    out += ['    <ssd:Elements>',
            f'      <ssd:Component name={q(m.component)} '
            f'source={q(source or m.source or "vendor.fmu")}>', '        <ssd:Connectors>']
    seen = set()
    for n, lk, kind in links:
        if lk.name in seen:
            continue
        seen.add(lk.name)
        typ = sigs[n].type
        out.append(f'          <ssd:Connector name={q(lk.name)} kind="{kind}">'
                   f'<ssc:{typ}/></ssd:Connector>')
    through_model = {m.model_links[n].name for n in m.model}
    for n in m.model:
        out.append(f'          <ssd:Connector name={q(m.model_links[n].name)} '
                   'kind="parameter"><ssc:Real/></ssd:Connector>')
    out.append('        </ssd:Connectors>')
    direct = {k: v for k, v in m.parameters.items() if k not in through_model}
    if direct:
        out += ['        <ssd:ParameterBindings>', '          <ssd:ParameterBinding>',
                '            <ssd:ParameterValues>',
                '              <ssv:ParameterSet version="1.0" name="vendor_parameters">',
                '                <ssv:Parameters>']
        for pname, value in direct.items():
            if isinstance(value, bool):
                v = f'<ssv:Boolean value="{"true" if value else "false"}"/>'
            elif isinstance(value, int):
                v = f'<ssv:Integer value="{value}"/>'
            elif isinstance(value, str):
                v = f'<ssv:String value={q(value)}/>'
            else:
                v = f'<ssv:Real value="{_num(value)}"/>'
            out.append(f'                  <ssv:Parameter name={q(pname)}>{v}</ssv:Parameter>')
        out += ['                </ssv:Parameters>', '              </ssv:ParameterSet>',
                '            </ssd:ParameterValues>', '          </ssd:ParameterBinding>',
                '        </ssd:ParameterBindings>']
    out += ['      </ssd:Component>', '    </ssd:Elements>', '    <ssd:Connections>']
    for n, lk, kind in links:
        ends = (f'startConnector={q(n)} endElement={q(m.component)} endConnector={q(lk.name)}'
                if kind == "input" else
                f'startElement={q(m.component)} startConnector={q(lk.name)} endConnector={q(n)}')
        if sigs[n].type == "Real":
            out.append(f'      <ssd:Connection {ends} suppressUnitConversion="true">')
            out.append(f'        <ssc:LinearTransformation factor="{_num(lk.scale)}" '
                       f'offset="{_num(lk.offset)}"/>')
            out.append('      </ssd:Connection>')
        else:
            out.append(f'      <ssd:Connection {ends}/>')
    for n in m.model:
        lk = m.model_links[n]
        out.append(f'      <ssd:Connection startConnector={q(n)} endElement={q(m.component)} '
                   f'endConnector={q(lk.name)}>')
        out.append(f'        <ssc:LinearTransformation factor="{_num(lk.scale)}" '
                   f'offset="{_num(lk.offset)}"/>')
        out.append('      </ssd:Connection>')
    out += ['    </ssd:Connections>', '  </ssd:System>']
    used = sorted({sigs[n].unit for n, _, _ in links if sigs[n].type == "Real"})
    if used:
        out.append('  <ssd:Units>')
        out += [_unit_xml(u, _contract.KNOWN_UNITS[u]) for u in used]
        out.append('  </ssd:Units>')
    out.append('</ssd:SystemStructureDescription>')
    return "\n".join(out) + "\n"


def write_mapping(m: Mapping, path, **kw) -> Path:
    """Write :func:`dump_mapping` of ``m`` to ``path``; returns the path."""
    path = Path(path)
    path.write_text(dump_mapping(m, **kw))
    return path
