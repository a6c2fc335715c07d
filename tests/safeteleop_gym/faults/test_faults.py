"""Fault settings and the fault injector, on synthetic frames (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeteleop_gym import SensorFrame, SonarStatus
from safeteleop_gym.errors import ConfigError
from safeteleop_gym.faults import FIELDS, PROFILES, FaultConfig, FaultInjector, resolve_faults
from safeteleop_gym.sensors.presets import load_sensors

LAYOUT, SENSORS = load_sensors("paper-sim")
N = LAYOUT.n
V, E, I = int(SonarStatus.VALID), int(SonarStatus.NO_ECHO), int(SonarStatus.INVALID)


def frame(t: float, ranges=None, status=None, yaw: float = 0.3, velocity=(1.0, 0.0, 0.0)) -> SensorFrame:
    """A frame: front 3 m, left 1 m, back NO_ECHO, right INVALID, up 2 m, down 1.5 m (by default)."""
    st = np.array([V, V, E, I, V, V] if status is None else status, dtype=np.int8)
    r = np.array([3.0, 1.0, 5.0, np.nan, 2.0, 1.5] if ranges is None else ranges, dtype=np.float64)
    return SensorFrame(
        t=t,
        sonar_range=r,
        sonar_status=st,
        altitude=1.5,
        attitude=(0.01, -0.02, yaw),
        velocity=velocity,
        layout=LAYOUT,
    )


def moving_frames(n: int, dt: float = 0.05) -> list[SensorFrame]:
    """Frames whose front range shrinks by 1 cm each period (so a delay can be read off)."""
    return [frame(k * dt, ranges=[4.0 - 0.01 * k, 1.0, 5.0, np.nan, 2.0, 1.5]) for k in range(n)]


def assert_contract(f: SensorFrame) -> None:
    """What every frame must satisfy (sensor_frame.py): statuses, NaN only where allowed."""
    st, r = f.sonar_status, f.sonar_range
    assert set(np.unique(st)) <= {V, E, I}
    valid = st == V
    assert np.all(np.isfinite(r[valid]))
    assert np.all((r[valid] >= LAYOUT.min_range[valid]) & (r[valid] <= LAYOUT.max_range[valid]))
    assert np.array_equal(r[st == E], LAYOUT.max_range[st == E])
    assert np.all(np.isnan(r[st == I]))
    assert np.all(np.isfinite(f.attitude)) and -math.pi <= f.attitude[2] < math.pi


# --- FaultConfig and resolve_faults -------------------------------------------------------------


def test_profiles_are_none_mild_harsh_and_grow_harsher():
    assert tuple(PROFILES) == ("none", "mild", "harsh")
    none, mild, harsh = PROFILES.values()
    assert not none.active and mild.active and harsh.active
    for f in ("sonar_dropout", "noise_scale", "spurious_echo", "latency", "yaw_bias"):
        assert getattr(none, f) <= getattr(mild, f) < getattr(harsh, f), f
    assert harsh.stuck_sonar is not None


@pytest.mark.parametrize("spec", [None, "none"])
def test_none_means_no_fault(spec):
    assert resolve_faults(spec) == FaultConfig() and not resolve_faults(spec).active


def test_resolve_names_dicts_and_configs():
    assert resolve_faults("harsh") is PROFILES["harsh"]
    cfg = FaultConfig(latency=0.1)
    assert resolve_faults(cfg) is cfg
    d = resolve_faults({"sonar_dropout": 0.3, "velocity_bias": 0.5})
    assert d.sonar_dropout == 0.3 and d.velocity_bias == (0.5, 0.5, 0.5) and d.latency == 0
    m = resolve_faults({"profile": "mild", "latency": 0.1})
    assert m.latency == 0.1 and m.sonar_dropout == PROFILES["mild"].sonar_dropout
    assert FaultConfig(**PROFILES["harsh"].to_dict()) == PROFILES["harsh"]


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("sonar_dropout", 1.5, "[0, 1]"),
        ("sonar_dropout", -0.1, "[0, 1]"),
        ("sonar_dropout", math.nan, "finite"),
        ("noise_scale", -1.0, ">= 0"),
        ("spurious_echo", 2, "[0, 1]"),
        ("spurious_range", (1.0, 0.5), "lo <= hi"),
        ("spurious_range", (-0.1, 0.5), "0 <= lo"),
        ("spurious_range", 0.5, "two numbers"),
        ("stuck_sonar", -1, "index"),
        ("stuck_sonar", 1.5, "index"),
        ("stuck_sonar", True, "index"),
        ("stuck_from", -2.0, ">= 0"),
        ("latency", -0.05, ">= 0"),
        ("latency", math.inf, "finite"),
        ("yaw_bias", 3.5, "[-pi, pi]"),
        ("velocity_bias", (1.0, 2.0), "3 numbers"),
        ("velocity_bias", (0.0, math.nan, 0.0), "finite"),
        ("sonar_dropout", "high", "a number"),
    ],
)
def test_out_of_range_setting_is_rejected_naming_the_field(field, value, words):
    with pytest.raises(ConfigError) as e:
        resolve_faults({field: value})
    msg = str(e.value)
    assert msg.startswith(f"faults.{field}:") and words in msg, msg


def test_unknown_keys_and_profiles_are_named():
    with pytest.raises(ConfigError, match=r"unknown fields dropuot, lag; fields are sonar_dropout"):
        resolve_faults({"dropuot": 0.1, "lag": 1})
    with pytest.raises(ConfigError, match=r"unknown profile 'brutal'; profiles are none, mild, harsh"):
        resolve_faults("brutal")
    with pytest.raises(ConfigError, match=r"faults.profile: unknown profile 'x'"):
        resolve_faults({"profile": "x"})
    with pytest.raises(ConfigError, match=r"faults: expected None, a profile name"):
        resolve_faults(0.5)
    assert set(FIELDS) == set(FaultConfig().to_dict())


def test_latency_must_be_whole_control_periods_and_stuck_sonar_must_exist():
    assert FaultInjector({"latency": 0.15}, 0, dt=0.05).latency_steps == 3
    with pytest.raises(ConfigError, match=r"faults.latency: must be a whole number of control periods"):
        FaultInjector({"latency": 0.07}, 0, dt=0.05)
    with pytest.raises(ConfigError, match=r"faults.stuck_sonar: index 6 out of range for 6 sonars"):
        FaultInjector({"stuck_sonar": 6}, 0, layout=LAYOUT)
    inj = FaultInjector({"stuck_sonar": 9}, 0)
    with pytest.raises(ConfigError, match=r"faults.stuck_sonar"):
        inj.reset(frame(0.0))


# --- the injector -------------------------------------------------------------------------------


def run(spec, frames, seed=0, **kw) -> list[SensorFrame]:
    inj = FaultInjector(spec, np.random.default_rng(seed), layout=LAYOUT, **kw)
    out = [inj.reset(frames[0])]
    out += [inj.apply(f) for f in frames[1:]]
    return out


def test_no_fault_passes_frames_through_and_draws_nothing():
    rng = np.random.default_rng(5)
    state = rng.bit_generator.state
    inj = FaultInjector("none", rng)
    frames = moving_frames(5)
    assert inj.reset(frames[0], rng) is frames[0]
    assert all(inj.apply(f) is f for f in frames[1:])
    assert rng.bit_generator.state == state


def test_harsh_frames_keep_the_contract_and_the_seed_fixes_them():
    frames = moving_frames(400)
    a = run("harsh", frames, seed=1)
    b = run("harsh", frames, seed=1)
    c = run("harsh", frames, seed=2)
    for f in a:
        assert_contract(f)

    def same(p, q):
        eq = np.array_equal
        return all(eq(x.sonar_range, y.sonar_range, equal_nan=True) for x, y in zip(p, q, strict=True))

    assert same(a, b) and not same(a, c)
    assert [f.t for f in a] == [f.t for f in frames]  # stamped with the current time


def test_injector_does_not_consume_the_generator_it_is_handed():
    """The env's own draws (world, sensor noise) are the same with and without faults."""
    rng = np.random.default_rng(3)
    ref = np.random.default_rng(3).random(4)
    run("harsh", moving_frames(10))
    FaultInjector("harsh", rng).reset(frame(0.0), rng)
    assert np.array_equal(rng.random(4), ref)


