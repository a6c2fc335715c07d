"""SensorFrame and SensorLayout: validation and value equality."""

import numpy as np
import pytest

from safeteleop_gym import SensorFrame, SensorLayout, SonarStatus


def _layout(max_range=5.0) -> SensorLayout:
    return SensorLayout(
        directions=[[1, 0, 0], [0, 1, 0]],
        positions=np.zeros((2, 3)),
        fov=np.radians(30),
        min_range=0.1,
        max_range=max_range,
        rate_hz=20.0,
    )


def _frame(layout, altitude=np.nan, r0=2.0) -> SensorFrame:
    return SensorFrame(
        t=0.5,
        sonar_range=[r0, np.nan],
        sonar_status=[SonarStatus.VALID, SonarStatus.INVALID],
        altitude=altitude,
        attitude=[0, 0, 0.1],
        velocity=[np.nan] * 3,
        layout=layout,
    )


def test_frames_with_the_same_values_are_equal_even_with_nan():
    assert _frame(_layout()) == _frame(_layout())


def test_frames_differ_when_a_reading_or_the_layout_differs():
    layout = _layout()
    assert _frame(layout) != _frame(layout, r0=2.5)
    assert _frame(layout) != _frame(layout, altitude=1.0)
    assert _frame(layout) != _frame(_layout(max_range=3.0))


def test_layout_normalises_directions_and_freezes_arrays():
    layout = SensorLayout(
        directions=[[2, 0, 0]], positions=[[0, 0, 0]], fov=0.5, min_range=0.1, max_range=4, rate_hz=10
    )
    assert np.allclose(layout.directions, [[1, 0, 0]])
    with pytest.raises(ValueError):
        layout.fov[0] = 1.0


@pytest.mark.parametrize(
    "field, value, message",
    [("fov", 4.0, "fov"), ("max_range", 0.05, "max_range"), ("rate_hz", 0.0, "rate_hz")],
)
def test_layout_rejects_nonsense_naming_the_field(field, value, message):
    kwargs = dict(
        directions=[[1, 0, 0]], positions=[[0, 0, 0]], fov=0.5, min_range=0.1, max_range=4, rate_hz=10
    )
    kwargs[field] = value
    with pytest.raises(ValueError, match=message):
        SensorLayout(**kwargs)


def test_frame_rejects_wrong_shapes_and_statuses():
    layout = _layout()
    with pytest.raises(ValueError, match="sonar_range"):
        SensorFrame(0, [1.0], [0, 0], np.nan, [0, 0, 0], [0, 0, 0], layout)
    for bad in ([0, 7], [-1, 0], [3, 2]):
        with pytest.raises(ValueError, match="sonar_status"):
            SensorFrame(0, [1.0, 1.0], bad, np.nan, [0, 0, 0], [0, 0, 0], layout)


def test_with_sonars_equals_a_rebuilt_frame_and_checks_what_it_takes():
    layout = _layout()
    frame = _frame(layout, altitude=1.5)
    rng, status = np.array([np.nan, 3.0]), np.array([SonarStatus.INVALID, SonarStatus.VALID], dtype=np.int8)
    edited = frame.with_sonars(rng, status)
    rebuilt = SensorFrame(frame.t, rng, status, frame.altitude, frame.attitude, frame.velocity, layout)
    assert edited == rebuilt and edited != frame
    assert edited.sonar_range is rng and not rng.flags.writeable and not status.flags.writeable
    assert edited.attitude is frame.attitude and edited.layout is layout and edited.t == frame.t
    assert frame.sonar_status.tolist() == [SonarStatus.VALID, SonarStatus.INVALID]  # the source is untouched
    with pytest.raises(ValueError, match="^sonar_range: expected float64 of shape"):
        frame.with_sonars(np.zeros(3), np.zeros(2, dtype=np.int8))
    with pytest.raises(ValueError, match="^sonar_status: expected int8 of shape"):
        frame.with_sonars(np.zeros(2), np.zeros(2, dtype=np.int64))
    with pytest.raises(ValueError, match="^sonar_status: values must be SonarStatus"):
        frame.with_sonars(np.zeros(2), np.array([0, 5], dtype=np.int8))


def test_a_frame_survives_pickling_with_its_values_and_read_only_arrays():
    import copy
    import pickle

    frame = _frame(_layout(), altitude=1.25)
    for again in (pickle.loads(pickle.dumps(frame)), copy.deepcopy(frame)):
        assert again == frame
        assert again.t == 0.5 and again.altitude == 1.25
        for name in ("sonar_range", "sonar_status", "attitude", "velocity"):
            array = getattr(again, name)
            assert array.dtype == getattr(frame, name).dtype
            assert not array.flags.writeable, name
        assert again.valid.tolist() == [True, False]


def test_unpickled_frames_share_one_layout_object_per_process():
    # A vector env's worker sends a frame every step: the receiver must not rebuild the layout each time.
    import pickle

    layout = _layout()
    a, b = (pickle.loads(pickle.dumps(_frame(layout, r0=r))) for r in (1.0, 2.0))
    assert a.layout is b.layout
    assert a.layout == layout
    assert pickle.loads(pickle.dumps(_layout(max_range=3.0))) != layout
    assert len(pickle.dumps(a)) < 2 * len(pickle.dumps(layout))
