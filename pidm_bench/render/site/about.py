"""The index's closing sections: the downloads (the per-trial records as CSV, written here,
and as the JSONL they were read from, linked from each method's page where the results lie
inside the site's folder; the per-condition statistics, ``site.json`` and the
script that made the run), the run's provenance (when it ran, from which commit, on what
machine: from the records), the paper and the code, and how to cite the benchmark (the same
as ``CITATION.cff`` at the repository's root).

The paper's source names no arXiv id or DOI, only the repository of its code: the page
says so rather than invent a link.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pandas as pd

from pidm_bench.render.formats import SITE_DATA
from pidm_bench.render.site.inputs import SiteInputs, slug
from pidm_bench.render.site.page import Link, Links, Pre, Section, Text

TRIALS_CSV = "trials.csv"
REPRODUCE = "reproduce.sh"
STATS_CSV = "leaderboard_stats.csv"
PAPER_TITLE = (
    "PIDM-DP: Physics-Informed Diffusion with Dormand-Prince Integration for Chaotic System "
    "Identification and State Reconstruction across Multiple Dynamical Regimes"
)
PAPER_AUTHOR = "Shailendra Dabral"
PAPER_CODE = "https://github.com/Tabahikayamat/Chaos-PIDM-five-system-with-RK45"
CITATION = """@software{pidm_bench,
  title   = {pidm-bench: a benchmark for reconstructing chaotic trajectories and identifying
             their parameters from sparse, noisy observations},
  author  = {{pidm-bench contributors}},
  version = {%(version)s},
  note    = {commit %(commit)s; see CITATION.cff}
}"""


def write_trials_csv(inputs: SiteInputs) -> Path:
    """Every trial's latest record, one row each, the columns of the records' flat frame
    (metrics ``m.*``, timing ``t.*``, diagnostics ``d.*``)."""
    path = inputs.out_dir / TRIALS_CSV
    frame = inputs.frame
    plain = [c for c in frame.columns if frame[c].map(lambda v: isinstance(v, (dict, list))).sum() == 0]
    frame[plain].sort_values(["method", "system", "split", "trial"]).to_csv(path, index=False)
    return path


def records_links(inputs: SiteInputs, method: str) -> list[Link]:
    """The JSONL records of ``method``, one link per file, where the results folder lies
    inside the site's (the official leaderboard keeps them in leaderboard/results); none
    otherwise (links would leave the site)."""
    folder = Path(inputs.results_dir) / inputs.profile / slug(method)
    out = Path(inputs.out_dir).resolve()
    if not folder.is_dir() or not folder.resolve().is_relative_to(out):
        return []
    return [
        Link(Path(os.path.relpath(path.resolve(), out)).as_posix(), path.name)
        for path in sorted(folder.glob("*.jsonl"))
        if "@" not in path.name  # the observation grid's files, which the grid page reads
    ]


def downloads(inputs: SiteInputs) -> Section:
    """The site's data files, linked where they exist."""
    out = inputs.out_dir
    links = [Link(TRIALS_CSV, TRIALS_CSV, "every trial's latest record, one row each (CSV)")]
    if (out / STATS_CSV).is_file():
        links.append(Link(STATS_CSV, STATS_CSV, "the statistics of every method and condition (CSV)"))
    links.append(Link(SITE_DATA, SITE_DATA, "this page's content as data (JSON)"))
    if (out / REPRODUCE).is_file():
        links.append(Link(REPRODUCE, REPRODUCE, "the script that made this run"))
    blocks: list = [Links(links)]
    if any(records_links(inputs, m) for m in inputs.methods):
        blocks.append(Text("The per-trial records as read (JSONL, one line per attempt), by method:"))
        blocks.append(Links([Link(f"methods/{slug(m)}.html#records", m) for m in inputs.methods]))
    else:
        where = Path(inputs.results_dir) / inputs.profile
        blocks.append(
            Text(f"The per-trial records (JSONL) were read from {where}, outside this site's folder.")
        )
    return Section("downloads", "Downloads", blocks)


def provenance(records: list[dict]) -> dict[str, str]:
    """When the records were made (first and last finished trial), from which commit(s) and
    tree, the suite's version: what the page and the citation name."""
    prov = [r.get("provenance") or {} for r in records]
    commits = Counter(str(p.get("git_commit") or "unknown") for p in prov)
    times = pd.to_datetime(pd.Series([r.get("finished_at") for r in records]), errors="coerce", utc=True)
    clean = all(p.get("tree_clean") for p in prov) if prov else False
    versions = sorted({str(p.get("suite_version")) for p in prov if p.get("suite_version")})
    return {
        "commit": commits.most_common(1)[0][0] if commits else "unknown",
        "commits": str(len(commits)),
        "first": times.min().strftime("%Y-%m-%d %H:%M UTC") if times.notna().any() else "unknown",
        "last": times.max().strftime("%Y-%m-%d %H:%M UTC") if times.notna().any() else "unknown",
        "clean": "yes" if clean else "no",
        "version": ", ".join(versions) or "unknown",
    }


def about(inputs: SiteInputs) -> list[Section]:
    """The run's provenance, the paper and the code, and the citation."""
    p = provenance(list(inputs.records))
    more = f" (and {int(p['commits']) - 1} other commits)" if int(p["commits"]) > 1 else ""
    run = (
        f"This run: {len(inputs.records)} trial records made between {p['first']} and {p['last']}, from "
        f"commit {p['commit']}{more} of pidm-bench {p['version']}; every record from a clean tree: "
        f"{p['clean']}. Each record's provenance (libraries, machine, device) is in the JSONL."
    )
    paper = (
        f"The paper: {PAPER_AUTHOR}, \u201c{PAPER_TITLE}\u201d. Its source gives no arXiv id or DOI to link; "
        "it names the repository of its code:"
    )
    return [
        Section("provenance", "Provenance", [Text(run)]),
        Section(
            "paper",
            "The paper and the code",
            [
                Text(paper),
                Links([Link(PAPER_CODE, "the paper's code (GitHub)")]),
                Text(
                    "The benchmark's code is this repository (pidm-bench; no public URL is recorded in its "
                    "metadata); the commit above is the one the records name."
                ),
            ],
        ),
        Section(
            "cite",
            "How to cite",
            [
                Text("Cite the benchmark (CITATION.cff at the repository's root says the same):"),
                Pre(CITATION % {"version": p["version"], "commit": p["commit"]}),
            ],
        ),
    ]
