"""The pieces of the reproduction: hand-placed readings, rest detection, JSON values, the true-pose map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym import SonarStatus, load_world
from safeteleop_gym.reproduce import real_world, table1
from safeteleop_gym.reproduce._common import jsonable, rests
from safeteleop_gym.reproduce.hand_placed import PlacedSensors, rotation
from shields.fastslam import OCCUPIED, UNKNOWN

FRONT = 0  # paper-real: front, left, back, right


@pytest.fixture(scope="module")
def placed():
    sensors = PlacedSensors(table1.WORLD, "paper-real", seed=0)
    yield sensors
    sensors.close()


def test_level_front_sonar_reads_the_wall(placed):
    x = 2.72
    frame = placed.read((x, 0.5, 1.5), (0.0, 0.0, 0.0))
    assert frame.sonar_status[FRONT] == SonarStatus.VALID
    # Sonar 0.2 m ahead of the centre; wall face at WALL_X; 3 cm noise.
    assert frame.sonar_range[FRONT] == pytest.approx(table1.WALL_X - x - 0.2, abs=0.15)
    assert math.isnan(frame.altitude) and np.all(np.isnan(frame.velocity))


def test_far_wall_reads_no_echo_and_pitch_hides_it(placed):
    far = placed.read((0.75, 0.5, 1.5), (0.0, 0.0, 0.0))
    assert far.sonar_status[FRONT] == SonarStatus.NO_ECHO  # 4.35 m > 3 m range
    # Pitched 30 deg nose down 1.4 m from the wall: the cone's upper rays still meet it, but no
    # sonar faces the horizontal motion any more (the reactive method's blind spot).
    pitched = placed.read((3.89, 0.5, 1.5), (0.0, math.radians(30.0), 0.0))
    rot = rotation(*pitched.attitude)
    boresight = rot @ np.array([1.0, 0.0, 0.0])
    assert math.degrees(math.acos(boresight[0])) > 15.0
    assert pitched.sonar_status[FRONT] == SonarStatus.VALID and pitched.sonar_range[FRONT] < 2.0


def test_rotation_is_body_to_world_with_nose_down_pitch():
    r = rotation(0.0, math.radians(30.0), math.pi / 2)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    forward = r @ np.array([1.0, 0.0, 0.0])
    assert forward[2] < 0  # positive pitch: nose down
    assert forward[1] > 0.8  # yaw 90 deg: forward is +y


def test_same_seed_same_frames_and_bad_pose():
    a = PlacedSensors(table1.WORLD, "paper-real", seed=3)
    b = PlacedSensors(table1.WORLD, "paper-real", seed=3)
    try:
        for _ in range(3):
            fa, fb = a.read((1.0, 0.5, 1.5)), b.read((1.0, 0.5, 1.5))
            np.testing.assert_array_equal(fa.sonar_range, fb.sonar_range)
            np.testing.assert_array_equal(fa.attitude, fb.attitude)
        with pytest.raises(ValueError, match="position"):
            a.read((1.0, math.nan, 1.5))
        with pytest.raises(ValueError, match="attitude"):
            a.read((1.0, 0.5, 1.5), (0.0, 0.0))
    finally:
        a.close()
        b.close()
        b.close()  # harmless twice


def test_rests_need_motion_first():
    v = np.array([0.0, 0.1, 1.5, 2.0, 0.2, 0.1, 1.2, 0.1, 0.0])
    assert rests(v) == [4, 7]
    assert rests(v, start=5) == [7]
    assert rests(np.zeros(5)) == []
    assert rests(v, stop=6) == [4]


def test_jsonable():
    out = jsonable({"a": np.float32(1.23456), "b": [np.inf, np.nan], "c": np.arange(2), "d": np.bool_(True)})
    assert out == {"a": 1.2346, "b": [None, None], "c": [0, 1], "d": True}


def test_true_pose_map_matches_ground_truth():
    r = real_world.run(runs=1, ablation=False)
    world = load_world(real_world.LAB)
    nx, ny = r.truth_map.shape
    truth = world.occupancy_grid(1.0, origin=(r.map_origin[0], r.map_origin[1], 1.0), shape=(nx, ny, 1))
    gt = truth.data[:, :, 0]
    occupied = r.truth_map == OCCUPIED
    assert occupied.sum() >= 10
    # With the true poses every wall the sonars saw is where the world has it (to a cell).
    near = gt | np.roll(gt, 1, 0) | np.roll(gt, -1, 0) | np.roll(gt, 1, 1) | np.roll(gt, -1, 1)
    assert np.mean(near[occupied]) > 0.9
    # Nothing is mapped that no 3 m sonar could reach from the trajectory.
    known = np.argwhere(r.truth_map != UNKNOWN)
    centres = r.map_origin + (known + 0.5)
    reach = np.min(np.linalg.norm(centres[:, None, :] - r.positions[None, :, :2], axis=2), axis=1)
    assert reach.max() < 3.2 + 1.5


def test_spread_labels_keeps_order_bounds_and_room():
    from safeteleop_gym.reproduce.figures import spread_labels

    # Fig. 13's case: poses 2 and 4 (and 3 between them) wanted overlapping places.
    centers, widths = [0.75, 1.65, 2.1, 2.7, 3.85], [1.0, 1.0, 1.1, 1.0, 1.1]
    xs = spread_labels(centers, widths, gap=0.1, bounds=(0.0, 6.0))
    assert xs == sorted(xs)
    for k in range(4):
        assert xs[k + 1] - xs[k] >= 0.5 * (widths[k] + widths[k + 1]) + 0.1 - 1e-9
    assert xs[0] - 0.5 * widths[0] >= 0.0 and xs[-1] + 0.5 * widths[-1] <= 6.0
    # Apart already: left where they are.
    assert spread_labels([0.0, 5.0], [1.0, 1.0], gap=0.1) == [0.0, 5.0]
    # One overlapping pair moves symmetrically about its wishes.
    assert spread_labels([1.0, 1.2], [1.0, 1.0]) == pytest.approx([0.6, 1.6])


def test_fig13_labels_do_not_overlap(monkeypatch, tmp_path):
    from matplotlib.text import Text

    from safeteleop_gym.reproduce import figures

    kept = {}

    def keep(fig, path):
        fig.tight_layout()
        kept["fig"] = fig

    monkeypatch.setattr(figures, "_save", keep)
    figures.fig13(table1.run(seed=0), tmp_path / "fig13.png")
    fig = kept["fig"]
    renderer = fig.canvas.get_renderer()
    boxes = [Text.get_window_extent(t, renderer) for t in fig.axes[0].texts]  # the text, not the leader
    assert len(boxes) == 5
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b), (a, b)
