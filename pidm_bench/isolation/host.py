"""The harness side of a method: a host that loads, fits and calls one method for one
system, in a worker process (``process``), in that worker under bubblewrap (``sandbox``),
or in the harness's own process (``in-process``: only for code the caller trusts, such as
a ``Method`` class defined in a notebook).

A worker is handed the observations and nothing else: its environment names a private
copy of the manifest instead of the datasets folder, and every held-out path is behind the
tripwire (and, in the sandbox, not there at all). A call that does not answer within its
timeout kills the worker; a worker that dies (exit, signal, out of memory) fails the call
with the cause; the next call starts a fresh worker, which restores the fitted model from
the cache.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import functools
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench.core import guard
from pidm_bench.core.errors import BenchError, ConfigError, UnknownNameError
from pidm_bench.core.interface import Method, ObservationBatch, Reconstruction
from pidm_bench.core.kinds import IN_PROCESS, PROCESS, SANDBOX
from pidm_bench.data.manifest import manifest_path
from pidm_bench.data.paths import CACHE_ENV, DATASETS_ENV, cache_dir, datasets_dir
from pidm_bench.data.splits import SPLITS, TEST_SPLITS
from pidm_bench.isolation import sandbox
from pidm_bench.isolation.lifetime import kill_descendants, kill_tree, make_undumpable, worker_preexec
from pidm_bench.isolation.limits import PidsGroup, WorkerLimits, processes_limit, user_tasks
from pidm_bench.isolation.session import (
    LoadRequest,
    MethodDescription,
    MethodSession,
    batch_message,
    distribution_of,
    reconstruction_from_message,
)
from pidm_bench.isolation.wire import Channel, ChannelClosed, ChannelTimeout, ProtocolError
from pidm_bench.isolation.worker import error_text
from pidm_bench.store.model_cache import ensure_recorded, owner_directory
from pidm_bench.systems import ALL_SYSTEM_NAMES

# glibc hands a freed block of more than 128 KiB straight back to the kernel, and setting
# any malloc tunable switches off its adaptive thresholds: so both are set. A torch method
# frees and reallocates its activations (MBs each) at every layer of every sampler step,
# and each reallocation faulted its pages in anew: pidm-dp's 16 Lorenz-63 trajectories
# took 2.2-2.7 s of system time, 0.5 s with blocks up to 32 MiB (glibc's own ceiling for
# its adaptive threshold) kept in the heap and 256 MiB of free heap kept before trimming.
# The allocator changes no result. A GLIBC_TUNABLES of the caller's own is left alone.
WORKER_MALLOC_TUNABLES = "glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=268435456"
# a method whose worker keeps dying is given up on rather than restarted for ever
MAX_RESTARTS = 20


class MethodFailure(Exception):
    """A call of the method that failed; the message is the cause, on one line."""


class TrialTimeout(MethodFailure):
    """No answer within the timeout (the worker was killed)."""


class WorkerDied(MethodFailure):
    """The worker process ended while it was answering."""


def _repository_root() -> Path | None:
    root = Path(__file__).resolve().parents[2]
    return root if (root / ".git").exists() else None


def held_out_paths(results_dirs: list[Path]) -> list[Path]:
    """Every path a method must not read: the frozen test files, test sets derived from
    them, the cached test trajectories, results (their metrics encode the truth's
    parameters) and, in a checkout, the repository's history and committed results."""
    cache = cache_dir()
    paths = [datasets_dir(), cache / "protocols", *(Path(r) for r in results_dirs)]
    paths += [
        cache / "trajectories" / system / f"seed{SPLITS[split].seed}"
        for system in ALL_SYSTEM_NAMES
        for split in TEST_SPLITS
    ]
    root = _repository_root()
    if root is not None:
        paths += [root / ".git", root / "leaderboard"]
    return [p.resolve() for p in paths]


