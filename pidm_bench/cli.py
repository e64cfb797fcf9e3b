"""The ``pidm-bench`` command line."""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from tabulate import tabulate

from pidm_bench import __version__
from pidm_bench.checkpoint_export import OFFICIAL_LEARNED
from pidm_bench.core.errors import BenchError
from pidm_bench.core.interface import DEFAULT_PROFILE, PROFILES
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, GRIDS
from pidm_bench.data.splits import SPLITS
from pidm_bench.execution.api import run_spec, writable_dir
from pidm_bench.execution.conformance import DEFAULT_TIMEOUT_S
from pidm_bench.execution.runner import DEFAULT_RETRIES
from pidm_bench.isolation.host import ISOLATIONS
from pidm_bench.render.formats import write_index
from pidm_bench.store.results import DEFAULT_RESULTS
from pidm_bench.systems import SYSTEM_NAMES, get_system
from pidm_bench.tuning.command import add_tune_parser


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the problem and where to look), exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"pidm-bench: error: {message}; see '{self.prog} --help'\n")


def _bounded(kind: type, low: float, what: str, high: float | None = None):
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


_TRIALS = _bounded(int, 1, f"a number of trials from 1 to {SPLITS['id'].size}", SPLITS["id"].size)
_POSITIVE_INT = _bounded(int, 1, "a whole number >= 1")
_COUNT = _bounded(int, 0, "a whole number >= 0")
_SECONDS = _bounded(float, 1e-3, "a number of seconds > 0")
DEFAULT_SWEEP_TRIALS = 10