def test_dropout_rate_and_lost_readings():
    frames = [frame(k * 0.05) for k in range(3000)]
    out = run({"sonar_dropout": 0.2}, frames)
    st = np.array([f.sonar_status for f in out])
    was = np.array([f.sonar_status for f in frames])
    lost = (st == I) & (was != I)
    rate = lost.sum() / (was != I).sum()
    assert abs(rate - 0.2) < 0.015  # 15000 trials: 5 standard errors
    kept = st != I
    assert np.array_equal(st[kept], was[kept])


def test_noise_std_is_scale_times_the_sonar_noise_and_spares_no_echo():
    frames = [frame(k * 0.05) for k in range(4000)]
    out = run({"noise_scale": 5.0}, frames, noise_std=SENSORS.noise_std)
    front = np.array([f.sonar_range[0] for f in out]) - 3.0
    assert abs(front.std() - 5.0 * 0.02) < 0.006 and abs(front.mean()) < 0.005
    assert all(f.sonar_range[2] == 5.0 and f.sonar_status[2] == E for f in out)
    near = run({"noise_scale": 50.0}, frames[:500], noise_std=SENSORS.noise_std)
    for f in near:  # 1 m sonar with 1 m of noise: clipped, never below min_range
        assert_contract(f)


def test_spurious_echoes_are_short_and_never_hide_an_obstacle():
    frames = [frame(k * 0.05) for k in range(2000)]
    out = run({"spurious_echo": 0.1, "spurious_range": (0.5, 1.5)}, frames)
    r = np.array([f.sonar_range for f in out])
    st = np.array([f.sonar_status for f in out])
    base = frames[0].sonar_range
    changed = ~np.isclose(r, base, equal_nan=True)
    assert changed[:, 2].mean() == pytest.approx(0.1, abs=0.02)  # NO_ECHO -> echo
    assert changed[:, 3].mean() == pytest.approx(0.1, abs=0.02)  # INVALID -> echo
    assert np.all(st[changed] == V)
    assert np.all(r[changed] <= 1.5) and np.all(r[changed] >= 0.5)
    assert np.all(r[:, 1] <= 1.0)  # the 1 m reading is never made longer


