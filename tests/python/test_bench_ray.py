"""``mmnav bench --executor ray``: the serial executor's rows run by run, crashes retried once and then
reported, an address that does not answer, Ctrl-C.  One local Ray instance with 2 CPUs for the module."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import pytest

ray = pytest.importorskip("ray", reason="the Ray executor needs the optional ray package: pip install mmnav[cluster]")

from mmnav import cli  # noqa: E402
from mmnav.sim import bench, harness, lidar  # noqa: E402
from mmnav.sim.cli_commands import QUICK_LIDAR  # noqa: E402
from mmnav.sim.executors import RayExecutor, SerialExecutor, TaskFailure  # noqa: E402

# the crash-injecting runner below is shipped to the workers by value (this module is not on their path)
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

#: a short closed loop (2 s of simulated time) with the reduced LiDAR: the same chain, fewer steps
CONFIG = harness.SimConfig(lidar=lidar.LidarConfig(num_azimuth=360, num_ground_beams=64, num_upper_beams=24),
                           time_limit=2.0)
GRID: dict[str, Any] = dict(seeds=[0, 1], scenes=["corridor"], drone=False, config=CONFIG)
#: row fields measured in wall-clock or CPU time (they vary run to run on any executor)
TIMING = ("prepare_s", "real_time_factor", "real_time_factor_cpu")


def _comparable(row: dict[str, Any]) -> dict[str, Any]:
    return {k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()
            if k not in TIMING and not (k.startswith("t_") and k.endswith("_s"))}


@pytest.fixture(scope="module")
def executor() -> Iterator[RayExecutor]:
    with RayExecutor(num_cpus=2) as ex:
        yield ex


@pytest.fixture(scope="module")
def serial_rows() -> list[dict[str, Any]]:
    return bench.run_experiments(executor=SerialExecutor(), **GRID)


@dataclass(frozen=True)
class CrashingRunner:
    """Runs :func:`bench.run_scene_task`, except that the task labelled ``label`` crashes on its first
    ``crashes`` attempts, by ``os._exit`` (``how="exit"``, the worker dies) or by raising; each attempt
    at that task appends a line to ``<log_dir>/attempts``."""

    label: str
    log_dir: str
    crashes: int
    how: str

    def __call__(self, task: bench.SceneTask) -> list[dict[str, Any]]:
        if task.label == self.label:
            log = Path(self.log_dir) / "attempts"
            with open(log, "a", encoding="utf-8") as fh:
                fh.write(f"{os.getpid()}\n")
            if len(log.read_text(encoding="utf-8").splitlines()) <= self.crashes:
                if self.how == "exit":
                    os._exit(3)
                raise RuntimeError("injected crash")
        return bench.run_scene_task(task)


def _attempts(log_dir: Path) -> int:
    return len((log_dir / "attempts").read_text(encoding="utf-8").splitlines())


def test_ray_rows_equal_the_serial_rows_run_by_run(executor: RayExecutor, serial_rows: list[dict[str, Any]],
                                                   tmp_path: Path) -> None:
    seen: list[tuple[float, str]] = []
    rows = bench.run_experiments(executor=executor, progress=lambda f, label: seen.append((f, label)), **GRID)
    assert executor.num_cpus == 2
    assert len(rows) == len(serial_rows) == 8
    assert [_comparable(r) for r in rows] == [_comparable(r) for r in serial_rows]
    assert {r["status"] for r in rows} <= {"success", "timeout", "contact"}  # real closed loops, no errors
    assert [f for f, _ in seen] == [0.5, 1.0] and {label for _, label in seen} == {"corridor/s0", "corridor/s1"}
    # the written tables are the same text
    _, md_serial = bench.write_results(serial_rows, str(tmp_path / "serial"), seeds=GRID["seeds"])
    _, md_ray = bench.write_results(rows, str(tmp_path / "ray"), seeds=GRID["seeds"])
    assert Path(md_serial).read_text() == Path(md_ray).read_text()


def test_a_worker_that_dies_once_is_retried(executor: RayExecutor, serial_rows: list[dict[str, Any]],
                                            tmp_path: Path) -> None:
    runner = CrashingRunner("corridor/s1", str(tmp_path), crashes=1, how="exit")
    rows = bench.run_experiments(executor=executor, runner=runner, **GRID)
    assert _attempts(tmp_path) == 2
    assert [_comparable(r) for r in rows] == [_comparable(r) for r in serial_rows]


def test_a_worker_that_always_dies_is_reported_not_dropped(executor: RayExecutor,
                                                          serial_rows: list[dict[str, Any]], tmp_path: Path) -> None:
    runner = CrashingRunner("corridor/s1", str(tmp_path), crashes=2, how="exit")
    rows = bench.run_experiments(executor=executor, runner=runner, **GRID)
    assert _attempts(tmp_path) == 2  # the first attempt and one retry
    assert len(rows) == 8
    assert [_comparable(r) for r in rows[:4]] == [_comparable(r) for r in serial_rows[:4]]
    crashed = rows[4:]
    assert {(r["seed"], r["success"]) for r in crashed} == {(1, False)}
    assert {r["status"] for r in crashed} == {"crashed:worker died (WorkerCrashedError) (2 attempts)"}
    summary = bench.summarise(rows)
    assert {s["runs"] for s in summary} == {2}
    assert all("crashed:worker died" in s["failures"] for s in summary)


def test_an_exception_is_retried_then_reported_the_same_on_both_executors(executor: RayExecutor,
                                                                          tmp_path: Path) -> None:
    grid = {**GRID, "seeds": [1]}
    tables = []
    for name, ex in (("serial", SerialExecutor()), ("ray", executor)):
        log = tmp_path / name
        log.mkdir()
        rows = bench.run_experiments(executor=ex, runner=CrashingRunner("corridor/s1", str(log), 5, "raise"),
                                     **grid)
        assert _attempts(log) == 2
        assert {r["status"] for r in rows} == {"crashed:RuntimeError: injected crash (2 attempts)"}
        _, md = bench.write_results(rows, str(log), seeds=grid["seeds"])
        tables.append(Path(md).read_text())
    assert tables[0] == tables[1]
    assert "| corridor | heading_astar | multi | 1 | 0 |" in tables[0]


def test_executor_map_keeps_order_and_marks_failures(executor: RayExecutor) -> None:
    out = executor.map(_inverse, [1.0, 0.0, 4.0])
    assert out[0] == 1.0 and out[2] == 0.25
    assert isinstance(out[1], TaskFailure) and out[1].attempts == 2
    assert out[1].reason.startswith("ZeroDivisionError")
    assert SerialExecutor().map(_inverse, [1.0, 0.0, 4.0]) == out


def _inverse(x: float) -> float:
    return 1.0 / x


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_address_that_does_not_answer_exits_2_with_one_line(capsys: pytest.CaptureFixture[str],
                                                               tmp_path: Path) -> None:
    port = _closed_port()
    t0 = time.perf_counter()
    status = cli.main(["bench", "--executor", "ray", "--address", f"127.0.0.1:{port}", "--seeds", "1",
                       "--no-drone", "--no-progress", "--out", str(tmp_path)])
    assert status == 2 and time.perf_counter() - t0 < 10.0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mmnav bench: error: no Ray cluster answers at 127.0.0.1:"), err
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}"):
        RayExecutor(address=f"127.0.0.1:{port}", connect_timeout=0.5)
    assert not any(tmp_path.iterdir())


def test_a_port_that_is_not_a_ray_head_fails_after_the_bounded_wait(tmp_path: Path) -> None:
    with socket.socket() as listener:  # accepts TCP connections, never answers as Ray
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        address = f"127.0.0.1:{listener.getsockname()[1]}"
        t0 = time.perf_counter()
        with pytest.raises(ConnectionError, match=f"{address}: something listens there but did not answer"):
            RayExecutor(address=address, connect_timeout=2.0)
        assert time.perf_counter() - t0 < 6.0


def _forget_head(port: int) -> None:
    """Remove the record `ray start` leaves of this test's (stopped) head, so that a later plain
    ``ray.init()`` on the machine does not try to join it."""
    import tempfile

    record = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
    try:
        if record.read_text().strip().endswith(f":{port}"):
            record.unlink()
    except OSError:
        pass


@pytest.mark.slow
def test_joins_an_existing_cluster(tmp_path: Path) -> None:
    port = _closed_port()
    ray_cli = Path(sys.executable).with_name("ray")  # the console script installed with the package
    if not ray_cli.exists():
        pytest.skip(f"no ray command next to {sys.executable}")
    head = subprocess.Popen([str(ray_cli), "start", "--head", "--port", str(port),
                             "--num-cpus", "2", "--include-dashboard=false", "--disable-usage-stats", "--block"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        argv = ["bench", "--executor", "ray", "--address", f"127.0.0.1:{port}", "--seeds", "1", "--scenes",
                "corridor", "--no-drone", "--quick", "--no-progress", "--out", str(tmp_path)]
        deadline = time.monotonic() + 60.0
        while True:  # the head takes a few seconds to start
            done = subprocess.run([sys.executable, "-m", "mmnav", *argv], capture_output=True, text=True,
                                  timeout=300)
            if done.returncode != 2 or time.monotonic() > deadline:
                break
            time.sleep(2.0)
    finally:
        head.terminate()  # `ray start --block` stops the head's processes on SIGTERM
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()
        _forget_head(port)
    assert done.returncode == 0, done.stderr
    joined, _ = bench.read_rows([str(tmp_path / "sim_experiments.csv")])
    serial = bench.run_experiments([0], scenes=["corridor"], drone=False,
                                   config=harness.SimConfig(lidar=lidar.LidarConfig(**QUICK_LIDAR)))
    assert [_comparable(r) for r in joined] == [_comparable({**r, "seed_set": bench.UNSPLIT}) for r in serial]


@pytest.mark.parametrize(("argv", "message"), [
    (["--executor", "ray", "--address", "localhost"], "HOST:PORT"),
    (["--executor", "ray", "--address", "host:99999"], "'host:99999'"),
    (["--executor", "ray", "--num-cpus", "0"], "--num-cpus must be >= 1"),
    (["--address", "127.0.0.1:6379"], "need --executor ray"),
])
def test_bad_executor_options_exit_2_with_one_line(argv: list[str], message: str,
                                                   capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert cli.main(["bench", "--seeds", "1", "--no-drone", "--no-progress", "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            kids.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(entry))
    return kids


def _descendants(pid: int) -> dict[int, str]:
    """pid -> command name of every live descendant of ``pid``."""
    kids, out, stack = _children(), {}, [pid]
    while stack:
        for child in kids.get(stack.pop(), []):
            try:
                out[child] = Path(f"/proc/{child}/comm").read_text().strip()
            except OSError:
                continue
            stack.append(child)
    return out


def _alive(pids: Any) -> list[int]:
    alive = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(pid)
    return alive


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process tree from /proc")
def test_ctrl_c_stops_a_ray_bench_within_1_s_and_leaves_no_workers(tmp_path: Path) -> None:
    # SIGINT raises KeyboardInterrupt in the child even where this test runs with SIGINT ignored (a background job)
    main = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); from mmnav import cli; "
            "sys.exit(cli.main(sys.argv[1:]))")
    cmd = [sys.executable, "-c", main, "bench", "--executor", "ray", "--num-cpus", "2", "--seeds", "4",
           "--scenes", "corridor", "--no-drone", "--quick", "--no-progress", "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:
            tree = _descendants(proc.pid)
            if sum(1 for name in tree.values() if name.startswith("ray::_call")) >= 1:
                break
            time.sleep(0.1)
        else:
            pytest.fail(f"no Ray task started within 120 s: {proc.communicate()}")
        time.sleep(0.5)
        tree = _descendants(proc.pid)
        workers = [pid for pid, name in tree.items() if name.startswith("ray::")]
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole foreground group
        t0 = time.monotonic()
        while _alive(workers) and time.monotonic() - t0 < 10.0:
            time.sleep(0.02)
        workers_gone = time.monotonic() - t0
        out, err = proc.communicate(timeout=30.0)
        exited = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    time.sleep(0.5)
    assert proc.returncode == 130, (out, err)
    assert err.strip().splitlines()[-1] == "mmnav bench: interrupted", err
    assert workers_gone < 1.0, f"Ray workers still running {workers_gone:.2f} s after SIGINT"
    assert exited < 5.0, f"the bench took {exited:.2f} s to exit after SIGINT"
    assert _alive(tree) == [], {pid: tree[pid] for pid in _alive(tree)}
    assert not (tmp_path / "sim_experiments.md").exists()
