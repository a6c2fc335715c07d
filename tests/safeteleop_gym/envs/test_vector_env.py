"""``QuadrotorVectorEnv``: the vector env ``gymnasium.make_vec`` builds for the package's ids.

It must give the episodes of N single envs for the same seeds (autoreset in Gymnasium's
``next_step`` mode included), the info Gymnasium's own vector envs give, and keep Gymnasium's
vector-env contract: batched spaces, seeds ``s + i``, ``reset_mask``, errors, ``close``.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import safeteleop_gym
from safeteleop_gym.envs import vector
from safeteleop_gym.envs.vector import _ANSWER, _STEP, QuadrotorVectorEnv, _Waiter
from safeteleop_gym.errors import ActionError, ConfigError

ENV_ID = safeteleop_gym.ENV_ID
# Short episodes: every sub-env truncates after 10 steps, and random commands in the room crash
# now and then, so a few dozen steps cross several autoresets of both kinds.
FAST = {"world": "room", "time_limit": 0.5}


def _actions(n: int, steps: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (steps, n, 4)).astype(np.float32)


def _single_episodes(n: int, seed: int, actions: np.ndarray, **kwargs):
    """What N single envs do under Gymnasium's ``next_step`` autoreset: the reference."""
    envs = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    try:
        out = [np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(envs)])]
        ended = [False] * n
        for step_actions in actions:
            rows = []
            for i, env in enumerate(envs):
                if ended[i]:
                    obs, _ = env.reset()
                    rows.append((obs, 0.0, False, False))
                else:
                    obs, reward, terminated, truncated, _ = env.step(step_actions[i])
                    rows.append((obs, reward, terminated, truncated))
                ended[i] = rows[-1][2] or rows[-1][3]
            out.append(tuple(np.array(column) for column in zip(*rows, strict=True)))
        return out
    finally:
        for env in envs:
            env.close()


@pytest.mark.parametrize(
    ("shield", "workers", "spin"),
    [(None, 2, 0.002), ("fastslam", 2, 0.002), (None, 1, 0.002), (None, 2, 0.0)],
)
def test_same_episodes_as_single_envs_for_the_same_seeds(shield, workers, spin):
    n, steps = 3, 36
    actions = _actions(n, steps)
    reference = _single_episodes(n, 7, actions, shield=shield, **FAST)
    envs = gym.make_vec(ENV_ID, num_envs=n, workers=workers, spin=spin, shield=shield, **FAST)
    try:
        assert isinstance(envs.unwrapped, QuadrotorVectorEnv)
        obs, _ = envs.reset(seed=7)
        np.testing.assert_array_equal(obs, reference[0])
        ends = 0
        for t, step_actions in enumerate(actions):
            got = envs.step(step_actions)[:4]
            for name, a, b in zip(
                ("obs", "reward", "terminated", "truncated"), got, reference[t + 1], strict=True
            ):
                np.testing.assert_array_equal(a, b, err_msg=f"step {t}: {name}")
            ends += int(got[2].sum() + got[3].sum())
        assert ends >= n * 2  # autoresets were crossed
    finally:
        envs.close()


def _assert_same_info(got: dict, want: dict, path: str = "info") -> None:
    assert set(got) == set(want), f"{path}: keys {sorted(set(got) ^ set(want))}"
    for key, value in want.items():
        if isinstance(value, dict):
            _assert_same_info(got[key], value, f"{path}[{key!r}]")
        elif value.dtype == object:
            for a, b in zip(got[key], value, strict=True):
                if isinstance(b, safeteleop_gym.SensorFrame):
                    np.testing.assert_array_equal(a.sonar_range, b.sonar_range)
                    assert a.t == b.t and a.layout == b.layout
                else:
                    assert a == b, f"{path}[{key!r}]"
        else:
            assert got[key].dtype == value.dtype and got[key].shape == value.shape, f"{path}[{key!r}]"
            np.testing.assert_array_equal(got[key], value, err_msg=f"{path}[{key!r}]")


def _numeric_part(info: dict) -> dict:
    """``info`` without its object leaves (and their masks): what ``info="numeric"`` carries."""
    out = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = _numeric_part(value)
        elif not key.startswith("_") and value.dtype != object:
            out[key] = value
            out[f"_{key}"] = info[f"_{key}"]
    for key in [k for k in out if isinstance(out[k], dict)]:
        out[f"_{key}"] = info[f"_{key}"]
    return out


@pytest.mark.parametrize("info", ["full", "numeric"])
def test_info_is_merged_as_gymnasiums_vector_envs_merge_it(info):
    n, steps = 2, 14
    kwargs = {"shield": "fastslam", **FAST}
    envs = gym.make_vec(ENV_ID, num_envs=n, info=info, **kwargs)
    reference = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kwargs)
    keep = (lambda d: d) if info == "full" else _numeric_part
    try:
        _assert_same_info(envs.reset(seed=3)[1], keep(reference.reset(seed=3)[1]))
        for step_actions in _actions(n, steps, seed=1):
            _assert_same_info(envs.step(step_actions)[4], keep(reference.step(step_actions)[4]))
        if info == "numeric":  # what crosses no pipe is not there
            assert "sensors" not in envs.step(step_actions)[4]
    finally:
        envs.close()
        reference.close()


