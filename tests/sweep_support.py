"""Helpers of the sweep tests: small jobs, a stand-in episode for the sweep machinery, a real Ray cluster on 127.0.0.1.

The cluster is ``ray start --head`` and ``ray start --address`` nodes, each started with
``--block`` in its own process group, so that a test stops exactly the processes it
started (``stop`` signals its group), never another Ray on the machine. Nodes are told
apart by ``GRINDCELL_TEST_NODE`` in their environment, which their workers inherit.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NODE_ENV = "GRINDCELL_TEST_NODE"


def sleep_job(folder: Path, seed: int, seconds: float) -> dict:
    """A job that marks which node runs it (``started-<label>``), waits ``seconds`` and returns a figure of its seed."""
    (Path(folder) / f"started-{os.environ.get(NODE_ENV, 'driver')}").touch()
    time.sleep(seconds)
    return {"seed": seed, "square": seed * seed, "node_label": os.environ.get(NODE_ENV, "driver")}


def noting_job(folder: Path, seed: int, seconds: float) -> dict:
    """A job that notes half of its work done (policy.sweep.job.ProgressNote), then waits ``seconds``."""
    from policy.sweep.job import ProgressNote

    ProgressNote(folder, 4, "steps")(2, force=True)
    time.sleep(seconds)
    return {"seed": seed}


def failing_job(folder: Path, seed: int) -> dict:
    """A job that raises a grindcell error on seed 1."""
    from models.errors import ConfigError

    if seed == 1:
        raise ConfigError("seed 1 refuses")
    return {"seed": seed}


def stub_episode(folder: Path, config: str, config_sha256: str, decision: str, decision_sha256: str, seed: int) -> dict:
    """Test double of ``cell.episode_sweep.episode_job`` for the sweep machinery only: writes a summary.json.

    Its figures are made up from the seed (never reported as an episode's result).
    """
    figures = {
        "area_in_band": 0.90 + 0.01 * (seed % 5),
        "area_below_target": 0.01 * (seed % 2),
        "area_above_band": 0.09 - 0.01 * (seed % 5) - 0.01 * (seed % 2),
        "worst_below_target_mm": 0.002 * (seed % 2),
        "gauge_points_in_band": 1.0 - 0.03125 * (seed % 3),
        "zones_overground": seed % 2,
        "zones": 2,
        "passes": 10 + seed,
        "wall_time_s": None if seed == 2 else 60.0 + seed,
    }
    (Path(folder) / "summary.json").write_text(json.dumps({"format": "grindcell-summary", **figures}))
    return {"line": f"stub seed {seed}"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """A head and further nodes of a real Ray cluster on this machine, one CPU each, with a token of its own."""

    def __init__(self) -> None:
        self.port = free_port()
        self.temp = tempfile.mkdtemp(prefix="gcray", dir="/tmp")  # short: Ray's socket paths must fit 107 chars
        self.token = Path(self.temp) / "auth_token"
        self.token.write_text(secrets.token_hex(32))  # as Ray makes one; never the user's ~/.ray/auth_token
        self.nodes: dict[str, subprocess.Popen] = {}

    def env(self, label: str) -> dict:
        """Environment of a node or driver: the cluster's token, this tree on the path, the node's label."""
        path = os.pathsep.join([str(ROOT), str(ROOT / "tests")])
        auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(self.token)}
        return {**os.environ, **auth, "PYTHONPATH": path, NODE_ENV: label, "RAY_USAGE_STATS_ENABLED": "0"}

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def _start(self, label: str, args: list[str]) -> None:
        common = ["--num-cpus=1", "--object-store-memory=80000000", "--disable-usage-stats", "--block"]
        cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", *args, "--node-ip-address=127.0.0.1", *common]
        with open(Path(self.temp) / f"{label}.log", "w") as log:  # the node keeps its own copy of the descriptor
            self.nodes[label] = subprocess.Popen(
                cmd, env=self.env(label), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )

    def start_head(self) -> None:
        self._start("head", ["--head", f"--port={self.port}", "--include-dashboard=false", f"--temp-dir={self.temp}"])

    def start_node(self, label: str) -> None:
        self._start(label, [f"--address={self.address}"])

    def wait_nodes(self, n: int, timeout_s: float = 120.0) -> None:
        """Wait until ``n`` nodes are alive (asked from a separate driver, so this process never joins Ray)."""
        probe = (
            "import ray,sys; ray.init(address=sys.argv[1], log_to_driver=False); "
            "print(sum(x['Alive'] for x in ray.nodes()))"
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for label, proc in self.nodes.items():
                if proc.poll() is not None:
                    raise RuntimeError(f"ray node {label} exited: {self.log(label)[-2000:]}")
            r = subprocess.run(
                [sys.executable, "-c", probe, self.address],
                env=self.env("probe"),
                capture_output=True,
                text=True,
                timeout=60,
            )
            if r.returncode == 0 and r.stdout.strip().splitlines()[-1:] == [str(n)]:
                return
            time.sleep(1.0)
        raise TimeoutError(f"{n} ray nodes not alive after {timeout_s} s")

    def log(self, label: str) -> str:
        return (Path(self.temp) / f"{label}.log").read_text(errors="replace")

    def kill(self, label: str) -> None:
        """SIGKILL the node's whole process group (its raylet and workers die with it)."""
        proc = self.nodes[label]
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)

    def stop(self) -> None:
        """Stop every node this cluster started: SIGTERM to its group, SIGKILL after 15 s."""
        for proc in self.nodes.values():
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + 15.0
        for label, proc in self.nodes.items():
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.kill(label)
            try:  # children left behind in the group after ray start itself exited
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        shutil.rmtree(self.temp, ignore_errors=True)


def drive(root: str, address: str, seeds: int, seconds: float) -> None:
    """A sweep of ``sleep_job`` on the cluster at ``address``; prints the result as JSON (run in a subprocess)."""
    from policy.sweep import Job, SweepOptions, run_sweep

    jobs = [Job(f"s{i}", sleep_job, {"seed": i, "seconds": seconds}) for i in range(seeds)]
    done = run_sweep(jobs, root, SweepOptions(address=address), progress=False, desc="test sweep")
    records = {k: {"metrics": r["metrics"], "attempt": r["attempt"]} for k, r in done.records.items()}
    print("RESULT " + json.dumps({"records": records, "ran": done.ran, "reused": done.reused}), flush=True)


if __name__ == "__main__":
    drive(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