def _device(text: str) -> str:
    if not re.fullmatch(r"cpu|cuda(:\d+)?", text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a device; use cpu, cuda or cuda:N")
    return text


def _lambdas(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma list of numbers; e.g. --lambdas 0,0.5,1,2,5"
        ) from None
    if any(not (v >= 0) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: every lambda must be a number >= 0")
    return values


def _names(value: str) -> str | list[str]:
    """``all`` or a comma list, for ``--system`` and ``--split``."""
    return value if value == "all" else value.split(",")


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


def cmd_datasets(args: argparse.Namespace) -> int:
    from pidm_bench.data import build

    if args.action == "build":
        systems = list(SYSTEM_NAMES) if args.system == "all" else args.system.split(",")
        for name in systems:
            get_system(name)
        for line in build.build(systems, workers=args.workers, refreeze=args.refreeze):
            print(line)
    elif args.action == "freeze-protocols":
        print(build.freeze_protocols())
    elif args.action == "verify":
        problems = build.verify() + (build.verify_protocols() if args.protocols else [])
        for line in problems:
            print(line)
        if problems:
            return 1
        print("all dataset files match the manifest")
    else:
        print(tabulate(build.info(), headers="keys", tablefmt="github"))
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    from pidm_bench.core.registry import PluginError, registry

    rows = []
    for name, entry in registry().items():
        try:
            caps = ", ".join(entry.load().capabilities.labels()) or "-"
        except PluginError as exc:
            caps = f"does not import ({str(exc).split(': ', 1)[-1][:70]})"
        rows.append(
            {
                "method": name,
                "capabilities": caps,
                "source": entry.distribution,
                "version": entry.version,
                "target": entry.target,
            }
        )
    print(tabulate(rows, headers="keys", tablefmt="github"))
    return 0


def _run_options(args: argparse.Namespace) -> dict:
    """The ``pidm_bench.execution.api.run_spec`` arguments of a run-like command."""
    return {
        "systems": _names(args.system),
        "splits": _names(args.split),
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
        "retries": args.retries,
        "isolation": "sandbox" if args.sandbox else args.isolation,
        "save_reconstructions": args.save_reconstructions,
        "retrain": args.retrain,
    }


def _executor(args: argparse.Namespace):
    if args.executor == "dask":
        try:
            from distributed import Client
        except ImportError:
            raise BenchError(
                "--executor dask needs dask.distributed: pip install 'pidm-bench[dask]'"
            ) from None
        if not args.scheduler:
            raise BenchError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
        return Client(args.scheduler).get_executor()
    return None


def cmd_run(args: argparse.Namespace) -> int:
    from pidm_bench.execution.api import evaluate

    methods = args.method.split(",")
    options = _run_options(args)
    for method in methods:
        run_spec(method, **options)  # every argument checked before a Dask client connects
    frame = evaluate(methods, workers=args.workers, executor=_executor(args), **options)
    return _report_methods(frame.attrs["counts"], Path(frame.attrs["results"]))


def _report(counts: dict, where: Path) -> int:
    """The counts table and where the records are; exit 1 when a trial failed in this run."""
    rows = [{"system": s, **c} for s, c in counts.items()]
    print(tabulate(rows, headers="keys", tablefmt="github"))
    print(f"results in {where}")
    failed = sum(c.get("failed", 0) for c in counts.values())
    if failed:
        print(
            f"pidm-bench: {failed} trial attempts failed (the records' 'error' says why); "
            "a rerun retries the trials whose attempts are not used up (--retries)",
            file=sys.stderr,
        )
        return 1
    return 0


def _report_methods(by_method: dict[str, dict], where: Path) -> int:
    """``_report`` of one or several methods' counts (by method, then condition): a row per
    condition, named by its method too when there are several; ``where`` is the profile's
    results folder."""
    several = len(by_method) > 1
    counts = {(f"{m} {k}" if several else k): c for m, per in by_method.items() for k, c in per.items()}
    return _report(counts, where if several else where / next(iter(by_method)))


def cmd_sweep(args: argparse.Namespace) -> int:
    from pidm_bench.execution.sweep import sweep

    options = {k: v for k, v in _run_options(args).items() if k not in ("splits", "protocol", "trials")}
    methods = args.method.split(",")
    by_method = sweep(methods, args.grid, args.trials or DEFAULT_SWEEP_TRIALS, args.workers, **options)
    by_condition = {
        method: {
            f"{system} {protocol}": c for protocol, per in by_protocol.items() for system, c in per.items()
        }
        for method, by_protocol in by_method.items()
    }
    return _report_methods(by_condition, Path(args.results) / args.profile)


def cmd_protocols(args: argparse.Namespace) -> int:
    from pidm_bench.execution.sweep import protocol_rows

    print(tabulate(protocol_rows(), headers="keys", tablefmt="github"))
    return 0


def cmd_ablation(args: argparse.Namespace) -> int:
    from pidm_bench.execution.runner import run_all
    from pidm_bench.render.ablation import ablation_label, render_ablation

    out = writable_dir(Path(args.out), "--out")
    results = Path(args.results) / "ablation"
    options = {**_run_options(args), "results_dir": results}
    specs = [  # one pool for every lambda: the variants share one trained network
        run_spec(
            args.method,
            **{**options, "overrides": {**options["overrides"], "lambda_base": lam}},
            label=ablation_label(args.method, lam),
        )
        for lam in args.lambdas
    ]
    by_label = run_all(specs, workers=args.workers)
    counts: dict = {}
    for lam, spec in zip(args.lambdas, specs, strict=True):
        for system, c in by_label[spec.name].items():
            counts[f"{system} lambda={lam:g}"] = c
    print(render_ablation(results, args.profile, args.method, args.lambdas, out))
    return _report(counts, results / args.profile)


def _results_in(args: argparse.Namespace) -> Path:
    path = Path(args.results)
    if path.exists() and not path.is_dir():
        raise BenchError(f"--results {path} is a file, not a results folder")
    return path


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from pidm_bench.render.publish import write_leaderboard

    out = writable_dir(Path(args.out), "--out")
    paths = write_leaderboard(_results_in(args), args.profile, out, args.reference, args.require_clean)
    paths.append(write_index(Path(args.out)))
    print("\n".join(str(p) for p in paths))
    return 0


def cmd_tables(args: argparse.Namespace) -> int:
    from pidm_bench.render.tables import write_tables

    out = writable_dir(Path(args.out), "--out")
    paths = write_tables(_results_in(args), args.profile, out, args.require_clean)
    paths.append(write_index(Path(args.out)))
    print("\n".join(str(p) for p in paths))
    return 0


def cmd_compare_paper(args: argparse.Namespace) -> int:
    from pidm_bench.render.reproduction import write_reproduction

    out = writable_dir(Path(args.out), "--out")
    paths = write_reproduction(_results_in(args), args.profile, out, args.require_clean)
    paths.append(write_index(Path(args.out)))
    print("\n".join(str(p) for p in paths))
    return 0


def cmd_bundle(args: argparse.Namespace) -> int:
    from pidm_bench.store.submission import bundle

    out = Path(args.out or f"{args.method}-{args.profile}.pidm-bundle.jsonl.gz")
    path, n = bundle(_results_in(args), args.profile, args.method, out)
    print(f"{path}: {n} records of {args.method} ({args.profile})")
    print(f"check it with: pidm-bench merge {path} --dry-run")
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    from pidm_bench.store.submission import bundle_problems, merge, read_bundle

    target = writable_dir(Path(args.results), "--results")
    if args.dry_run:
        header, raw = read_bundle(Path(args.bundle))
        _, problems = bundle_problems(header, raw, target)
        for line in problems:
            print(f"FAIL {line}")
        print(f"{args.bundle}: {'valid' if not problems else f'{len(problems)} problem(s)'}")
        return 1 if problems else 0
    written = merge(Path(args.bundle), target)
    print(f"{args.bundle}: valid; {written} records added to {target}")
    return 0


def cmd_checkpoints(args: argparse.Namespace) -> int:
    from pidm_bench.checkpoint_export import compare_rows, export_checkpoints, shipped_rows

    if args.action == "export":
        rows = export_checkpoints(_names(args.method), _names(args.system), args.profile)
    elif args.action == "compare":
        rows = compare_rows(args.profile)
    else:
        rows = shipped_rows(args.profile)
    print(tabulate(rows, headers="keys", tablefmt="github"))
    return 0


def cmd_dynamics(args: argparse.Namespace) -> int:
    from pidm_bench.science.dynamics import write_dynamics_cards

    systems = list(SYSTEM_NAMES) if args.system == "all" else args.system.split(",")
    for name in systems:
        get_system(name)
    paths = write_dynamics_cards(writable_dir(Path(args.out), "--out"), systems, args.workers)
    print("\n".join(str(p) for p in paths))
    return 0


def cmd_check_plugin(args: argparse.Namespace) -> int:
    from pidm_bench.execution.conformance import check_plugin

    isolation = "sandbox" if args.sandbox else args.isolation
    problems, notes = check_plugin(args.method, args.system, args.profile, args.timeout, isolation)
    for line in notes:
        print(f"ok   {line}")
    for line in problems:
        print(f"FAIL {line}")
    print(f"{args.method}: {'conforms' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pidm-bench", description=__doc__)
    parser.add_argument("--version", action="version", version=f"pidm-bench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("datasets", help="build, verify or describe the frozen datasets")
    p.add_argument("action", choices=["build", "verify", "info", "freeze-protocols"])
    p.add_argument(
        "--protocols", action="store_true", help="verify: also the derived test sets of the sweep grids"
    )
    p.add_argument("--system", default="all", help="a system, a comma list, or all")
    p.add_argument("--workers", type=_POSITIVE_INT, default=2, help="processes for generation")
    p.add_argument(
        "--refreeze",
        action="store_true",
        help="build: rewrite the frozen test files and manifest of systems already built "
        "(trajectories differ between machines in their last bits, so this changes the benchmark)",
    )
    p.set_defaults(func=cmd_datasets)

    p = sub.add_parser("list", help="registered methods (method modules load torch lazily, so this does not)")
    p.set_defaults(func=cmd_list)

    def run_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--method", required=True)
        p.add_argument("--system", default="all")
        p.add_argument("--split", default="all", help="id, ood or all")
        p.add_argument("--trials", type=_TRIALS, default=None, help="first N trials (default all 30)")
        p.add_argument("--profile", default=DEFAULT_PROFILE, choices=PROFILES)
        p.add_argument("--device", type=_device, default="cpu", help="cpu or cuda[:N]")
        p.add_argument("--results", default=str(DEFAULT_RESULTS))
        p.add_argument("--protocol", default=DEFAULT_PROTOCOL)
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a configuration value (JSON value)",
        )
        p.add_argument("--batch-size", type=_POSITIVE_INT, default=None)
        p.add_argument(
            "--timeout",
            type=_SECONDS,
            default=None,
            metavar="SECONDS",
            help="stop a reconstruct call after this long (its worker is killed; its trials fail)",
        )
        p.add_argument(
            "--fit-timeout", type=_SECONDS, default=None, metavar="SECONDS", help="the same for fit"
        )
        p.add_argument(
            "--retries",
            type=_COUNT,
            default=DEFAULT_RETRIES,
            help=f"attempts after a trial's first failure, this run and reruns (default {DEFAULT_RETRIES})",
        )
        isolation_options(p)
        p.add_argument(
            "--workers",
            type=_POSITIVE_INT,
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
            "--retrain", action="store_true", help="fit anew, ignoring cached models and shipped checkpoints"
        )

    def isolation_options(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--isolation",
            choices=ISOLATIONS,
            default="process",
            help="where the method runs: a worker process (default), the sandbox, or in-process",
        )
        p.add_argument(
            "--sandbox",
            action="store_true",
            help="run the method's worker under bubblewrap: no network, no held-out files",
        )

    p = sub.add_parser(
        "run",
        help="run a method (or a comma list of methods, as one pool of tasks) on the frozen trials",
    )
    run_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sweep", help="a method on a grid of observation protocols (ID trials, N = 10)")
    run_options(p)
    p.add_argument("--grid", choices=list(GRIDS), default="all", help="which protocols (default all)")
    p.set_defaults(func=cmd_sweep, split="id")

    p = sub.add_parser("protocols", help="the named observation protocols and what each observes")
    p.set_defaults(func=cmd_protocols)

    p = sub.add_parser("ablation", help="the lambda_base sweep (N = 5 ID trials, as the paper)")
    run_options(p)
    p.add_argument("--lambdas", type=_lambdas, default=_lambdas("0,0.5,1,2,5"))
    p.add_argument("--out", default="leaderboard")
    p.set_defaults(func=cmd_ablation, split="id", trials=5)

    for name, func, helptext in (
        ("leaderboard", cmd_leaderboard, "every method on every condition"),
        ("tables", cmd_tables, "the paper's tables from our results"),
        ("compare-paper", cmd_compare_paper, "the paper's numbers beside ours"),
    ):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--results", default=str(DEFAULT_RESULTS))
        p.add_argument("--profile", default=DEFAULT_PROFILE, choices=PROFILES)
        p.add_argument("--out", default="leaderboard")
        p.add_argument(
            "--require-clean",
            action="store_true",
            help="refuse records made from a tree with uncommitted changes (the official render)",
        )
        if name == "leaderboard":
            p.add_argument("--reference", default="pidm-dp", help="method the Wilcoxon tests compare against")
        p.set_defaults(func=func)

    p = sub.add_parser("bundle", help="pack a method's records and provenance into one file to submit")
    p.add_argument("--method", required=True)
    p.add_argument("--results", default=str(DEFAULT_RESULTS))
    p.add_argument("--profile", default=DEFAULT_PROFILE, choices=PROFILES)
    p.add_argument("--out", default=None, help="bundle file (default METHOD-PROFILE.pidm-bundle.jsonl.gz)")
    p.set_defaults(func=cmd_bundle)

    p = sub.add_parser("merge", help="validate a bundle and add it to a leaderboard's results")
    p.add_argument("bundle")
    p.add_argument("--results", default="leaderboard/results")
    p.add_argument("--dry-run", action="store_true", help="only validate")
    p.set_defaults(func=cmd_merge)

    p = sub.add_parser("checkpoints", help="the trained models shipped with the package")
    p.add_argument(
        "action",
        choices=["list", "compare", "export"],
        help="list: what ships; compare: are the models in the cache (trained here) byte-identical to "
        "it; export: write the cached models as the shipped ones",
    )
    p.add_argument("--method", default=",".join(OFFICIAL_LEARNED), help="export: methods (comma list)")
    p.add_argument("--system", default="all")
    p.add_argument("--profile", default=DEFAULT_PROFILE, choices=PROFILES)
    p.set_defaults(func=cmd_checkpoints)

    p = sub.add_parser(
        "dynamics", help="dynamics cards: Lyapunov spectra (QR method) and regimes of every test trajectory"
    )
    p.add_argument("--system", default="all")
    p.add_argument("--out", default="leaderboard", help="cards go to OUT/dynamics/<system>.{json,md}")
    p.add_argument("--workers", type=_POSITIVE_INT, default=1, help="systems computed in parallel processes")
    p.set_defaults(func=cmd_dynamics)

    p = sub.add_parser("check-plugin", help="conformance check of a method")
    p.add_argument("method")
    p.add_argument("--system", default="lorenz63")
    p.add_argument("--profile", default="smoke", choices=PROFILES)
    p.add_argument("--timeout", type=_SECONDS, default=DEFAULT_TIMEOUT_S, help="limit of every call, seconds")
    isolation_options(p)
    p.set_defaults(func=cmd_check_plugin, isolation=None)
    add_tune_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BenchError as exc:
        print(f"pidm-bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pidm-bench: interrupted; finished trials are saved, rerun to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
