"""Executors that map one function over the tasks of a grid: in process, or as Ray tasks.

:class:`SerialExecutor` runs the tasks one after the other in this process;
:class:`RayExecutor` submits them to Ray (https://www.ray.io), on a local
instance that it starts or on an existing cluster that it joins.  Both give
the results in the order of the tasks, call ``progress(fraction, label)`` as
tasks finish, and retry a task that crashes ``retries`` times (default once)
before returning a :class:`TaskFailure` in its place, so no task is ever
dropped.  A crash is an exception out of the function or, under Ray, the
death of the worker process running it.

Ray is optional: ``pip install mmnav[cluster]``.  Without it,
:class:`RayExecutor` raises ImportError naming that extra.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: The names ``mmnav bench --executor`` accepts.
EXECUTORS = ("serial", "ray")
#: The install line named when Ray is missing.
RAY_EXTRA = "pip install mmnav[cluster]"
#: [s] default bound on the wait for a Ray cluster at ``address`` to answer.
CONNECT_TIMEOUT = 20.0

#: Ray's setting of its workers' niceness relative to the raylet (Ray's default 15); a local instance
#: started here runs its workers at this process's own priority (0), like the serial executor.
WORKER_NICENESS = "RAY_worker_niceness"

Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class TaskFailure:
    """A task that crashed on every attempt: its label, the number of attempts
    and the last crash (``"ValueError: ..."`` or ``"worker died (...)"``)."""

    label: str
    attempts: int
    reason: str


def _label(task: Any, index: int) -> str:
    label = getattr(task, "label", None)
    return str(label) if label is not None else f"task {index}"


def _report(progress: Progress | None, done: int, total: int, label: str) -> None:
    if progress is not None:
        progress(done / total if total else 1.0, label)


class SerialExecutor:
    """Runs each task in this process, in order (the default executor)."""

    name = "serial"

    def __init__(self, retries: int = 1) -> None:
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.retries = retries

    def map(self, fn: Callable[[T], R], tasks: Sequence[T],
            progress: Progress | None = None) -> list[R | TaskFailure]:
        """``[fn(t) for t in tasks]``; a task whose every attempt raises gives a :class:`TaskFailure`."""
        out: list[R | TaskFailure] = []
        for i, task in enumerate(tasks):
            out.append(self._attempt(fn, task, _label(task, i)))
            _report(progress, i + 1, len(tasks), _label(task, i))
        return out

    def _attempt(self, fn: Callable[[T], R], task: T, label: str) -> R | TaskFailure:
        reason = ""
        for _ in range(self.retries + 1):
            try:
                return fn(task)
            except Exception as exc:  # a crash of this task is reported, the others go on
                reason = f"{type(exc).__name__}: {exc}"
        return TaskFailure(label, self.retries + 1, reason)

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self) -> "SerialExecutor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def require_ray() -> Any:
    """The ``ray`` module; ImportError naming ``pip install mmnav[cluster]`` when it is not installed."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError(f"the Ray executor needs the optional package ray: {RAY_EXTRA}") from exc
    return ray


