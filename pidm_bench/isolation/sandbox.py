"""The sandbox of ``--sandbox``: the method worker under bubblewrap (``bwrap``, Debian
package ``bubblewrap``), holding as root as it does as a user.

The worker runs with every capability dropped, in new user, mount, pid, ipc, uts, net and
(where the kernel has them) cgroup namespaces, in a session of its own, and may not create
further user namespaces (where it could regain capabilities). Its filesystem is an
allow-list, not the host's: the system's programs and libraries (/usr and its links), a few
files of /etc, the folders the caller names readable (the interpreter, its import folders,
the package) and writable (the model cache), private tmpfs for /tmp, /dev/shm, /run and
/var/run. Inside what is bound, every held-out path (frozen test files, derived test sets,
cached test trajectories, results, the repository's history) and every other copy of the
frozen files (a ``datasets`` folder holding the manifest, such as ``build/lib/...``) is
covered by an empty folder or file.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from functools import cache
from pathlib import Path

from pidm_bench.core.errors import BenchError
from pidm_bench.data.manifest import MANIFEST_NAME

INSTALL_HINT = "install bubblewrap (Debian/Ubuntu: apt-get install bubblewrap) or run without --sandbox"
# the system's programs and libraries: folders bound read-only, links (merged /usr) recreated
SYSTEM_PATHS = ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32", "/sys")
# what of /etc a Python worker reads: the loader's cache, users and groups, the time zone,
# the alternatives' links (the targets of some /usr/bin programs); no secrets, no hosts
ETC_FILES = (
    "ld.so.cache",
    "ld.so.conf",
    "ld.so.conf.d",
    "passwd",
    "group",
    "nsswitch.conf",
    "localtime",
    "timezone",
    "alternatives",
    "os-release",
)
PRIVATE_TMPFS = ("/tmp", "/dev/shm", "/run", "/var/run")
# namespaces and privileges: every capability dropped, in a user namespace even as root
ISOLATION_ARGS = (
    "--unshare-user",
    "--unshare-pid",
    "--unshare-ipc",
    "--unshare-uts",
    "--unshare-net",
    "--unshare-cgroup-try",
    "--disable-userns",
    "--cap-drop",
    "ALL",
    "--die-with-parent",
    "--new-session",
)
# how deep below a bound folder a copy of the frozen files is looked for
# (site-packages/pidm_bench/datasets below a prefix is 5 levels down)
COPY_SEARCH_DEPTH = 6


@cache
def probe() -> tuple[bool, str]:
    """Whether bubblewrap runs here with the sandbox's namespaces, and if not, why (one line)."""
    exe = shutil.which("bwrap")
    if exe is None:
        return False, f"bwrap is not installed; {INSTALL_HINT}"
    try:
        proc = subprocess.run(
            [exe, *_system_binds(), "--dev", "/dev", "--proc", "/proc", *ISOLATION_ARGS, "true"],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        return False, f"bwrap does not start ({exc}); {INSTALL_HINT}"
    if proc.returncode != 0:
        why = (proc.stderr.strip().splitlines() or ["no message"])[-1]
        return False, f"bwrap cannot create namespaces here ({why}); run without --sandbox"
    return True, exe


def require() -> str:
    """The path of a working bwrap, or a one-line error naming the fix."""
    ok, detail = probe()
    if not ok:
        raise BenchError(f"--sandbox: {detail}")
    return detail


def _system_binds() -> list[str]:
    args: list[str] = []
    for name in SYSTEM_PATHS:
        path = Path(name)
        if path.is_symlink():
            args += ["--symlink", os.readlink(path), name]
        elif path.is_dir():
            args += ["--ro-bind", name, name]
    for name in ETC_FILES:
        if os.path.lexists(f"/etc/{name}"):
            args += ["--ro-bind", f"/etc/{name}", f"/etc/{name}"]
    return args


@cache
def frozen_copies(roots: tuple[Path, ...]) -> list[Path]:
    """Every ``datasets`` folder holding a manifest within ``COPY_SEARCH_DEPTH`` levels of
    ``roots``: copies of the frozen files (a wheel's ``build/lib``, an installed package).
    Looked for once per process and set of roots (a run starts a worker per condition, and
    a large import folder takes a while to walk)."""
    found: dict[Path, None] = {}
    for root in roots:
        base = len(root.parts)
        for folder, dirs, files in os.walk(root):
            here = Path(folder)
            if len(here.parts) - base >= COPY_SEARCH_DEPTH:
                dirs.clear()
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            if here.name == "datasets" and MANIFEST_NAME in files:
                found.setdefault(here, None)
    return list(found)


def _outermost(paths: list[Path]) -> list[Path]:
    """``paths`` without those inside another one (binding both would shadow nothing, but
    walking both would search twice)."""
    resolved = sorted({p.resolve() for p in paths if p.exists()}, key=lambda p: len(p.parts))
    kept: list[Path] = []
    for path in resolved:
        if not any(k == path or k in path.parents for k in kept):
            kept.append(path)
    return kept


def wrap(
    argv: list[str],
    *,
    hidden: list[Path],
    writable: list[Path],
    readable: list[Path],
    gpu: bool = False,
    cwd: Path | None = None,
    tmp_mb: int | None = None,
) -> list[str]:
    """``argv`` under bubblewrap. ``readable`` folders are bound read-only, then ``writable``
    ones read-write (so a cache inside a readable checkout stays writable), and every
    existing ``hidden`` path and every copy of the frozen files inside them is covered last
    (so a hidden folder inside the cache or the checkout stays hidden). The worker starts in
    ``cwd`` (default: this process's) where that is bound and not covered, else in /. Its
    private tmpfs folders hold at most ``tmp_mb`` each (None: the kernel's default, half of
    the memory)."""
    cmd = [require(), *_system_binds()]
    cmd += ["--dev-bind", "/dev", "/dev"] if gpu else ["--dev", "/dev"]
    cmd += ["--proc", "/proc"]
    size = [] if tmp_mb is None else ["--size", str(tmp_mb * 1024 * 1024)]
    for name in PRIVATE_TMPFS:
        cmd += [*size, "--tmpfs", name]
    for path in _outermost(readable):
        cmd += ["--ro-bind", str(path), str(path)]
    for path in writable:
        path.mkdir(parents=True, exist_ok=True)
        cmd += ["--bind", str(path), str(path)]
    covered = [*hidden, *frozen_copies(tuple(_outermost([*readable, *writable])))]
    for path in covered:
        if path.is_dir():
            cmd += ["--tmpfs", str(path)]
        elif path.exists():
            cmd += ["--ro-bind", "/dev/null", str(path)]
    here = (cwd or Path.cwd()).resolve()
    bound = _outermost([*readable, *writable])
    inside_bound = any(here == b or b in here.parents for b in bound)
    inside_covered = any(here == h.resolve() or h.resolve() in here.parents for h in covered)
    cmd += [*ISOLATION_ARGS, "--setenv", "HOME", "/tmp"]
    cmd += ["--chdir", str(here) if inside_bound and not inside_covered else "/"]
    return cmd + argv
