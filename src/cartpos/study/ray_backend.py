"""Run a study's chunks as Ray tasks, on a local Ray instance or an existing cluster.

``cartpos study run FILE --backend ray [--ray-address ADDR]`` hands the chunks of
:func:`cartpos.study.runner.plan_chunks` to :class:`RayBackend`. Each chunk becomes one Ray
task (:func:`train_chunk`) that calls :func:`cartpos.study.runner.execute_chunk` on a worker
and returns the rows; the driver alone writes the store, one chunk per transaction, so the
store's guarantees (resume, no loss, no duplicates) are those of the local backend, and so are
its bytes: a row depends only on its run's config and seed.

Workers
-------
* A task holds ``cpus_per_task`` CPUs (default 1) and the engine runs with as many numba
  threads (``NUMBA_NUM_THREADS`` in the task's ``runtime_env``), so a node runs one chunk per
  CPU without oversubscription. Tasks are spread over the nodes (``SPREAD``), and at most
  ``max_in_flight`` are submitted at once.
* A worker process loads (or, on first use, compiles) the engine once, before its first
  chunk, with a log line (:func:`ensure_engine`); the driver first warms one worker on every
  node, which fills that node's numba cache, so the other workers load from the cache.
* ``cartpos`` (the same version) and every ``module:function`` reward the study names must
  import on every node; the tasks carry only plain data (:class:`~cartpos.study.runner.Chunk`
  and :class:`~cartpos.study.store.Row`), serialised by Ray for transport only.

Failures
--------
A task lost with its worker process or its node (``WorkerCrashedError``, ``NodeDiedError``,
a lost object, ...) is submitted again by the driver, up to ``max_attempts`` times in all:
a failure costs at most the chunks that were running on what died. An error raised by the
run itself (a bad config) is not retried: a :class:`~cartpos.errors.CartposError` reaches
the command line as its one line.

Network
-------
Without an address, a local instance is started that listens on 127.0.0.1 only and never
reports usage statistics. With one, the driver joins that cluster and talks to it alone.
"""

from __future__ import annotations

import contextlib
import ipaddress
import logging
import os
import re
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from types import ModuleType

from cartpos.errors import CartposError
from cartpos.study.runner import (
    Chunk,
    compiled_rewards,
    execute_chunk,
    load_engine,
    uses_programs,
)
from cartpos.study.spec import Study
from cartpos.study.store import Row

RAY_INSTALL_HINT = "pip install 'cartpos[ray]'"
"""How to get the optional dependency."""

LOOPBACK = "127.0.0.1"
"""The only address a local instance listens on."""

NODES_REFRESH_S = 5.0
"""Seconds between two looks at the cluster's nodes (for the progress bar and the window)."""


class RayMissingError(CartposError):
    """``--backend ray`` was asked for, but Ray is not installed."""


class RayBackendError(CartposError):
    """The Ray cluster cannot be joined, has no CPUs, or a chunk failed on every attempt."""


CONNECT_TIMEOUT_S = 5.0
"""Seconds to wait for a cluster's head to accept a connection before giving up."""


_HOST = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?|[0-9A-Fa-f:.]+", re.ASCII)
"""A host name, an IPv4 address or an IPv6 address (the brackets taken off)."""


def split_address(address: str) -> tuple[str, int] | None:
    """Host and port of ``host:port`` or ``ray://host:port`` (``None`` for ``auto``).

    Raises
    ------
    RayBackendError
        If ``address`` is none of these.
    """
    if address == "auto":
        return None
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not _HOST.fullmatch(host) or not (port.isascii() and port.isdigit()) \
            or not 0 < int(port) < 65536:
        raise RayBackendError(f"--ray-address must be host:port, ray://host:port or auto, got "
                              f"{address!r}")
    return host, int(port)