def test_stuck_sonar_repeats_its_reading_from_the_stuck_time():
    frames = moving_frames(60)
    out = run({"stuck_sonar": 0, "stuck_from": 1.0, "sonar_dropout": 0.5}, frames)
    front = np.array([f.sonar_range[0] for f in out])
    k0 = 20  # t = 1.0 s
    assert np.all(front[k0:] == frames[k0].sonar_range[0])  # held, and spared by the dropout
    assert np.isnan(front[:k0]).any()  # before sticking, it drops out like the others


def test_latency_hands_out_the_frame_of_k_periods_ago_stamped_now():
    frames = moving_frames(30)
    out = run({"latency": 0.15}, frames)
    front = np.array([f.sonar_range[0] for f in out])
    true = np.array([f.sonar_range[0] for f in frames])
    assert np.array_equal(front[3:], true[:-3])
    assert np.all(front[:3] == true[0])  # the reset frame until the buffer fills
    assert [f.t for f in out] == [f.t for f in frames]


def test_yaw_and_velocity_bias_wrap_and_keep_nan():
    cfg = {"yaw_bias": 0.5, "velocity_bias": (0.2, -0.1, 0.0)}
    out = run(cfg, [frame(0.0, yaw=3.0), frame(0.05, yaw=-0.1, velocity=(np.nan, np.nan, np.nan))])
    assert out[0].attitude[2] == pytest.approx(3.5 - 2 * math.pi)
    assert out[1].attitude[2] == pytest.approx(0.4)
    assert np.allclose(out[0].velocity, (1.2, -0.1, 0.0)) and np.all(np.isnan(out[1].velocity))
    assert np.array_equal(out[0].attitude[:2], (0.01, -0.02))


def test_streams_are_independent_one_fault_does_not_reshuffle_another():
    frames = [frame(k * 0.05) for k in range(300)]
    alone = run({"sonar_dropout": 0.3}, frames, seed=4)
    both = run({"sonar_dropout": 0.3, "noise_scale": 3.0, "spurious_echo": 0.05}, frames, seed=4)
    lost_alone = np.array([f.sonar_status == I for f in alone])
    lost_both = np.array([np.isnan(f.sonar_range) for f in both])
    # Spurious echoes land before the dropout stage, so every reading lost alone is lost with both.
    assert np.array_equal(lost_alone[:, [0, 1, 2, 4, 5]], lost_both[:, [0, 1, 2, 4, 5]])


def test_reset_with_a_new_generator_restarts_the_episode_stream():
    frames = moving_frames(50)
    inj = FaultInjector("harsh", 0, layout=LAYOUT)
    first = [inj.reset(frames[0], np.random.default_rng(9))] + [inj.apply(f) for f in frames[1:]]
    again = [inj.reset(frames[0], np.random.default_rng(9))] + [inj.apply(f) for f in frames[1:]]
    for x, y in zip(first, again, strict=True):
        assert np.array_equal(x.sonar_range, y.sonar_range, equal_nan=True)
        assert np.array_equal(x.sonar_status, y.sonar_status)
