"""The argument types and options the commands share, defined once: the parser whose errors
are one line, the bounded numbers, the device, the lambdas, ``all``-or-a-comma-list names,
the ``--set`` overrides, the options of a run (and the ``pidm_bench.execution.api.run_spec``
arguments they make), the isolation options and the results folder."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from pidm_bench.core.errors import BenchError
from pidm_bench.core.interface import DEFAULT_PROFILE, PROFILES
from pidm_bench.core.kinds import ISOLATIONS, PROCESS, SANDBOX
from pidm_bench.data.manifest import MANIFEST_NAME, manifest_path
from pidm_bench.data.paths import DATASETS_ENV
from pidm_bench.data.protocols import DEFAULT_PROTOCOL
from pidm_bench.data.splits import SPLITS
from pidm_bench.execution.api import DEVICE_PATTERN
from pidm_bench.execution.spec import DEFAULT_RETRIES
from pidm_bench.isolation.limits import DEFAULT_MEMORY_MB
from pidm_bench.store.results import DEFAULT_RESULTS
from pidm_bench.systems import expand_suites, get_system


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the problem and where to look), exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"pidm-bench: error: {message}; see '{self.prog} --help'\n")


def bounded(kind: type, low: float, what: str, high: float | None = None):
    """An argparse type: a ``kind`` number >= ``low`` (and <= ``high``)."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if value < low or (high is not None and value > high) or value != value:
            raise argparse.ArgumentTypeError(f"{text} is not {what}")
        return value

    return parse


TRIALS = bounded(int, 1, f"a number of trials from 1 to {SPLITS['id'].size}", SPLITS["id"].size)
POSITIVE_INT = bounded(int, 1, "a whole number >= 1")
COUNT = bounded(int, 0, "a whole number >= 0")
SECONDS = bounded(float, 1e-3, "a number of seconds > 0")