def _import_paths() -> list[str]:
    """This interpreter's import folders (absolute, existing), in order."""
    entries = [*os.environ.get("PYTHONPATH", "").split(os.pathsep), *sys.path]
    seen: dict[str, None] = {}
    for entry in entries:
        if entry and Path(entry).is_dir():
            seen.setdefault(str(Path(entry).resolve()), None)
    return list(seen)


def _worker_reads() -> list[Path]:
    """What the sandboxed worker reads, bound read-only on its allow-list: the interpreter's
    environment and installation (a venv's ``bin/python`` and ``pyvenv.cfg``, the standard
    library), its import folders (a plugin installed there) and the package's own folders
    (an editable checkout maps ``pidm_bench.methods`` to its ``methods/``, outside every
    import folder). Wherever they are, /tmp included."""
    package_folders = [
        folder
        for name in ("pidm_bench", "pidm_bench.methods")
        for folder in (importlib.util.find_spec(name).submodule_search_locations or [])
    ]
    candidates = [sys.prefix, sys.base_prefix, *_import_paths(), *package_folders]
    return list({Path(c).resolve(): None for c in candidates})


def _death_cause(returncode: int | None) -> str:
    if returncode is None:
        return "stopped answering"
    if returncode < 0:
        name = signal.Signals(-returncode).name
        if -returncode == signal.SIGKILL:
            return f"was killed by {name} (out of memory, or killed from outside)"
        return f"was killed by {name}"
    return f"exited with code {returncode}"