def parse_address(address: str) -> tuple[str, int]:
    """(host, port) of ``"HOST:PORT"`` (``ray://HOST:PORT`` also accepted); ValueError naming it otherwise."""
    text = str(address).strip()
    bare = text[len("ray://"):] if text.startswith("ray://") else text
    host, sep, port = bare.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"Ray address must be HOST:PORT with a port in 1-65535, got {address!r}")
    return host.strip("[]"), int(port)


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ConnectionError naming ``address`` unless a Ray cluster answers there within ``timeout`` [s]:
    first a TCP connection, then ``ray.init(address)`` in a child process (Ray's own connection retries
    take minutes when the port is open but is not a Ray head)."""
    host, port = parse_address(address)
    t0 = time.perf_counter()
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ConnectionError(f"no Ray cluster answers at {address} (waited up to {timeout:g} s: "
                              f"{exc.strerror or exc})") from exc
    probe = ("import sys, ray; ray.init(address=sys.argv[1], log_to_driver=False, configure_logging=False); "
             "ray.shutdown()")
    left = max(timeout - (time.perf_counter() - t0), 0.1)
    try:
        done = subprocess.run([sys.executable, "-c", probe, f"{host}:{port}"], capture_output=True, text=True,
                              timeout=left, check=False)
    except subprocess.TimeoutExpired as exc:
        raise ConnectionError(f"no Ray cluster answers at {address}: something listens there but did not "
                              f"answer as a Ray head within {timeout:g} s") from exc
    if done.returncode != 0:
        lines = [ln for ln in done.stderr.strip().splitlines() if ln.strip()]
        raise ConnectionError(f"no Ray cluster answers at {address}: {lines[-1] if lines else 'ray.init failed'}")


def _usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the platform has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _call(fn: Callable[[T], R], task: T) -> R:
    """The body of every Ray task: ``fn(task)`` on the worker."""
    return fn(task)


def _check_ray_options(address: str | None, num_cpus: int | None, retries: int, connect_timeout: float) -> None:
    """ValueError naming the first bad option of :class:`RayExecutor`."""
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    if num_cpus is not None and num_cpus < 1:
        raise ValueError(f"num_cpus must be >= 1, got {num_cpus}")
    if not (connect_timeout > 0 and math.isfinite(connect_timeout)):
        raise ValueError(f"connect_timeout must be > 0 [s], got {connect_timeout}")
    if address is not None:
        parse_address(address)
        if num_cpus is not None:
            raise ValueError("num_cpus applies to a local Ray instance; a cluster at address has its own CPUs")


class RayExecutor:
    """Runs each task as a Ray task.

    ``address``: ``None`` starts a local Ray instance with ``num_cpus`` CPUs
    (default: all of this machine's) unless this process is already connected
    to one, which is then used and left running; ``"HOST:PORT"`` joins the
    cluster whose head listens there (``ray start --head --port PORT``), after
    checking within ``connect_timeout`` [s] that it answers (ConnectionError
    otherwise; :func:`check_reachable`).  Every node of a cluster needs mmnav
    installed.  ``retries``: attempts after the first for a task that raises or whose worker dies
    (Ray's ``max_retries`` and ``retry_exceptions``).  ``runtime_env``: passed to
    ``ray.init`` (e.g. ``{"working_dir": ...}`` for a cluster).  :meth:`close` (or the
    ``with`` block's end) shuts down a local instance that this executor
    started and disconnects from a cluster.
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None, retries: int = 1,
                 connect_timeout: float = CONNECT_TIMEOUT, runtime_env: dict[str, Any] | None = None) -> None:
        _check_ray_options(address, num_cpus, retries, connect_timeout)
        self.ray = require_ray()
        self.retries = retries
        self._owned = False
        if address is not None:
            check_reachable(address, connect_timeout)
        if not self.ray.is_initialized():
            self._init(address, num_cpus, runtime_env)
            self._owned = True
        self._remote = self.ray.remote(_call).options(max_retries=retries, retry_exceptions=True)

    def _init(self, address: str | None, num_cpus: int | None, runtime_env: dict[str, Any] | None) -> None:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if runtime_env is not None:
            kwargs["runtime_env"] = runtime_env
        if address is None:
            previous = os.environ.get(WORKER_NICENESS)
            os.environ[WORKER_NICENESS] = "0"  # the raylet reads it once, at its start
            try:
                self.ray.init(address="local", num_cpus=num_cpus or _usable_cpus(), **kwargs)
            finally:
                if previous is None:
                    del os.environ[WORKER_NICENESS]
                else:
                    os.environ[WORKER_NICENESS] = previous
        else:
            host, port = parse_address(address)
            self.ray.init(address=f"{host}:{port}", **{k: v for k, v in kwargs.items() if k != "include_dashboard"})

    @property
    def num_cpus(self) -> int:
        """CPUs of the instance or cluster (Ray's ``cluster_resources``)."""
        return int(self.ray.cluster_resources().get("CPU", 0))

    def map(self, fn: Callable[[T], R], tasks: Sequence[T],
            progress: Progress | None = None) -> list[R | TaskFailure]:
        """``[fn(t) for t in tasks]`` as Ray tasks, in the tasks' order.  Ctrl-C (KeyboardInterrupt)
        force-cancels every unfinished task, killing its worker, and propagates."""
        refs = [self._remote.remote(fn, t) for t in tasks]
        index = {ref: i for i, ref in enumerate(refs)}
        out: list[Any] = [None] * len(refs)
        pending = list(refs)
        try:
            while pending:
                ready, pending = self.ray.wait(pending, num_returns=1, timeout=0.2)
                for ref in ready:
                    i = index[ref]
                    out[i] = self._result(ref, _label(tasks[i], i))
                    _report(progress, len(refs) - len(pending), len(refs), _label(tasks[i], i))
        except BaseException:
            self.cancel(pending)
            raise
        return out

    def _result(self, ref: Any, label: str) -> Any:
        exceptions = self.ray.exceptions
        try:
            return self.ray.get(ref)
        except exceptions.RayTaskError as err:  # the function raised on every attempt
            cause = getattr(err, "cause", None) or err
            return TaskFailure(label, self.retries + 1, f"{type(cause).__name__}: {cause}")
        except exceptions.RayError as err:  # the worker or its node died, or ran out of memory
            return TaskFailure(label, self.retries + 1, f"worker died ({type(err).__name__})")

    def cancel(self, refs: Sequence[Any]) -> None:
        """Force-cancel ``refs`` (their workers are killed at once)."""
        for ref in refs:
            try:
                self.ray.cancel(ref, force=True)
            except Exception:  # an already finished or lost task has nothing left to cancel
                pass

    def close(self) -> None:
        """Shut down the local instance this executor started (a joined cluster keeps running)."""
        if self._owned and self.ray.is_initialized():
            self.ray.shutdown()
        self._owned = False

    def __enter__(self) -> "RayExecutor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def make_executor(name: str = "serial", address: str | None = None,
                  num_cpus: int | None = None) -> SerialExecutor | RayExecutor:
    """The executor called ``name`` (:data:`EXECUTORS`); ValueError naming a bad name or an
    ``address``/``num_cpus`` given to the serial executor."""
    if name not in EXECUTORS:
        raise ValueError(f"executor must be one of {list(EXECUTORS)}, got {name!r}")
    if name == "serial":
        if address is not None or num_cpus is not None:
            raise ValueError("--address and --num-cpus need --executor ray")
        return SerialExecutor()
    return RayExecutor(address=address, num_cpus=num_cpus)