def device(text: str) -> str:
    """An argparse type: ``cpu``, ``cuda`` or ``cuda:N`` (whether this machine has it is
    ``pidm_bench.execution.api.check_device``'s to say)."""
    if not DEVICE_PATTERN.fullmatch(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a device; use cpu, cuda or cuda:N")
    return text


def lambdas(text: str) -> list[float]:
    """An argparse type: a comma list of numbers >= 0 (``--lambdas`` of the ablation)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma list of numbers; e.g. --lambdas 0,0.5,1,2,5"
        ) from None
    if any(not (v >= 0) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: every lambda must be a number >= 0")
    return values


def names(value: str) -> str | list[str]:
    """``all`` or a comma list, for ``--system`` and ``--split``."""
    return value if value == "all" else value.split(",")


def systems(value: str) -> list[str]:
    """``--system`` as the list of systems (the paper's five for ``all``, the three where its
    premises hold for ``premise``), each checked: an unknown name is a one-line error naming
    the valid ones."""
    chosen = expand_suites(value.split(","))
    for name in chosen:
        get_system(name)
    return chosen


def parse_overrides(pairs: list[str]) -> dict:
    """``KEY=VALUE`` pairs (JSON values, else strings) as a configuration override dict."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise BenchError(f"--set takes KEY=VALUE, got {pair!r}; e.g. --set lambda_base=0.5")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def add_results(p: argparse.ArgumentParser, default: str = str(DEFAULT_RESULTS)) -> None:
    p.add_argument("--results", default=default)


def add_profile(p: argparse.ArgumentParser, default: str = DEFAULT_PROFILE, help: str | None = None) -> None:
    p.add_argument("--profile", default=default, choices=PROFILES, help=help)


def add_out(p: argparse.ArgumentParser, default: str | None = "leaderboard", help: str | None = None) -> None:
    p.add_argument("--out", default=default, help=help)


def add_isolation_options(p: argparse.ArgumentParser) -> None:
    """``--isolation`` and ``--sandbox`` (read them with ``isolation``)."""
    p.add_argument(
        "--isolation",
        choices=ISOLATIONS,
        default=PROCESS,
        help="where the method runs: a worker process (default), the sandbox, or in-process",
    )
    p.add_argument(
        "--sandbox",
        action="store_true",
        help="run the method's worker under bubblewrap: no network, no held-out files",
    )


def isolation(args: argparse.Namespace) -> str | None:
    """The isolation asked for: ``--sandbox`` is ``--isolation sandbox``."""
    return SANDBOX if args.sandbox else args.isolation


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options of a run-like command (``run``, ``sweep``, ``ablation``); ``run_options``
    turns them into ``run_spec``'s arguments."""
    p.add_argument("--method", required=True)
    p.add_argument(
        "--system",
        default="all",
        help="a system or comma list; all (the paper's five, the default) and premise (the three "
        "where its premises hold) stand for their suites",
    )
    p.add_argument("--split", default="all", help="id, ood or all")
    p.add_argument("--trials", type=TRIALS, default=None, help="first N trials (default all 30)")
    add_profile(p)
    p.add_argument("--device", type=device, default="cpu", help="cpu or cuda[:N]")
    add_results(p)
    p.add_argument("--protocol", default=DEFAULT_PROTOCOL)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a configuration value (JSON value)",
    )
    p.add_argument("--batch-size", type=POSITIVE_INT, default=None)
    p.add_argument(
        "--timeout",
        type=SECONDS,
        default=None,
        metavar="SECONDS",
        help="stop a reconstruct call after this long (its worker is killed; its trials fail)",
    )
    p.add_argument("--fit-timeout", type=SECONDS, default=None, metavar="SECONDS", help="the same for fit")
    p.add_argument(
        "--memory-limit",
        type=POSITIVE_INT,
        default=DEFAULT_MEMORY_MB,
        metavar="MB",
        help=f"the most memory a method's worker may allocate (default {DEFAULT_MEMORY_MB}: two workers "
        "on a 24 GB machine); a trial that needs more fails, recorded as over the limit",
    )
    p.add_argument(
        "--retries",
        type=COUNT,
        default=DEFAULT_RETRIES,
        help=f"attempts after a trial's first failure, this run and reruns (default {DEFAULT_RETRIES})",
    )
    add_isolation_options(p)
    p.add_argument(
        "--workers",
        type=POSITIVE_INT,
        default=None,
        help="(method, system) tasks run in parallel processes (default: one per CPU core, "
        "at most one per task; 1 runs them in this process)",
    )
    p.add_argument("--executor", choices=["processes", "dask"], default="processes")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument(
        "--save-reconstructions",
        action="store_true",
        help="write each trial's reconstruction as Parquet next to the records",
    )
    p.add_argument(
        "--save-samples",
        action="store_true",
        help="write each trial's samples or ensemble members (float32 Parquet) next to the records",
    )
    p.add_argument(
        "--retrain", action="store_true", help="fit anew, ignoring cached models and shipped checkpoints"
    )
    p.add_argument(
        "--datasets",
        default=None,
        metavar="DIR",
        help=f"run on the test set in DIR (e.g. a private one; default ${DATASETS_ENV} or the frozen files); "
        "a private set's records go to <results>/private-<key fingerprint>",
    )


def adopt_datasets(args: argparse.Namespace) -> None:
    """``--datasets DIR`` as this process's datasets folder (``$PIDM_BENCH_DATASETS``, which
    every worker inherits and every spec carries), or a one-line error when DIR has no manifest."""
    if args.datasets is None:
        return
    folder = Path(args.datasets).resolve()
    if not manifest_path(folder).is_file():
        raise BenchError(
            f"--datasets {args.datasets} has no {MANIFEST_NAME}; build a private test set there with "
            f"'pidm-bench datasets private --key KEYFILE --out {args.datasets}'"
        )
    os.environ[DATASETS_ENV] = str(folder)


def run_options(args: argparse.Namespace) -> dict:
    """The ``pidm_bench.execution.api.run_spec`` arguments of a run-like command."""
    return {
        "systems": names(args.system),
        "splits": names(args.split),
        "trials": args.trials,
        "profile": args.profile,
        "device": args.device,
        "results_dir": Path(args.results),
        "protocol": args.protocol,
        "overrides": parse_overrides(args.set),
        "batch_size": args.batch_size,
        "progress": not args.quiet,
        "timeout_s": args.timeout,
        "fit_timeout_s": args.fit_timeout,
        "memory_limit_mb": args.memory_limit,
        "retries": args.retries,
        "isolation": isolation(args),
        "save_reconstructions": args.save_reconstructions,
        "save_samples": args.save_samples,
        "retrain": args.retrain,
    }


def results_in(args: argparse.Namespace) -> Path:
    """``--results`` as a folder to read (a file there is a one-line error)."""
    path = Path(args.results)
    if path.exists() and not path.is_dir():
        raise BenchError(f"--results {path} is a file, not a results folder")
    return path
