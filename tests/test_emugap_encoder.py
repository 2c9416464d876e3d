"""The emulated ODrive axes send one encoder frame per encoder-model sample when
encoder_period_s = 0 (what sitl devices uses), none in between."""

from companion.drivers import odrive_frames as F
from sitl.devices.odrive_emu import ODriveAxisEmu, track_axes


def _encoder_frames(msgs):
    return [m for m in msgs if F.split_id(m.arbitration_id)[1] == F.CMD_GET_ENCODER_ESTIMATES]


def test_one_frame_per_measurement():
    ax = ODriveAxisEmu(0, encoder_period_s=0.0)
    assert _encoder_frames(ax.poll(0.0)) == []  # nothing measured yet
    ax.measure(1.0)
    assert len(_encoder_frames(ax.poll(0.005))) == 1
    for t in (0.010, 0.015, 0.020):  # polled again without a new sample: no repeat
        assert _encoder_frames(ax.poll(t)) == []
    ax.measure(2.0)
    (msg,) = _encoder_frames(ax.poll(0.025))
    _pos, vel = F.decode_f32x2(msg.data)
    assert abs(vel - 2.0 * 20.0 / (2 * 3.141592653589793)) < 1e-5


def test_timer_default_unchanged():
    ax = ODriveAxisEmu(0)
    ax.measure(1.0)
    n = sum(len(_encoder_frames(ax.poll(k * 0.005))) for k in range(21))  # 0 .. 100 ms
    assert n == 11  # every 10 ms, as ODrive's default


def test_emulator_tracks_use_per_sample_frames():
    import inspect
    from sitl.devices import emulator
    assert "encoder_period_s=0.0" in inspect.getsource(emulator._Tracks.__init__)
    left, right = track_axes(encoder_period_s=0.0)
    assert left.encoder_period_s == right.encoder_period_s == 0.0