def test_spaces_seeds_and_reset_mask():
    envs = QuadrotorVectorEnv(num_envs=3, workers=2, **FAST)
    try:
        assert len(envs.local_envs) == 1  # the caller, who also does each step's serial work, steps fewer
        single = gym.make(ENV_ID, **FAST)
        assert envs.single_observation_space == single.observation_space
        assert envs.single_action_space == single.action_space
        assert envs.observation_space.shape == (3, *single.observation_space.shape)
        assert envs.action_space.shape == (3, 4) and envs.action_space.dtype == np.float32
        assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        single.close()

        obs, info = envs.reset(seed=[5, 6, 7])
        assert obs in envs.observation_space and info["t"].shape == (3,)
        same, _ = envs.reset(seed=5)  # an int seed s gives the sub-envs s, s + 1, s + 2
        np.testing.assert_array_equal(obs, same)
        for step_actions in _actions(3, 4):
            obs, reward, terminated, truncated, info = envs.step(step_actions)
        assert reward.dtype == np.float64 and terminated.dtype == truncated.dtype == np.bool_
        assert np.all(info["t"] > 0)

        mask = np.array([False, True, False])
        after, info = envs.reset(seed=5, options={"reset_mask": mask})
        np.testing.assert_array_equal(after[0], obs[0])  # not reset: as it was
        np.testing.assert_array_equal(after[1], same[1])  # reset with seed 5 + 1
        np.testing.assert_array_equal(info["_t"], mask)
        assert info["t"][1] == 0.0
        with pytest.raises(ValueError, match="reset_mask"):
            envs.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
        with pytest.raises(ValueError, match="num_envs=3"):
            envs.reset(seed=[1, 2])
    finally:
        envs.close()


def test_bad_actions_and_arguments_say_what_is_wrong():
    with pytest.raises(ConfigError, match="workers"):
        QuadrotorVectorEnv(num_envs=2, workers=3)
    with pytest.raises(ConfigError, match="num_envs"):
        QuadrotorVectorEnv(num_envs=0)
    with pytest.raises(ConfigError, match="info"):
        QuadrotorVectorEnv(num_envs=1, info="sensors")
    for spin in (-0.001, 2.0, "fast", True):
        with pytest.raises(ConfigError, match="spin"):
            QuadrotorVectorEnv(num_envs=1, spin=spin)
    with pytest.raises(ConfigError, match="record"):
        QuadrotorVectorEnv(num_envs=2, record="flight.jsonl")
    with pytest.raises(ConfigError, match="world"):
        QuadrotorVectorEnv(num_envs=2, world="no-such-world")

    envs = QuadrotorVectorEnv(num_envs=2, **FAST)
    try:
        envs.reset(seed=0)
        with pytest.raises(ActionError, match=r"shape \(2, 4\)"):
            envs.step(np.zeros(4))
        bad = np.zeros((2, 4))
        bad[1, 2] = np.nan
        with pytest.raises(ActionError, match=r"sub-envs \[1\]"):
            envs.step(bad)
        # An error raised in a worker arrives as itself; the env stays usable.
        with pytest.raises(ConfigError, match="options"):
            envs.reset(seed=0, options={"wind": 3})
        obs, *_ = envs.step(np.zeros((2, 4)))
        assert np.all(np.isfinite(obs))
        assert envs.call("dt") == (0.05, 0.05)
    finally:
        envs.close()
    envs.close()  # a second close is harmless
    with pytest.raises(RuntimeError, match="closed"):
        envs.step(np.zeros((2, 4)))


def test_gymnasium_vector_wrappers_and_family_ids_work():
    envs = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.make_vec("SafeTeleop/Forest-v0", num_envs=2, time_limit=0.25)
    )
    try:
        assert isinstance(envs.unwrapped, QuadrotorVectorEnv)
        envs.reset(seed=0)
        for step_actions in _actions(2, 6):
            *_, info = envs.step(step_actions)
            if "episode" in info:
                break
        assert "episode" in info and info["_episode"].any()
        worlds = envs.unwrapped.call("world_seed")
        assert all(seed >= 1_000_000 for seed in worlds)  # the family id's test split
    finally:
        envs.close()


def test_workers_started_by_spawn_give_the_same_episodes():
    actions = _actions(2, 12)
    envs = {ctx: QuadrotorVectorEnv(num_envs=2, context=ctx, **FAST) for ctx in ("spawn", None)}
    try:
        runs = {}
        for ctx, env in envs.items():
            obs = [env.reset(seed=11)[0]] + [env.step(a)[0] for a in actions]
            runs[ctx] = np.stack(obs)
        np.testing.assert_array_equal(runs["spawn"], runs[None])
    finally:
        for env in envs.values():
            env.close()


