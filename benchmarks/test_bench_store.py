"""The results store (``pidm_bench.store.results``) at 10^4 and 10^5 records in one file
(16 MB and 160 MB of JSON lines): appending one record (lock, torn-tail check, validation,
write, fsync) and scanning the file (every line parsed and validated against the record
schema); and at 10^4 the folder read the leaderboard starts from (``load_records``:
scan, duplicates, records on other test data). The records are copies of one the runner
wrote (``smoke_results``), each its own trial; the stores are built once per session."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import pytest

from pidm_bench.store.results import ResultsFile, load_records, results_file

SIZES = [10**4, 10**5]
SCAN_ROUNDS = {10**4: 5, 10**5: 2}
PROFILE, METHOD, SYSTEM, SPLIT = "bench", "linear-interp", "lorenz63", "id"


@pytest.fixture(scope="session")
def template(smoke_results) -> dict:
    results, profile = smoke_results
    path = results_file(results, profile, METHOD, SYSTEM, SPLIT)
    record = json.loads(path.read_text(encoding="utf-8").splitlines()[0])
    return {**record, "profile": PROFILE}


@pytest.fixture(scope="session")
def stores(tmp_path_factory, template):
    """``stores(n)``: (a folder whose one results file holds n records, a copy of that file
    to append to), written once per session."""
    made: dict[int, tuple[Path, Path]] = {}

    def get(n: int) -> tuple[Path, Path]:
        if n not in made:
            root = tmp_path_factory.mktemp(f"store-{n}")
            path = results_file(root / "scan", PROFILE, METHOD, SYSTEM, SPLIT)
            path.parent.mkdir(parents=True)
            record = copy.deepcopy(template)
            with open(path, "w", encoding="utf-8") as f:
                for trial in range(n):
                    record["trial"] = trial
                    f.write(json.dumps(record, allow_nan=True) + "\n")
            target = results_file(root / "append", PROFILE, METHOD, SYSTEM, SPLIT)
            target.parent.mkdir(parents=True)
            shutil.copyfile(path, target)
            made[n] = (root / "scan", target)
        return made[n]

    return get


@pytest.mark.benchmark(group="store")
@pytest.mark.parametrize("n", SIZES, ids=lambda n: f"{n}records")
def test_store_append(benchmark, stores, template, n: int) -> None:
    _, target = stores(n)
    store = ResultsFile(target)
    record = {**template, "trial": n}
    benchmark(store.append, record)


@pytest.mark.benchmark(group="store")
@pytest.mark.parametrize("n", SIZES, ids=lambda n: f"{n}records")
def test_store_scan(pedantic, report, stores, n: int) -> None:
    folder, _ = stores(n)
    store = ResultsFile(results_file(folder, PROFILE, METHOD, SYSTEM, SPLIT))
    scan = pedantic(store.scan, rounds=SCAN_ROUNDS[n], warmup_rounds=int(n < 10**5))
    assert len(scan.records) == n and not scan.problems
    report.per(n, "record")


@pytest.mark.benchmark(group="store")
def test_load_records(pedantic, report, stores) -> None:
    n = 10**4
    folder, _ = stores(n)
    records = pedantic(lambda: load_records(folder, PROFILE), rounds=SCAN_ROUNDS[n], warmup_rounds=1)
    assert len(records) == n
    report.per(n, "record")
