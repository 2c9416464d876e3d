"""A run's MCAP log decodes with the mcap reader: every channel has a JSON schema, the
series hold the run, events are foxglove.Log records, log times are sim time."""

import json

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from companion.mcaplog import SIM_EPOCH_NS
from sitl import scenario
from sitl.runner import run


def test_run_log_decodes_with_the_mcap_reader(tmp_path):
    """Decoded by the mcap package's own readers: JSON channels with json, the numeric series
    (CDR, ros2msg schemas) with mcap-ros2-support's decoder, as Foxglove and PlotJuggler do."""
    s = scenario.load("paper_straight")
    path = tmp_path / "run.mcap"
    res = run(s, s.make_params().replace(estimator="truth"), mcap_path=path, keep_series=False)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        for topic in ("/truth", "/reference", "/errors", "/commands", "/pressure"):
            ch = topics[topic]
            assert ch.message_encoding == "cdr" and summary.schemas[ch.schema_id].encoding == "ros2msg"
        for topic in ("/events", "/tf", "/pose"):
            ch = topics[topic]
            assert ch.message_encoding == "json" and summary.schemas[ch.schema_id].encoding == "jsonschema"
            json.loads(summary.schemas[ch.schema_id].data)
        assert summary.schemas[topics["/events"].schema_id].name == "foxglove.Log"
        assert summary.schemas[topics["/tf"].schema_id].name == "foxglove.FrameTransform"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["run"]["scenario"] == "paper_straight"
        assert float(meta["params"]["mu"]) == 0.57
        counts, last = {}, {}
        for schema, channel, message in reader.iter_messages(topics=["/events", "/tf", "/pose"]):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            last[channel.topic] = json.loads(message.data)
        for schema, channel, message, rec in reader.iter_decoded_messages(
                topics=["/truth", "/reference", "/errors", "/commands", "/pressure"]):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            # log_time is the fixed epoch plus sim time
            assert message.log_time == SIM_EPOCH_NS + round(rec.t_s * 1e9)
            last[channel.topic] = rec
    # 30 s at 50 Hz
    assert counts["/truth"] == counts["/pressure"] == 1500
    assert counts["/events"] >= 2
    assert last["/truth"].x_m > 1.5  # it drove along the 1.65 m line
    # the robot on the wall as Foxglove expects it
    assert last["/tf"]["parent_frame_id"] == "wall" and last["/tf"]["child_frame_id"] == "base_link"
    assert abs(last["/tf"]["translation"]["x"] - last["/truth"].x_m) < 0.01  # pose at 20 Hz
    assert counts["/pose"] > 0
    assert res.metrics["completed"]
