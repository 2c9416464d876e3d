"""The parameter metadata file ground stations read for ArduPilot: ``apm.pdef.xml``, made
from the parameter tables (``companion --param-metadata > docs/apm.pdef.xml``).

The format is ArduPilot's (its param_parse emitter): ``<paramfile><vehicles><parameters
name="Rover">`` holds the vehicle's own parameters, named ``Rover:ID``; ``<libraries>`` one
``<parameters name="PREFIX_">`` block for each id prefix, named by their id. Each ``<param>``
has ``humanName`` (a short title), ``documentation`` and ``user`` (Standard: a ground
station may tune it; Advanced: robot configuration), and the fields Units, Range ("lo hi"),
ReadOnly and RebootRequired where they apply, and ``<values>`` with a choice parameter's
indices (as PARAM_VALUE carries them, INT32).

Who reads it, and how (their source):
- MAVProxy (MAVProxy/modules/lib/param_help.py): ``param set_xml_filepath FILE``, or the file
  as ``~/.mavproxy/Rover.xml`` (what ``param download`` fetches for a Rover); ``param help
  ID`` prints humanName, documentation, the fields and the values. It reads
  ``vehicles.parameters.param`` (the name after ':') and every ``libraries.parameters``
  block, so both must be present.
- QGroundControl (src/FirmwarePlugin/APM/APMParameterMetaData.cc) parses the same format,
  the vehicle block by a name matching "Rover" and every library block; it groups the
  parameters by the id's first word. It reads the file it was built with
  (APMParameterFactMetaData.Rover.<major>.<minor>.xml among its resources), not one from
  the vehicle: docs/clients.md says how to use it. Its parser skips the fields of the
  file's first parameter; that one is ROB_M, robot configuration, refused over MAVLink anyway.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from companion.mavlink.params_protocol import EXPOSED
from companion.params import ParamSpec
from estimator.params import ESTIMATOR_SPECS

VEHICLE = "Rover"  # the ArduPilot identity's vehicle (MAV_TYPE_GROUND_ROVER), as clients name it
VEHICLE_GROUPS = {"robot"}  # the vehicle's own block; every other group is a library block
HUMAN_NAME_MAX = 60


def human_name(s: ParamSpec) -> str:
    """The short title: the description's first sentence, cut at a word near 60 characters."""
    first = s.doc.split(". ", 1)[0].rstrip(".")
    if len(first) <= HUMAN_NAME_MAX:
        return first
    return first[:HUMAN_NAME_MAX].rsplit(" ", 1)[0] + "..."


def _num(v: float | int) -> str:
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else repr(float(v))


def _param(parent: ET.Element, s: ParamSpec, name: str) -> None:
    doc = f"{s.doc} Parameter file and --set: {s.name}."
    if not s.tunable:
        doc += f" Read-only over MAVLink: {s.config_only}."
    el = ET.SubElement(parent, "param", {"humanName": human_name(s), "name": name, "documentation": doc,
                                         "user": "Standard" if s.tunable else "Advanced"})
    fields = []
    if s.unit not in ("", "-"):
        fields.append(("Units", s.unit))
    if not s.choices and s.lo is not None and s.hi is not None:
        fields.append(("Range", f"{_num(s.lo)} {_num(s.hi)}"))
    if not s.tunable:
        fields.append(("ReadOnly", "True"))
    if s in ESTIMATOR_SPECS:  # the estimator is built once (companion/app.py says so on a set)
        fields.append(("RebootRequired", "True"))
    for key, text in fields:
        ET.SubElement(el, "field", {"name": key}).text = text
    if s.choices:
        values = ET.SubElement(el, "values")
        for k, choice in enumerate(s.choices):
            ET.SubElement(values, "value", {"code": str(k)}).text = choice


def metadata_xml(specs: tuple[ParamSpec, ...] = EXPOSED) -> str:
    """The apm.pdef.xml text for these parameters (every exposed one by default)."""
    root = ET.Element("paramfile")
    vehicle = ET.SubElement(ET.SubElement(root, "vehicles"), "parameters", {"name": VEHICLE})
    libraries = ET.SubElement(root, "libraries")
    blocks: dict[str, ET.Element] = {}
    for s in specs:
        if s.group in VEHICLE_GROUPS:
            _param(vehicle, s, f"{VEHICLE}:{s.mav_id}")
            continue
        prefix = s.mav_id.split("_", 1)[0] + "_"
        if prefix not in blocks:
            blocks[prefix] = ET.SubElement(libraries, "parameters", {"name": prefix})
        _param(blocks[prefix], s, s.mav_id)
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