class WorkerHost:
    """One method for one system in a worker process of its own."""

    def __init__(
        self,
        request: LoadRequest,
        isolation: str = PROCESS,
        results_dirs: list[Path] | None = None,
        limits: WorkerLimits | None = None,
    ) -> None:
        if isolation not in (PROCESS, SANDBOX):
            raise ValueError(f"WorkerHost runs {PROCESS!r} or {SANDBOX!r}, not {isolation!r}")
        self.request, self.isolation = request, isolation
        self.limits = limits or WorkerLimits()
        if request.device.startswith("cuda"):  # the CUDA driver's host mappings count as data
            self.limits = dataclasses.replace(self.limits, memory_mb=None)
        self.group: PidsGroup | None = None
        self.facts_limits: dict[str, Any] = {}
        try:  # from metadata, before any of the method's code runs: its model cache folder
            self.owner = distribution_of(request.method)[0]
        except UnknownNameError:  # the worker's load names the problem
            self.owner = "unregistered"
        self.hidden = held_out_paths(results_dirs or [])
        self.private = Path(tempfile.mkdtemp(prefix="pidm-bench-worker-"))
        shutil.copy2(manifest_path(), self.private / manifest_path().name)
        self.proc: subprocess.Popen | None = None
        self.channel: Channel | None = None
        self.description: MethodDescription | None = None
        self.fit_info: dict[str, Any] | None = None
        self.restarts = -1
        self._tail: collections.deque[str] = collections.deque(maxlen=8)
        self.facts: dict[str, Any] = {}
        # every held-out path the method reached for, as its worker's tripwire reported it to
        # this process (what the method does to its own process cannot take one back)
        self.guard_hits: list[str] = []
        self._hits_fd: int | None = None
        self._hits_partial = b""

    # lifecycle

    def _spawn(self) -> None:
        self.restarts += 1
        if self.restarts > MAX_RESTARTS:
            raise MethodFailure(f"gave up after {MAX_RESTARTS} restarts of the method's worker")
        for path in self.hidden:  # made now, so the sandbox can cover them
            if path.suffix == "" and not path.exists() and cache_dir() in path.parents:
                path.mkdir(parents=True, exist_ok=True)
        make_undumpable()  # before the first worker exists: none can read this process
        argv = [sys.executable, "-m", "pidm_bench.isolation.worker"]
        if self.isolation == SANDBOX:
            models = owner_directory(self.owner)
            models.mkdir(parents=True, exist_ok=True)
            argv = sandbox.wrap(
                argv,
                hidden=self.hidden,
                # its own model folder only: the rest of the cache (other methods' models, the
                # harness's index of them, the training trajectories) it can read, not change;
                # a training trajectory not cached yet is regenerated in its memory
                writable=[models],
                readable=[self.private, cache_dir(), *_worker_reads()],
                gpu=self.request.device.startswith("cuda"),
                tmp_mb=self.limits.tmp_mb,
            )
        self.group = PidsGroup(self.limits.processes)
        self.facts_limits = {
            "memory_mb": self.limits.memory_mb,
            "processes": processes_limit(self.limits, self.group),
            "file_mb": self.limits.file_mb,
            **({"tmp_mb": self.limits.tmp_mb} if self.isolation == SANDBOX else {}),
        }
        preexec = functools.partial(
            worker_preexec,
            drop_capabilities=self.isolation == PROCESS,
            limits=self.limits,
            nproc_base=user_tasks(),
            group=self.group,
        )
        hits_read, hits_write = os.pipe()
        os.set_blocking(hits_read, False)
        os.set_blocking(hits_write, False)  # a worker never waits on its reports
        env = {
            **os.environ,
            # the worker imports what the harness can import (a method class from a test
            # module or a project folder, a plugin on this interpreter's path)
            "PYTHONPATH": os.pathsep.join(_import_paths()),
            DATASETS_ENV: str(self.private),
            CACHE_ENV: str(cache_dir()),
            guard.GUARDED_ENV: os.pathsep.join(map(str, self.hidden)),
            guard.HITS_FD_ENV: str(hits_write),
            "GLIBC_TUNABLES": os.environ.get("GLIBC_TUNABLES", WORKER_MALLOC_TUNABLES),
        }
        try:
            self.proc = subprocess.Popen(
                argv,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=env,
                bufsize=0,
                pass_fds=(hits_write,),
                preexec_fn=preexec,
                start_new_session=True,  # its own session and group: what it starts is found by them
            )
        except BaseException:
            os.close(hits_read)
            self.group.remove()
            raise
        finally:
            os.close(hits_write)
        self._hits_fd = hits_read
        threading.Thread(target=self._forward_stderr, args=(self.proc,), daemon=True).start()
        self.channel = Channel(self.proc.stdout.fileno(), self.proc.stdin.fileno())

    def _forward_stderr(self, proc: subprocess.Popen) -> None:
        """Pass the worker's standard error on (progress bars, warnings) and keep its tail
        for the cause of a death."""
        while True:
            chunk = os.read(proc.stderr.fileno(), 65536)
            if not chunk:
                return
            text = chunk.decode(errors="replace")
            self._tail.extend(line for line in text.splitlines() if line.strip())
            sys.stderr.write(text)  # a quiet run's workers print no bars, only warnings
            sys.stderr.flush()

    def _take_hits(self) -> list[str]:
        """The tripwire's reports that arrived since the last look."""
        if self._hits_fd is None:
            return []
        data = self._hits_partial
        with contextlib.suppress(BlockingIOError, OSError):
            while chunk := os.read(self._hits_fd, 65536):
                data += chunk
        *lines, self._hits_partial = data.split(b"\n")
        new = [line.decode(errors="replace") for line in lines if line]
        self.guard_hits += new
        return new

    def _kill(self) -> int | None:
        if self.proc is None:
            return None
        proc, self.proc = self.proc, None
        kill_tree(proc.pid)  # the worker, and every process it started, setsid or not
        try:
            code = proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            code = None
        if self.channel is not None:
            self.channel = None
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                stream.close()
        if self.group is not None:  # empty now: the tree was killed and waited for
            self.group.remove()
        self._take_hits()
        if self._hits_fd is not None:
            os.close(self._hits_fd)
            self._hits_fd, self._hits_partial = None, b""
        return code

    def _call(self, what: str, header: dict, arrays: dict | None = None, timeout_s: float | None = None):
        assert self.channel is not None and self.proc is not None
        proc = self.proc
        try:
            self.channel.send(header, arrays)
            reply, out = self.channel.recv(timeout_s)
        except ChannelTimeout:
            self._kill()
            raise TrialTimeout(
                f"no answer to {what} after {timeout_s:g} s; the worker was stopped "
                "(the method hangs, or needs a larger --timeout)"
            ) from None
        except ChannelClosed:
            try:
                code = proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                code = None
            self._kill()
            last = f"; its last output: {self._tail[-1][:200]}" if self._tail else ""
            cause = _death_cause(code)
            raise WorkerDied(f"the method's worker process {cause} during {what}{last}") from None
        except ProtocolError as exc:
            self._kill()
            raise MethodFailure(f"the method's worker sent a malformed answer to {what}: {exc}") from None
        self.facts = {k: reply.get(k) for k in ("torch_loaded", "peak_memory_mb") if k in reply}
        self.facts["limits"] = self.facts_limits
        hits = self._take_hits()
        self.facts["guard_hits"] = sorted(set(self.guard_hits))
        if hits:  # failed whatever the method answered: it may have caught the refusal
            raise MethodFailure(
                f"the method tried to read held-out data during {what} ({hits[0]}); methods may not "
                "read held-out data: a method sees only what reconstruct(batch) and fit(data) hand it"
            )
        if not reply.get("ok"):
            message = str(reply.get("error", "no reason given"))
            if reply.get("kind") == "config":  # the user's to fix: the run stops with one line
                raise ConfigError(message) if what == "load" else BenchError(message)
            raise MethodFailure(self.limits.over_memory(message) or message)
        return reply, out

    def start(self) -> MethodDescription:
        """Start the worker and load the method (again, after a death); a configuration the
        method rejects is a ConfigError, any other failure a MethodFailure."""
        if self.proc is None:
            self._spawn()
            reply, _ = self._call("load", {"op": "load", "request": self.request.to_json()})
            self.description = MethodDescription.from_json(reply["description"])
            if self.fit_info is not None:  # a restart: restore the fitted model (from the cache)
                reply, _ = self._call("fit", {"op": "fit", "progress": False})
                self._record(reply["fit_info"])
        assert self.description is not None
        return self.description

    def fit(
        self, progress: bool = True, timeout_s: float | None = None, refit_before: float | None = None
    ) -> dict[str, Any]:
        self.start()
        header = {"op": "fit", "progress": progress, "refit_before": refit_before}
        reply, _ = self._call("fit", header, timeout_s=timeout_s)
        self.fit_info = dict(reply["fit_info"])
        self._record(self.fit_info)
        return self.fit_info

    def _record(self, fit_info: dict[str, Any]) -> None:
        """Record in the harness's index the cache entry the worker fitted or restored."""
        if "model_dir" not in fit_info:  # not trainable: nothing cached
            return
        try:
            ensure_recorded(
                Path(str(fit_info["model_dir"])), owner=self.owner, fitted=not fit_info.get("cached")
            )
        except (ValueError, OSError) as exc:
            raise MethodFailure(str(exc)) from None

    def reconstruct(self, batch: ObservationBatch, timeout_s: float | None = None) -> Reconstruction:
        self.start()
        header, arrays = batch_message(batch)
        reply, out = self._call("reconstruct", {"op": "reconstruct", **header}, arrays, timeout_s)
        return reconstruction_from_message(reply, out)

    def reload(self, timeout_s: float | None = None) -> None:
        self.start()
        self._call("reload", {"op": "reload"}, timeout_s=timeout_s)

    def close(self) -> None:
        if self.proc is not None and self.channel is not None:
            # what the worker started dies first: once the worker exits, its orphans are
            # no longer its own to find
            kill_descendants(self.proc.pid)
            try:
                self.channel.send({"op": "exit"})
                self.proc.wait(timeout=10)
            except (ChannelClosed, subprocess.TimeoutExpired, OSError):
                pass
        self._kill()
        shutil.rmtree(self.private, ignore_errors=True)

    def __enter__(self) -> WorkerHost:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcessHost:
    """The same calls on a method in this process (trusted code only: it shares the
    harness's memory). A timeout abandons the call on a daemon thread."""

    isolation = IN_PROCESS

    def __init__(self, request: LoadRequest, cls: type[Method] | None = None) -> None:
        self.request, self.cls = request, cls
        self.session: MethodSession | None = None
        self.facts: dict[str, Any] = {}

    def start(self) -> MethodDescription:
        if self.session is None:
            try:
                self.session = MethodSession(self.request, self.cls)
            except ConfigError:
                raise
            except Exception as exc:
                raise MethodFailure(error_text(exc)) from exc
        return self.session.describe()

    def _guarded(self, fn: Any, *args: Any, timeout_s: float | None = None) -> Any:
        try:
            return call_with_timeout(fn, args, timeout_s)
        except MethodFailure:
            raise
        except BaseException as exc:  # whatever the method raised, SystemExit included
            raise MethodFailure(error_text(exc)) from exc

    def fit(
        self, progress: bool = True, timeout_s: float | None = None, refit_before: float | None = None
    ) -> dict[str, Any]:
        self.start()
        assert self.session is not None
        info = self._guarded(self.session.fit, progress, refit_before, timeout_s=timeout_s)
        if "model_dir" in info:  # trusted code in this process: what it fitted is recorded
            ensure_recorded(
                Path(info["model_dir"]), owner=self.session.distribution, fitted=not info["cached"]
            )
        return info

    def reconstruct(self, batch: ObservationBatch, timeout_s: float | None = None) -> Reconstruction:
        self.start()
        assert self.session is not None
        rec = self._guarded(self.session.reconstruct, batch, timeout_s=timeout_s)
        self.facts = {"torch_loaded": MethodSession.torch_loaded()}
        if not isinstance(rec, Reconstruction):
            raise MethodFailure(f"reconstruct returned {type(rec).__name__}, expected a Reconstruction")
        return Reconstruction(
            states=None if rec.states is None else np.asarray(rec.states),
            params=None if rec.params is None else np.asarray(rec.params),
            samples=None if rec.samples is None else np.asarray(rec.samples),
            diagnostics=rec.diagnostics,
        )

    def reload(self, timeout_s: float | None = None) -> None:
        self.start()
        assert self.session is not None
        self._guarded(self.session.reload, timeout_s=timeout_s)

    def close(self) -> None:
        self.session = None

    def __enter__(self) -> InProcessHost:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def call_with_timeout(fn: Any, args: tuple, timeout_s: float | None) -> Any:
    """``fn(*args)``, abandoned after ``timeout_s`` seconds on a daemon thread (in-process
    methods cannot be killed; worker hosts kill instead)."""
    if timeout_s is None:
        return fn(*args)
    outcome: list = []
    done = threading.Event()

    def target() -> None:
        try:
            outcome.append((True, fn(*args)))
        except BaseException as exc:  # handed to the caller below
            outcome.append((False, exc))
        done.set()

    threading.Thread(target=target, daemon=True).start()
    if not done.wait(timeout_s):
        raise TrialTimeout(f"no answer after {timeout_s:g} s (the method hangs, or needs a larger --timeout)")
    ok, value = outcome[0]
    if not ok:
        raise value
    return value


def make_host(
    request: LoadRequest,
    isolation: str = PROCESS,
    results_dirs: list[Path] | None = None,
    cls: type[Method] | None = None,
    limits: WorkerLimits | None = None,
) -> WorkerHost | InProcessHost:
    """The host for ``isolation`` (PROCESS, SANDBOX or IN_PROCESS); a worker's ``limits``
    (default :class:`WorkerLimits`; nothing limits a method run in-process)."""
    if isolation == IN_PROCESS:
        return InProcessHost(request, cls)
    if isolation == SANDBOX:
        sandbox.require()
    return WorkerHost(request, isolation, results_dirs, limits)
