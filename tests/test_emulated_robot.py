"""The emulated robot end to end (sitl/devices_job.py): `sitl devices` plays every device on
its own protocol, `companion --robot` runs on its real drivers and reports ready, a ground
station flies mission/plans/paper_straight.plan, and the truth tracks the reference. Real
time: the mission takes its 30-odd seconds of wall time."""

from __future__ import annotations

import pytest

from sitl import devices_job


@pytest.mark.process
@pytest.mark.slow
def test_the_emulated_robot_flies_the_straight_plan(tmp_path, capsys):
    import json
    rc = devices_job.main(["--plan", "paper_straight", "--seed", "1", "--no-compare", "--settle", "2",
                           "--log", str(tmp_path / "devices.mcap"), "--timeout", "150"])
    out = capsys.readouterr().out
    res = json.loads(out[out.index("{"):])["emulated"]
    assert rc == 0 and res["completed"] and res["items_reached"] == [1, 2, 3], res
    assert res["companion_exit"] == 0 and res["emulator_exit"] == 0
    assert 0.0 <= res["companion_ready_s"] < 10.0  # every device gave a good reading first
    assert res["loop_timing"].startswith("loop ")
    truth = res["tracking_truth_vs_reference"]
    # the truth (the emulator's plant) on the companion's reference: on the line, as on the
    # simulated hardware (make demo: lateral rms 5.9 mm, max 10 mm on the truth)
    assert truth["lateral_max_m"] < 0.03 and truth["heading_rms_deg"] < 1.5, truth


def test_compare_says_which_truth_was_unreadable():
    """mission_job reports a log it cannot read as the text "unreadable: ..." in place of the
    figures: compared as no figures, and said (it raised AttributeError)."""
    figures = {"lateral_rms_m": 0.004, "heading_rms_deg": 0.5}
    out = devices_job.compare({"tracking_truth_vs_reference": "unreadable: KeyError: '/truth'"},
                              {"tracking_truth_vs_reference": figures})
    assert out["unreadable"] == {"emulated": "unreadable: KeyError: '/truth'"}
    assert out["lateral_rms_m"] == {"emulated": None, "simulated": 0.004, "ratio": None}
    both = devices_job.compare({"tracking_truth_vs_reference": {"lateral_rms_m": 0.005}},
                               {"tracking_truth_vs_reference": {"lateral_rms_m": 0.004}})
    assert "unreadable" not in both and both["lateral_rms_m"]["ratio"] == 1.25


def test_the_job_prints_one_json_document_and_bounds_both_flights(tmp_path, monkeypatch, capsys):
    """The simulated flight beside the emulated one (mission_job.run, which prints its own
    progress and result) goes to stderr; stdout is the job's result alone. --timeout bounds
    both flights."""
    import json
    from sitl import mission_job as mj
    seen = {}

    def fly_emulated(a, robot, log, comp_log, tmp, deadline):
        print("mission_job: uploaded 4 items")
        return {"completed": True, "tracking_truth_vs_reference": {"lateral_rms_m": 0.005}}

    def run(a):
        seen["timeout"] = a.timeout
        print('mission_job: armed\n{"plan": "paper_straight"}\nlog: x.mcap')
        return True, {"completed": True, "tracking_truth_vs_reference": {"lateral_rms_m": 0.004}}

    monkeypatch.setattr(devices_job, "_fly_emulated", fly_emulated)
    monkeypatch.setattr(mj, "run", run)
    rc = devices_job.main(["--log", str(tmp_path / "devices.mcap"), "--timeout", "77"])
    cap = capsys.readouterr()
    res = json.loads(cap.out)  # the whole of stdout
    assert rc == 0 and seen["timeout"] == 77.0
    assert res["truth_emulated_vs_simulated"]["lateral_rms_m"]["ratio"] == 1.25
    assert '{"plan": "paper_straight"}' in cap.err and "uploaded 4 items" in cap.err