def test_a_dead_worker_is_reported_not_waited_for():
    envs = QuadrotorVectorEnv(num_envs=2, **FAST)
    try:
        envs.reset(seed=0)
        envs.processes[0].kill()
        envs.processes[0].join()
        with pytest.raises(RuntimeError, match="worker process died"):
            envs.step(np.zeros((2, 4)))
    finally:
        envs.close()


def test_render_gives_every_sub_envs_frame():
    envs = QuadrotorVectorEnv(num_envs=2, render_mode="rgb_array", **FAST)
    try:
        envs.reset(seed=0)
        frames = envs.render()
        assert len(frames) == 2 and all(
            f.ndim == 3 and f.shape[2] == 3 and f.dtype == np.uint8 for f in frames
        )
    finally:
        envs.close()
    with pytest.raises(ConfigError, match="render_mode"):
        QuadrotorVectorEnv(num_envs=2, render_mode="human")


def test_a_step_crosses_no_pipe_and_long_messages_cross_both_ways():
    """A step is signalled by semaphores only; what has a payload goes through the pipe, any size."""
    envs = QuadrotorVectorEnv(num_envs=2, **FAST)
    try:
        envs.reset(seed=0)
        (link,) = envs._links
        for step_actions in _actions(2, 3):
            envs.step(step_actions)
            assert link.control[_ANSWER] == _STEP  # the rows said it all
            assert not link.conn.poll()  # and nothing waits in the pipe
        # Several MB each way: more than a pipe's buffer, so each side must read while the
        # other writes (a sender that signalled only after writing would deadlock here).
        big = np.arange(600_000, dtype=np.float64)
        assert envs.call("set_wrapper_attr", "scratch", big) == (True, True)
        back = envs.call("scratch")
        np.testing.assert_array_equal(back[1], big)
        envs.step(np.zeros((2, 4)))  # and the semaphores are still in step
    finally:
        envs.close()


def test_workers_of_a_killed_caller_exit(tmp_path):
    """A caller killed outright never sends ``close``: its workers notice and exit on their own."""
    script, pid_file = tmp_path / "caller.py", tmp_path / "pids"
    script.write_text(
        "import os, signal, sys\n"
        "from safeteleop_gym.envs.vector import QuadrotorVectorEnv\n"
        "envs = QuadrotorVectorEnv(num_envs=3, workers=3, world='room', time_limit=0.5)\n"
        "envs.reset(seed=0)\n"
        f"open({str(pid_file)!r}, 'w').write(' '.join(str(p.pid) for p in envs.processes))\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    # No pipes to the caller: orphaned workers would hold them open.
    done = subprocess.run([sys.executable, str(script)], stdout=subprocess.DEVNULL, timeout=120)
    pids = [int(p) for p in pid_file.read_text().split()]
    assert len(pids) == 2 and done.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_running(pid) for pid in pids):
        time.sleep(0.1)
    assert not any(_running(pid) for pid in pids)


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie, already exited, is not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


class _Clock:
    """A fake ``time`` for the vector module: each read advances it by 1 us."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        self.now += 1e-6
        return self.now


class _SlowSemaphore:
    """Never free at once; a blocking take returns ``delay`` seconds later on ``clock``."""

    def __init__(self, clock: _Clock) -> None:
        self.clock = clock
        self.delay = 0.0

    def acquire(self, block: bool = True, timeout: float | None = None) -> bool:
        if block:
            self.clock.now += self.delay
        return block


def test_a_waiting_process_stops_polling_while_waits_outlast_the_poll_and_resumes_after(monkeypatch):
    """Polling pays only if the other side answers meanwhile (else it takes a core it may need)."""
    clock = _Clock()
    monkeypatch.setattr(vector, "time", clock)
    semaphore = _SlowSemaphore(clock)
    waiter = _Waiter(semaphore, 0.002, alive=lambda: None)
    semaphore.delay = 0.01  # outlasts the 2 ms poll: the budget halves, then stops
    budgets = []
    for _ in range(8):
        waiter.acquire()
        budgets.append(waiter.budget)
    assert budgets == [0.001, 0.0005, 0.00025, 0.000125, 6.25e-05, 3.125e-05, 0.0, 0.0]
    semaphore.delay = 0.0  # answered at once: the poll grows back from FLOOR to the limit
    budgets = []
    for _ in range(4):
        waiter.acquire()
        budgets.append(waiter.budget)
    assert budgets == [2e-05, 4e-05, 8e-05, 0.00016]
    assert _Waiter(semaphore, 0.0, alive=lambda: None).budget == 0.0  # spin=0 never polls
