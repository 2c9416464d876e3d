"""The review command: metrics recomputed from the log alone match the runner's; the event
timeline and plots come out; --compare overlays logs; every channel decodes with the mcap
reader (JSON and CDR series, foxglove.Log / FrameTransform / PoseInFrame); a log written by
the previous writer (mcap.Writer, tests/data) is read by the review."""

from __future__ import annotations

import dataclasses
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from companion.mcap_recover import read_log
from companion.mcaplog import SIM_EPOCH_NS, McapLog
from sitl import scenario
from sitl.review import main, review
from sitl.runner import run

DATA = Path(__file__).parent / "data"
OLD_LOG = DATA / "paper_circle_ekf_4s_mcapwriter.mcap"  # written by McapLog on mcap.Writer (v0.1.0)


def _short(name: str, duration_s: float):
    s = scenario.load(name)
    return dataclasses.replace(s, duration_s=min(duration_s, s.duration_s))


@pytest.fixture(scope="module")
def full_rate_run(tmp_path_factory):
    """paper_straight logged at every control tick (log_rate_hz = ctrl_rate_hz)."""
    d = tmp_path_factory.mktemp("full")
    s = scenario.load("paper_straight")
    p = s.make_params().replace(estimator="truth")
    p = p.replace(log_rate_hz=p.ctrl_rate_hz)
    res = run(s, p, mcap_path=d / "run.mcap", keep_series=False)
    return res, d / "run.mcap", d


def test_metrics_from_the_log_match_the_runner(full_rate_run, tmp_path):
    res, path, _ = full_rate_run
    got = review([path], tmp_path)["logs"][0]
    assert got["complete"] and not got["cut_short"] and got["sample_rate_note"] is None
    m = got["metrics"]
    compared = 0
    for key, want in res.metrics.items():
        if key in ("wall_time_s", "speedup"):
            continue
        assert key in m, key
        if isinstance(want, float):
            assert m[key] == pytest.approx(want, rel=1e-9, abs=1e-12), key
        else:
            assert m[key] == want, key
        compared += 1
    assert compared >= 18
    assert m["settling_time_s"] is not None  # the straight line settles: the band metrics count


def test_at_the_default_log_rate_the_metrics_agree_closely_and_say_why_they_differ(tmp_path):
    s = _short("paper_circle", 20.0)
    res = run(s, s.make_params().replace(estimator="truth"), mcap_path=tmp_path / "c.mcap", keep_series=False)
    got = review([tmp_path / "c.mcap"], tmp_path / "r")["logs"][0]
    assert "50 Hz" in got["sample_rate_note"]
    m = got["metrics"]
    for key in ("lateral_rms_tail_m", "mean_pressure_pa", "fan_effort"):
        assert m[key] == pytest.approx(res.metrics[key], rel=5e-3), key
    # the heading error carries a tick-to-tick ripple that every-other-tick sampling aliases
    assert m["heading_rms_tail_deg"] == pytest.approx(res.metrics["heading_rms_tail_deg"], rel=0.05)
    assert m["min_pressure_margin_pa"] == pytest.approx(res.metrics["min_pressure_margin_pa"], abs=5.0)


