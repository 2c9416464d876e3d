"""The parameter metadata file (issue 13): docs/apm.pdef.xml is what
``companion --param-metadata`` makes of the tables now, and MAVProxy's own parser
(MAVProxy/modules/lib/param_help.py) and QGroundControl's rules
(src/FirmwarePlugin/APM/APMParameterMetaData.cc) read every exposed parameter from it."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from companion.cli import main
from companion.mavlink.param_metadata import human_name, metadata_xml
from companion.mavlink.params_protocol import EXPOSED

SHIPPED = Path(__file__).resolve().parents[1] / "docs" / "apm.pdef.xml"


def test_shipped_file_is_up_to_date(capsys):
    assert main(["--param-metadata"]) == 0
    out = capsys.readouterr().out
    assert out == metadata_xml()
    assert SHIPPED.read_text() == out, "docs/apm.pdef.xml is stale: run `companion --param-metadata > docs/apm.pdef.xml`"


def test_mavproxy_parser_reads_every_parameter(capsys):
    param_help = pytest.importorskip("MAVProxy.modules.lib.param_help")
    ph = param_help.ParamHelp()
    ph.xml_filepath = str(SHIPPED)
    tree = ph.param_help_tree()
    assert set(tree) == {s.mav_id for s in EXPOSED}
    for s in EXPOSED:
        p = tree[s.mav_id]
        assert p.get("humanName") == human_name(s) and s.doc in p.get("documentation")
        fields = {f.get("name"): str(f) for f in getattr(p, "field", [])}
        if s.unit != "-":
            assert fields["Units"] == s.unit
        if s.choices:
            assert [(int(v.get("code")), str(v)) for v in ph.get_Values_from_help(p)] == list(enumerate(s.choices))
        else:
            lo, hi = (float(x) for x in fields["Range"].split())
            assert (lo, hi) == (s.lo, s.hi), s.name
        assert ("ReadOnly" in fields) == (not s.tunable)
    assert ph.param_info("fs_gcs_action", 1) == "stop"  # a choice's index named, as `param show` does
    ph.param_help(["ctrl_kx"])
    out = capsys.readouterr().out
    assert "CTRL_KX: Longitudinal error gain" in out and "Range : 0 50" in out and "Units : 1/s" in out


def test_qgroundcontrol_reads_it_as_ardupilot_metadata():
    """QGC's rules: <paramfile>, <vehicles> then <libraries>; the vehicle block named after a
    vehicle it knows ("Rover"); in a <param> only <field>, <values> and <value>; Range two
    numbers split at a space; a value's code converts to the parameter's type (INT32)."""
    root = ET.parse(SHIPPED).getroot()
    assert root.tag == "paramfile" and [c.tag for c in root] == ["vehicles", "libraries"]
    (vehicle,) = root.find("vehicles")
    assert vehicle.tag == "parameters" and "Rover" in vehicle.get("name")
    names = []
    for block in [vehicle, *root.find("libraries")]:
        assert block.tag == "parameters" and block.get("name")
        for p in block:
            name = p.get("name").split(":")[-1]
            assert p.get("humanName") and p.get("documentation") and p.get("user") in ("Standard", "Advanced")
            assert block is vehicle or name.startswith(block.get("name"))
            assert {e.tag for e in p.iter()} <= {"param", "field", "values", "value"}
            for f in p.findall("field"):
                if f.get("name") == "Range":
                    assert len([float(x) for x in f.text.split(" ")]) == 2
            for v in p.iter("value"):
                assert int(v.get("code")) >= 0
            names.append(name)
    assert sorted(names) == sorted(s.mav_id for s in EXPOSED)  # each once
