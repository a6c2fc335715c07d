"""``bench --ray ADDRESS`` against a cluster started as a user starts one: ``ray start --head`` and a
second ``ray start --address`` node on this machine. The rows equal a local run's; an address where
no cluster answers fails fast with one clear line.

The two nodes run in their own process groups with their own temporary directory and are stopped
by process group in a finalizer (never ``ray stop``, which would stop every Ray on the machine).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

RAY = Path(sys.executable).with_name("ray")
SAFETELEOP = Path(sys.executable).with_name("safeteleop")
MATRIX = ["--pilots", "straight,random", "--shields", "none,reactive", "--worlds", "paper-wall"]
MATRIX += ["--episodes", "2", "--max-time", "2", "--no-plots", "--no-progress"]
#: What an episode's row says about the flight (not where or how long it ran).
FLIGHT_FIELDS = ("key", "collision", "success", "outcome", "steps", "min_clearance_m", "mean_speed_mps")
FLIGHT_FIELDS += ("intervention_rate", "mean_command_deviation", "world_key", "pilot_seed")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict[str, str]:
    return {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}


def _active_nodes(address: str) -> int:
    out = subprocess.run(
        [str(RAY), "status", f"--address={address}"], capture_output=True, text=True, env=_env(), timeout=60
    )
    active = out.stdout.split("Active:", 1)[-1].split("Pending:", 1)[0]
    return sum(
        line.strip().endswith(tuple("0123456789abcdef")) and "node_" in line for line in active.splitlines()
    )


@pytest.fixture
def cluster():
    """A two-node Ray cluster on this machine, one CPU each; yields its address."""
    if not RAY.exists():
        pytest.skip("the ray command line is not installed")
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths have a length limit
    common = ["--num-cpus=1", "--node-ip-address=127.0.0.1", "--block", "--disable-usage-stats"]
    logs = open(Path(temp) / "start.log", "wb")  # noqa: SIM115  (closed in the finalizer)
    procs = []

    def start(*argv: str) -> None:
        procs.append(
            subprocess.Popen(
                [str(RAY), "start", *argv, *common],
                stdout=logs,
                stderr=subprocess.STDOUT,
                env=_env(),
                start_new_session=True,
            )
        )

    try:
        start("--head", f"--port={port}", "--include-dashboard=false", f"--temp-dir={temp}")
        address = f"127.0.0.1:{port}"
        deadline = time.monotonic() + 180
        while _active_nodes(address) < 1:
            assert time.monotonic() < deadline and procs[0].poll() is None, (
                Path(temp) / "start.log"
            ).read_text()
            time.sleep(2)
        start(f"--address={address}")
        while _active_nodes(address) < 2:
            assert time.monotonic() < deadline and procs[1].poll() is None, (
                Path(temp) / "start.log"
            ).read_text()
            time.sleep(2)
        yield address
    finally:
        for sig, wait in ((signal.SIGTERM, 30), (signal.SIGKILL, 10)):
            for p in reversed(procs):
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass
            for p in procs:
                try:
                    p.wait(timeout=wait)
                except subprocess.TimeoutExpired:
                    pass
        logs.close()
        shutil.rmtree(temp, ignore_errors=True)


def _bench(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(SAFETELEOP), "bench", *MATRIX, "--out", str(out), *extra],
        capture_output=True,
        text=True,
        env=_env(),
        cwd=out.parent,
        timeout=900,
    )


def _flights(out: Path) -> dict[str, dict]:
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    return {r["key"]: {f: r[f] for f in FLIGHT_FIELDS} for r in rows}


def test_bench_on_a_two_node_cluster_gives_the_rows_of_a_local_run(cluster, tmp_path):
    on_ray = _bench(tmp_path / "ray", "--ray", cluster)
    assert on_ray.returncode == 0, on_ray.stderr[-3000:]
    assert f"on Ray ({cluster})" in on_ray.stderr
    local = _bench(tmp_path / "local", "--workers", "0")
    assert local.returncode == 0, local.stderr[-3000:]
    ray_rows, local_rows = _flights(tmp_path / "ray"), _flights(tmp_path / "local")
    assert len(ray_rows) == 8 and ray_rows == local_rows


def test_an_address_where_no_cluster_answers_fails_fast_in_one_line(tmp_path):
    from safeteleop_gym.bench.matrix import EpisodeSpec
    from safeteleop_gym.bench.runner import RayRunner
    from safeteleop_gym.errors import BackendError

    spec = EpisodeSpec("straight", "none", "paper-wall", "none", 0, 10)
    for address in (f"127.0.0.1:{_free_port()}", "ray://127.0.0.1:1", "10.255.255.1:6379"):
        t0 = time.monotonic()
        with pytest.raises(BackendError, match=r"^ray: cannot connect to the cluster at") as e:
            list(RayRunner(address).run([spec], lambda s: {}))
        assert time.monotonic() - t0 < 30, address
        assert "\n" not in str(e.value)
    done = _bench(tmp_path / "nowhere", "--ray", f"127.0.0.1:{_free_port()}")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("safeteleop bench: error: ray: cannot connect")
    assert "Traceback" not in done.stderr