@pytest.mark.slow
def test_review_timeline_plots_and_cli(full_rate_run, tmp_path, capsys):
    _, path, _ = full_rate_run
    out = tmp_path / "plots"
    assert main([str(path), "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    r = result["logs"][0]
    msgs = [e["message"] for e in r["events"]]
    assert msgs[0].startswith("run start: paper_straight") and msgs[-1] == "run end: completed"
    assert r["attachments"] == ["scenario.toml"]
    assert r["version"]["wallclimb"] and r["writer"].startswith("wallclimb/")
    for name in ("path", "errors", "speeds", "commands", "pressure"):
        p = Path(r["plots"][name])
        assert p.exists() and p.stat().st_size > 10_000 and p.read_bytes()[:4] == b"\x89PNG"
    assert "estimate" not in r["plots"]  # estimator=truth: nothing to compare
    assert main([str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "log: complete" in text and "settling_time_s" in text


@pytest.mark.slow
def test_compare_overlays_flct_and_pid(tmp_path):
    s = _short("paper_circle", 8.0)
    paths = []
    for ctrl in ("flct", "pid"):
        paths.append(tmp_path / f"{ctrl}.mcap")
        run(s, s.make_params().replace(estimator="truth").replace(controller=ctrl), mcap_path=paths[-1], keep_series=False)
    result = review(paths, tmp_path / "cmp", compare=True)
    assert result["compare"]["labels"] == ["paper_circle/FLCT", "paper_circle/PID"]
    for p in result["compare"]["plots"].values():
        assert Path(p).exists()
    assert {Path(p).name for p in result["compare"]["plots"].values()} >= {
        "compare_path.png", "compare_errors.png", "compare_pressure.png", "compare_commands.png"}
    # each log also has its own plots, in its own directory
    assert all(Path(r["plots"]["path"]).parent.name in ("flct", "pid") for r in result["logs"])


def test_a_log_of_the_previous_writer_with_an_estimate(tmp_path):
    r = review([OLD_LOG], tmp_path)["logs"][0]
    assert r["complete"] and r["writer"] == "wallclimb"  # the old header's library string
    assert r["metrics"]["estimator"] == "ekf"
    assert 0.0 < r["metrics"]["est_position_rmse_m"] < 0.1
    assert 0.0 < r["metrics"]["est_heading_rmse_deg"] < 5.0
    assert Path(r["plots"]["estimate"]).exists()
    assert r["metrics"]["sim_time_s"] == pytest.approx(4.0)


def test_every_channel_decodes_with_the_mcap_reader(tmp_path):
    path = tmp_path / "all.mcap"
    with McapLog(path, sigterm=False, pose_period_s=0.0) as log:
        log.metadata("run", {"scenario": "synthetic"})
        log.channel("/json", ("a", "b"))
        log.channel("/cdr", ("a", "b"), encoding="cdr")
        for k in range(300):
            t = k * 0.01
            psi = 0.01 * k - 1.0
            log.write("/json", t, (k, None if k == 7 else 0.5 * k))
            log.write("/cdr", t, (k, math.nan if k == 7 else 0.5 * k))
            log.write_pose(t, 0.1 * k, -0.2, psi)
        log.event(1.5, "something", "warning", "test")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 4 * 300 + 1
        assert summary.statistics.chunk_count >= 6  # closed every 0.5 s of log time
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/events", "/json", "/cdr", "/tf", "/pose"}
        names = {t: summary.schemas[c.schema_id].name for t, c in topics.items()}
        assert names["/events"] == "foxglove.Log"
        assert names["/tf"] == "foxglove.FrameTransform" and names["/pose"] == "foxglove.PoseInFrame"
        for t, c in topics.items():
            sch = summary.schemas[c.schema_id]
            if c.message_encoding == "json":
                assert sch.encoding == "jsonschema"
                json.loads(sch.data)
            else:
                assert (c.message_encoding, sch.encoding) == ("cdr", "ros2msg")
                assert sch.data.decode().splitlines() == ["float64 t_s", "float64 a", "float64 b"]
        n = 0
        for sch, ch, msg in reader.iter_messages(log_time_order=False):
            n += 1
            if ch.message_encoding == "cdr":
                assert msg.data[:4] == b"\x00\x01\x00\x00"
                t, a, b = struct.unpack_from("<3d", msg.data, 4)
            else:
                rec = json.loads(msg.data)
                if ch.topic == "/tf":
                    assert rec["parent_frame_id"] == "wall" and rec["child_frame_id"] == "base_link"
                    q = rec["rotation"]
                    psi = 2.0 * math.atan2(q["z"], q["w"])
                    k = round((psi + 1.0) / 0.01)
                    assert rec["translation"]["x"] == pytest.approx(0.1 * k)
                    assert msg.log_time == SIM_EPOCH_NS + round(k * 0.01 * 1e9)
                    ts = rec["timestamp"]
                    assert ts["sec"] * 10**9 + ts["nsec"] == msg.log_time
            assert msg.publish_time == msg.log_time
        assert n == 1201
    with open(path, "rb") as f:  # the streaming reader, CRCs checked
        assert sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages()) == 1201
    d = read_log(path)
    assert not d.truncated
    j, c = d.series["/json"], d.series["/cdr"]
    assert np.isnan(j["b"][7]) and np.isnan(c["b"][7])
    np.testing.assert_array_equal(np.delete(j["b"], 7), np.delete(c["b"], 7))
    np.testing.assert_allclose(d.series["/tf"]["psi_rad"], 0.01 * np.arange(300) - 1.0, atol=1e-12)
    np.testing.assert_allclose(d.series["/pose"]["x_m"], 0.1 * np.arange(300))
    assert [(e.t_s, e.level, e.message) for e in d.events] == [(1.5, "warning", "something")]


def test_pose_is_decimated_to_its_period(tmp_path):
    with McapLog(tmp_path / "p.mcap", sigterm=False) as log:  # default 0.05 s
        for k in range(100):
            log.write_pose(k * 0.01, 0.0, 0.0, 0.0)
            log.write_pose(k * 0.01, 0.0, 0.0, 0.0, child="base_link_estimate")
    d = read_log(tmp_path / "p.mcap")
    tf = d.series["/tf"]
    assert len(tf["t_s"]) == 2 * 20
    assert set(tf["child_frame_id"]) == {"base_link", "base_link_estimate"}
    assert len(d.series["/pose"]["t_s"]) == len(d.series["/pose/base_link_estimate"]["t_s"]) == 20
