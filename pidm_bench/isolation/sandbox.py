"""The sandbox of ``--sandbox``: the method worker under bubblewrap (``bwrap``, Debian
package ``bubblewrap``), with no network, no view of other processes, a private /tmp, the
whole filesystem read-only except the model and training-data cache, and every held-out
path (frozen test files, derived test sets, cached test trajectories, results, the
repository's history) replaced by an empty folder or file.
"""

from __future__ import annotations

import shutil
import subprocess
from functools import cache
from pathlib import Path

from pidm_bench.core.errors import BenchError

INSTALL_HINT = "install bubblewrap (Debian/Ubuntu: apt-get install bubblewrap) or run without --sandbox"


@cache
def probe() -> tuple[bool, str]:
    """Whether bubblewrap runs here, and if not, why (one line)."""
    exe = shutil.which("bwrap")
    if exe is None:
        return False, f"bwrap is not installed; {INSTALL_HINT}"
    try:
        proc = subprocess.run(
            [exe, "--ro-bind", "/", "/", "--dev", "/dev", "--proc", "/proc", "--unshare-all", "true"],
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


def wrap(
    argv: list[str],
    hidden: list[Path],
    writable: list[Path],
    readable: list[Path],
    gpu: bool = False,
    cwd: Path | None = None,
) -> list[str]:
    """``argv`` under bubblewrap. ``readable`` folders are bound read-only on top of the
    private /tmp, then ``writable`` ones read-write (so a cache inside a readable checkout
    stays writable), and every existing ``hidden`` path is covered last (so a hidden folder
    inside the cache or the checkout stays hidden)."""
    cmd = [require(), "--ro-bind", "/", "/"]
    cmd += ["--dev-bind", "/dev", "/dev"] if gpu else ["--dev", "/dev"]
    cmd += ["--proc", "/proc", "--tmpfs", "/tmp"]
    for path in readable:
        cmd += ["--ro-bind", str(path), str(path)]
    for path in writable:
        path.mkdir(parents=True, exist_ok=True)
        cmd += ["--bind", str(path), str(path)]
    for path in hidden:
        if path.is_dir():
            cmd += ["--tmpfs", str(path)]
        elif path.exists():
            cmd += ["--ro-bind", "/dev/null", str(path)]
    here = (cwd or Path.cwd()).resolve()
    inside_hidden = any(here == h.resolve() or h.resolve() in here.parents for h in hidden)
    cmd += ["--unshare-all", "--die-with-parent", "--new-session"]
    cmd += ["--chdir", "/" if inside_hidden else str(here)]
    return cmd + argv
