"""Fixtures of the application tests: a real Dask cluster on localhost."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

START_TIMEOUT_S = 60.0


class LocalDaskCluster:
    """`dask scheduler` and `dask worker` processes on 127.0.0.1 (random free ports, a scheduler
    file to find them), each worker one process with one thread, as docs/experiment/reproduce.md tells a cluster's
    machines to start them. Stopped (process groups killed) on close."""

    def __init__(self, directory, workers: int = 2):
        self.directory = directory
        self.file = str(directory / "scheduler.json")
        self.processes = []
        self.workers = []
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        dask = [sys.executable, "-m", "dask"]
        self._start(dask + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                            "--scheduler-file", self.file], env, "scheduler")
        self.address = self._wait_for_address()
        for i in range(workers):
            self.workers.append(self._start(
                dask + ["worker", self.address, "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1",
                        "--no-dashboard", "--memory-limit", "0", "--name", "w%d" % i,
                        "--local-directory", str(directory / ("w%d" % i))], env, "worker%d" % i))
        self._wait_for_workers(workers)

    def _start(self, command, env, name):
        log = open(self.directory / ("%s.log" % name), "w")
        process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.processes.append(process)
        return process

    def _wait_for_address(self) -> str:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                with open(self.file) as handle:
                    return json.load(handle)["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.2)
        self.close()
        raise RuntimeError("the Dask scheduler did not start in %.0f s" % START_TIMEOUT_S)

    def _wait_for_workers(self, count: int) -> None:
        from distributed import Client

        with Client(self.address, timeout="20s", set_as_default=False) as client:
            try:
                client.wait_for_workers(count, timeout=START_TIMEOUT_S)
            except Exception:
                self.close()
                raise

    def kill_worker(self, index: int) -> None:
        """Kill one worker's process group at once (no clean shutdown: a machine that dies)."""
        os.killpg(self.workers[index].pid, signal.SIGKILL)
        self.workers[index].wait(timeout=10)

    def close(self) -> None:
        for process in reversed(self.processes):
            if process.poll() is None:
                try:
                    os.killpg(process.pid, signal.SIGTERM)
                except ProcessLookupError:
                    continue
        for process in self.processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait(timeout=10)


@pytest.fixture
def dask_cluster(tmp_path):
    directory = tmp_path / "cluster"
    directory.mkdir()
    cluster = LocalDaskCluster(directory, workers=2)
    try:
        yield cluster
    finally:
        cluster.close()