def on_loopback(address: str | None) -> bool:
    """Whether Ray stays on this machine's loopback: no address, or a loopback host."""
    if address is None:
        return True
    where = split_address(address)
    if where is None:
        return False
    if where[0] == "localhost":
        return True
    try:
        return ipaddress.ip_address(where[0]).is_loopback
    except ValueError:
        return False


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse, in one line, a cluster whose head does not accept a connection.

    Ray itself would retry for minutes; this opens (and closes) one TCP connection to the
    address given, and to nothing else. ``auto`` is left to Ray.

    Raises
    ------
    RayBackendError
        If nothing listens there within ``timeout`` seconds.
    """
    where = split_address(address)
    if where is None:
        return
    try:
        conn = socket.create_connection(where, timeout=timeout)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise RayBackendError(f"cannot reach the Ray cluster at {address!r}: {reason}; is its "
                              "head running (ray start --head)?") from None
    try:
        answer = grpc_answer(conn, timeout)
    finally:
        conn.close()
    if answer is not None:
        raise RayBackendError(f"something listens at {address!r}, but it is not a Ray head "
                              f"({answer}); give the address of the head's GCS "
                              "(ray start --head prints it)")


HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
"""The HTTP/2 client preface and an empty SETTINGS frame: what a gRPC client sends first."""


def grpc_answer(conn: socket.socket, timeout: float) -> str | None:
    """Why the peer of ``conn`` is not a gRPC server (``None`` if it is one).

    A Ray head's GCS (and a Ray client server) speaks gRPC, which answers the HTTP/2 client
    preface with a SETTINGS frame. Anything else (silence, an HTTP/1 reply, a closed
    connection) is refused within ``timeout`` seconds. The wait is cut into short reads, so
    Ctrl-C and SIGTERM stop it at once.
    """
    deadline = time.monotonic() + timeout
    got = b""
    try:
        conn.settimeout(0.2)
        conn.sendall(HTTP2_PREFACE)
        while len(got) < 9:
            if time.monotonic() > deadline:
                return f"no gRPC answer within {timeout:g} s"
            try:
                data = conn.recv(9 - len(got))
            except TimeoutError:
                continue
            if not data:
                return "it closed the connection without a gRPC answer"
            got += data
    except OSError as exc:
        return f"{exc.strerror or type(exc).__name__} while talking to it"
    if got[3] != 0x04:  # frame type SETTINGS
        text = got.decode("ascii", "replace").split("\r")[0].strip()
        return f"it answered {text[:40]!r}, not gRPC"
    return None


def import_ray(local: bool = True) -> ModuleType:
    """Import Ray, or say in one line how to install it.

    Parameters
    ----------
    local : bool
        Ray will run on this machine's loopback only (a local instance, or a cluster at
        127.0.0.1): before Ray's first import, make it keep 127.0.0.1 as this node's address
        rather than map it to a "reachable" one. Usage statistics are disabled in any case.
        Neither overrides a choice the environment already makes.

    Raises
    ------
    RayMissingError
        If Ray is not installed.
    """
    plain_logs_unless_tty(sys.stderr)
    if "ray" not in sys.modules:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        if local:
            # Ray maps an address of 127.0.0.1 to a "reachable" one unless its cluster mode
            # is off; with every node on loopback there is nothing else to reach.
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise RayMissingError(
            f"--backend ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from None
    return ray


def plain_logs_unless_tty(stream) -> None:
    """Ask Ray for log lines without colour codes when ``stream`` is not a terminal.

    Ray colours the ``(pid=...)`` prefix of the workers' lines it prints on the driver and its
    "repeated across cluster" summaries; piped into a file or CI log those are raw escape
    codes. ``RAY_COLOR_PREFIX=0`` drops the first, ``RAY_DEDUP_LOGS=0`` the second (each
    worker's line is printed instead). An environment that sets either keeps its choice.
    """
    isatty = getattr(stream, "isatty", None)
    if callable(isatty) and isatty():
        return
    os.environ.setdefault("RAY_COLOR_PREFIX", "0")
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")


def init_ray(address: str | None = None, *, num_cpus: int | None = None,
             log_to_driver: bool = True) -> ModuleType:
    """Start a local Ray instance (``address=None``) or join the cluster at ``address``.

    Parameters
    ----------
    address : str, optional
        The cluster's address (``host:port`` of its head's GCS, ``ray://...`` or ``auto``).
        ``None`` starts a local instance on 127.0.0.1, without a dashboard.
    num_cpus : int, optional
        CPUs of a local instance (default: this machine's).
    log_to_driver : bool
        Show the workers' log lines (engine loading) on this process's stderr.

    Returns
    -------
    module
        The ``ray`` module, initialised.

    Raises
    ------
    RayMissingError
        If Ray is not installed.
    RayBackendError
        If the cluster cannot be joined.
    """
    ray = import_ray(local=on_loopback(address))
    common = {"logging_level": logging.WARNING, "log_to_driver": log_to_driver}
    if address is None:
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False,
                 _node_ip_address=LOOPBACK, **common)
        return ray
    try:
        ray.init(address=address, **common)
    except (ConnectionError, ValueError, RuntimeError, TimeoutError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RayBackendError(f"cannot join the Ray cluster at {address!r}: {first}") from None
    return ray


# ---------------------------------------------------------------------------- worker side
_LOADED: set[bool] = set()
"""Which engine kernels this worker process has loaded: ``False`` base, ``True`` programs."""
"""Seconds this process took to load the engine (``None``: not loaded yet)."""


def ensure_engine(programs: bool = False) -> float | None:
    """Load the compiled engine in this worker process once, saying so on stderr.

    Parameters
    ----------
    programs : bool
        Also the kernels' specialisation for reward expressions.

    Returns
    -------
    float or None
        The seconds it took, on the call that loaded it; ``None`` on every later call.
    """
    if programs in _LOADED:
        return None
    pid = os.getpid()
    sys.stderr.write(f"cartpos worker {pid}: loading the training engine ...\n")
    sys.stderr.flush()
    seconds = load_engine(programs)
    _LOADED.add(programs)
    if programs:
        _LOADED.add(False)
    sys.stderr.write(f"cartpos worker {pid}: engine ready in {seconds:.1f} s\n")
    sys.stderr.flush()
    return seconds


def _where() -> tuple[str, int]:
    import ray

    return ray.get_runtime_context().get_node_id(), os.getpid()


_STDOUT_MOVED: set[int] = set()


def stdout_to_stderr() -> None:
    """Point this process's file descriptor 1 at descriptor 2, once per process.

    Ray forwards a worker's stdout to the driver's stdout, where ``--json`` writes its
    one document; anything a worker prints (a library's notice, a stray ``print``) goes
    to stderr instead, beside the workers' log lines.
    """
    if os.getpid() in _STDOUT_MOVED:
        return
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), 1)
    _STDOUT_MOVED.add(os.getpid())


def warm_worker(programs: bool = False) -> tuple[str, int, float | None]:
    """Ray task: load the engine in this worker; returns ``(node_id, pid, seconds or None)``."""
    stdout_to_stderr()
    return (*_where(), ensure_engine(programs))


def train_chunk(chunk: Chunk, workers: int) -> tuple[str, int, float | None, list[Row]]:
    """Ray task: train ``chunk`` on this worker.

    Returns
    -------
    tuple
        ``(node_id, pid, seconds the engine took to load here or None, rows)``.
    """
    stdout_to_stderr()
    warm = (ensure_engine(uses_programs(c["reward"] for c in chunk.configs))
            if chunk.engine == "compiled" else None)
    return (*_where(), warm, execute_chunk(chunk, workers=workers))


# ---------------------------------------------------------------------------- driver side
class RayBackend:
    """Executes chunks as Ray tasks; yields them as they finish, in any order.

    Parameters
    ----------
    address : str, optional
        Join the Ray cluster at this address; ``None`` starts a local instance (when
        :meth:`prepare` first needs Ray). If this process is already connected to Ray
        (``ray.is_initialized()``), that connection is used as it is and left open.
    num_cpus : int, optional
        CPUs of a local instance (default: this machine's).
    cpus_per_task : int
        CPUs each chunk holds, and the engine's threads in it.
    max_in_flight : int, optional
        Chunks submitted at once (default: twice the cluster's CPUs, at least 2): bounds the
        driver's memory whatever the number of chunks.
    max_attempts : int
        Times a chunk is run before its loss ends the study (a lost worker or node counts
        one attempt).
    log_to_driver : bool
        Show the workers' log lines on stderr.
    worker_env : dict, optional
        Extra environment variables of the worker processes (for example
        ``NUMBA_CACHE_DIR`` where the installed package is read-only).

    Attributes
    ----------
    warm_ups : list of (str, int, float)
        ``(node_id, pid, seconds)`` each time a worker process loaded the engine.
    chunk_workers : dict
        ``(node_id, pid) -> chunks`` that worker process trained.
    resubmitted : list of int
        Index of every chunk run again after a lost attempt, once per loss.
    """

    name = "ray"

    def __init__(self, address: str | None = None, *, num_cpus: int | None = None,
                 cpus_per_task: int = 1, max_in_flight: int | None = None,
                 max_attempts: int = 4, log_to_driver: bool = True,
                 worker_env: dict[str, str] | None = None):
        for label, value in (("cpus_per_task", cpus_per_task), ("max_attempts", max_attempts),
                             ("max_in_flight", max_in_flight), ("num_cpus", num_cpus)):
            if value is not None and (int(value) != value or value < 1):
                raise RayBackendError(f"{label} must be a positive integer, got {value!r}")
        self.address = address
        self.num_cpus = num_cpus
        self.cpus_per_task = int(cpus_per_task)
        self.max_in_flight = max_in_flight
        self.max_attempts = int(max_attempts)
        self.log_to_driver = log_to_driver
        self.worker_env = {str(k): str(v) for k, v in (worker_env or {}).items()}
        # refuse early, before any store is opened
        if address is not None:  # bounded (CONNECT_TIMEOUT_S) and interruptible
            check_reachable(address)
        self._ray = import_ray(local=on_loopback(address))
        self._owned = False
        self._say: Callable[[str], None] = lambda s: None
        self._nodes: list[dict] = []
        self._nodes_t = -float("inf")
        self.warm_ups: list[tuple[str, int, float]] = []
        self.chunk_workers: dict[tuple[str, int], int] = {}
        self.resubmitted: list[int] = []

    # ------------------------------------------------------------------ connection
    def connect(self) -> None:
        """Start or join Ray unless this process is connected already."""
        ray = self._ray
        if ray.is_initialized():
            return
        if self.address is None:
            self._say("cartpos study: starting a local Ray instance on 127.0.0.1...")
        else:
            self._say(f"cartpos study: joining the Ray cluster at {self.address}...")
        init_ray(self.address, num_cpus=self.num_cpus, log_to_driver=self.log_to_driver)
        self._owned = True

    def close(self) -> None:
        """Disconnect from Ray (and stop the local instance) if this backend connected."""
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False

    def __enter__(self) -> RayBackend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _options(self) -> dict:
        env = {**self.worker_env, "NUMBA_NUM_THREADS": str(self.cpus_per_task)}
        return {"num_cpus": self.cpus_per_task, "max_retries": 0,
                "runtime_env": {"env_vars": env}}

    def nodes(self, refresh: bool = False) -> list[dict]:
        """The cluster's alive nodes that have CPUs (``ray.nodes()`` entries), cached 5 s."""
        now = time.monotonic()
        if refresh or now - self._nodes_t > NODES_REFRESH_S:
            self._nodes = [n for n in self._ray.nodes()
                           if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0]
            self._nodes_t = now
        return self._nodes

    def _window(self) -> int:
        if self.max_in_flight is not None:
            return int(self.max_in_flight)
        cpus = sum(n["Resources"]["CPU"] for n in self.nodes())
        return max(2, 2 * int(cpus // self.cpus_per_task))

    # ------------------------------------------------------------------ Backend
    def prepare(self, study: Study, engine: str, say: Callable[[str], None]) -> float:
        """Connect, check the cluster has CPUs and load the engine in its workers.

        One worker on every node loads the engine first, which compiles it there if that
        node's numba cache is empty (announced, so a first compile does not look like a
        hang); the node's other workers then load it from that cache with their first chunk
        (about a second each).

        Returns
        -------
        float
            Seconds the warm-up took (0 if nothing trains in the compiled engine).
        """
        self._say = say
        self.connect()
        nodes = self.nodes(refresh=True)
        cpus = sum(n["Resources"]["CPU"] for n in nodes)
        if cpus < self.cpus_per_task:
            raise RayBackendError(f"the Ray cluster has {cpus:g} CPUs on alive nodes, a chunk "
                                  f"needs {self.cpus_per_task}")
        say(f"cartpos study: Ray cluster of {len(nodes)} node(s), {cpus:g} CPUs")
        rewards = [] if engine == "reference" else compiled_rewards(study)
        if not rewards:
            return 0.0
        say(f"cartpos study: loading the training engine on {len(nodes)} node(s) (a node's "
            "first use compiles it) ...")
        programs = uses_programs(rewards)
        t0 = time.perf_counter()
        self._warm([n["NodeID"] for n in nodes], programs)
        dt = time.perf_counter() - t0
        say(f"cartpos study: engine ready on {len(nodes)} node(s) in {dt:.1f} s")
        return dt

    def _warm(self, nodes: list[str], programs: bool) -> None:
        """Load the engine in one worker on each of ``nodes``, at once; wait for them."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        task = self._ray.remote(warm_worker)
        refs = [task.options(**self._options(), scheduling_strategy=
                             NodeAffinitySchedulingStrategy(node, soft=False)).remote(programs)
                for node in nodes]
        for ref in refs:
            try:
                node, pid, seconds = self._ray.get(ref)
            except self._ray.exceptions.RayError as exc:
                self._say(f"cartpos study: a worker failed to load the engine "
                          f"({type(exc).__name__}); others load it with their first chunk")
                continue
            if seconds is not None:
                self.warm_ups.append((node, pid, seconds))

    def run(self, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, list[Row]]]:
        """Submit ``chunks`` as tasks (a bounded window of them) and yield each as it ends.

        Raises
        ------
        RayBackendError
            If a chunk is lost ``max_attempts`` times.
        CartposError
            Raised by a run itself (not retried).
        """
        ray = self._ray
        # SPREAD: chunks go to every node with a free CPU, not first to the driver's own
        task = ray.remote(train_chunk).options(**self._options(), scheduling_strategy="SPREAD")
        todo = iter(chunks)
        pending: dict = {}
        exhausted = False

        def submit(chunk: Chunk, attempt: int) -> None:
            pending[task.remote(chunk, self.cpus_per_task)] = (chunk, attempt)

        try:
            while True:
                while not exhausted and len(pending) < self._window():
                    chunk = next(todo, None)
                    if chunk is None:
                        exhausted = True
                    else:
                        submit(chunk, 1)
                if not pending:
                    return
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                chunk, attempt = pending.pop(ref)
                try:
                    node, pid, warm, rows = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    if isinstance(exc.cause, CartposError):
                        raise exc.cause from None
                    raise
                except ray.exceptions.RayError as exc:
                    what = type(exc).__name__
                    if attempt >= self.max_attempts:
                        raise RayBackendError(
                            f"chunk {chunk.index} ({len(chunk)} runs) was lost {attempt} times, "
                            f"last with {what}; the chunks done so far are stored") from None
                    self._say(f"cartpos study: chunk {chunk.index} ({len(chunk)} runs) was lost "
                              f"({what}); running it again (attempt {attempt + 1} of "
                              f"{self.max_attempts})")
                    self.resubmitted.append(chunk.index)
                    submit(chunk, attempt + 1)
                    continue
                if warm is not None:
                    self.warm_ups.append((node, pid, warm))
                self.chunk_workers[(node, pid)] = self.chunk_workers.get((node, pid), 0) + 1
                yield chunk, rows
        finally:
            for ref in pending:  # best effort: a task may have ended meanwhile
                with contextlib.suppress(Exception):
                    ray.cancel(ref)

    def nodes_used(self) -> int:
        """Number of distinct nodes that have trained a chunk of this backend."""
        return len({node for node, _ in self.chunk_workers})

    def progress_note(self) -> str:
        """``"nodes N/M"``: nodes that trained chunks of this study / alive nodes with CPUs."""
        if not self._ray.is_initialized():
            return ""
        return f"nodes {self.nodes_used()}/{len(self.nodes())}"
