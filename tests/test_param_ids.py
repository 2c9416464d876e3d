"""The MAVLink parameter ids (issue 13): ArduPilot style, declared with each parameter
(common/params.py ``mav_id_of``), unique, at most 16 characters, upper case, grouped by
prefix, stable across versions (tests/data/param_ids.txt), found in any case."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import sitl  # noqa: F401  (every package's parameters registered)
from common.params import MAV_ID_PREFIX, mav_id_of, param, register, specs
from companion.mavlink.params_protocol import EXPOSED, HIDDEN_GROUPS, name_of, param_id_of

FROZEN = Path(__file__).parent / "data" / "param_ids.txt"


def test_every_exposed_id_is_unique_upper_case_and_fits():
    ids = [s.mav_id for s in EXPOSED]
    assert len(set(ids)) == len(ids)
    for s in EXPOSED:
        assert re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", s.mav_id), (s.name, s.mav_id)
    assert {s.group for s in specs() if not s.mav_id} == HIDDEN_GROUPS  # SITL-only: none


def test_ids_are_grouped_by_prefix():
    """The id's first word names the group (ground stations group by it: QGC's
    APMParameterMetaData takes the text before the first '_')."""
    for s in EXPOSED:
        first = s.mav_id.split("_")[0]
        assert first == MAV_ID_PREFIX[s.group] or first in {"MIS", "TEL", "WALL"}, (s.name, s.mav_id)


def test_ids_are_stable_across_versions():
    frozen = dict(line.split() for line in FROZEN.read_text().splitlines() if not line.startswith("#"))
    now = {s.name: s.mav_id for s in EXPOSED}
    changed = {n: (i, now.get(n)) for n, i in frozen.items() if now.get(n) != i}
    assert not changed, f"MAVLink ids changed or removed (name: (was, now)): {changed}"
    assert set(now) <= set(frozen), f"add the new parameters to {FROZEN}: {set(now) - set(frozen)}"


def test_the_rule_and_the_examples():
    assert [param_id_of(n) for n in ("Kx", "ekf_uwb_sigma_m", "fan_Kpf", "pid_Tp", "mis_speed_mps",
                                     "motor_tau_s", "fs_gcs_action", "B", "b")] == [
        "CTRL_KX", "EKF_UWB_SIGMA", "FAN_KPF", "PID_TP", "MIS_SPEED", "MOT_TAU", "FS_GCS_ACTION",
        "ROB_TREAD", "ROB_TRACK_W"]
    assert mav_id_of("gamma_deg", "wall") == "WALL_GAMMA"
    assert mav_id_of("log_rate_hz", "sim") == ""


def test_lookup_is_tolerant_of_case():
    assert name_of("CTRL_KX") == name_of("ctrl_kx") == name_of("Ctrl_Kx") == "Kx"
    assert name_of("Kx") is None  # the Python name is not an id
    assert name_of("EKF_UWB_SIGMA_M") is None


@pytest.mark.parametrize("args,kw,match", [
    (("ekf_a_very_long_name_s", 1.0, "s", 0, 2, "estimator", "x"), {}, "longer than 16.*declare one"),
    (("x_gain", 1.0, "-", 0, 2, "control", "x"), {"mav_id": "Ctrl_X"}, "upper case"),
    (("x_gain", 1.0, "-", 0, 2, "control", "x"), {"mav_id": "CTRL_X_GAIN_TOO_LONG"}, "at most 16"),
    (("x_gain", 1.0, "-", 0, 2, "nogroup", "x"), {}, "no MAVLink id prefix"),
    (("x_gain", 1.0, "-", 0, 2, "sim", "x"), {"mav_id": "SIM_X"}, "never goes over MAVLink"),
])
def test_bad_ids_refused_at_declaration(args, kw, match):
    with pytest.raises(ValueError, match=match):
        param(*args, **kw)


def test_an_id_declared_twice_is_refused():
    with pytest.raises(ValueError, match="'Kx' and 'kx_copy' have the same MAVLink id 'CTRL_KX'"):
        register([param("kx_copy", 1.0, "-", 0, 2, "control", "x", mav_id="CTRL_KX")])
    assert "kx_copy" not in {s.name for s in specs()}
