"""The per-trial CPU-time caps of a tuning study and the epoch monitor that enforces them.

Costs are CPU seconds of the trial's own process (``time.process_time``, torch on one
thread), so a study's numbers do not depend on what else runs on the machine. A cap is
enforced twice: ``cpu_limit`` arms the process's profiling timer (SIGPROF fires once the
process has used the allowance) and raises ``OverCap`` wherever the work then is, so no
trial runs past its cap; and ``EpochMonitor`` stops a training run as soon as its
projected CPU time (the time so far plus the mean epoch after the first, times the epochs
left) passes the cap, so a configuration that cannot fit is given up after two epochs
rather than after the whole allowance.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import optuna

# the caps of the cpu profile (docs/tuning.md): training and reconstruction on one core
FIT_CAP_CPU_S = 300.0
RECONSTRUCT_CAP_CPU_S = 2.0  # per trajectory


class OverCap(BaseException):
    """A trial's ``phase`` ('fit' or 'reconstruct') passed its CPU-time cap (or, for 'fit',
    was projected to). A BaseException, like KeyboardInterrupt, so that a method's own
    ``except Exception`` fallback (PIDM-DP's guidance) cannot swallow it."""

    def __init__(self, phase: str, cap: float, projected: float | None = None) -> None:
        self.phase, self.cap, self.projected = phase, cap, projected
        detail = f"projected {projected:.0f} CPU-s" if projected is not None else "reached"
        super().__init__(f"{phase} over its cap of {cap:g} CPU-s ({detail})")

    @property
    def excess(self) -> float:
        """How far over the cap, as a share of it: projected / cap - 1 where the cost was
        projected; 1 where the work was stopped at the cap, its full cost unknown."""
        return 1.0 if self.projected is None else self.projected / self.cap - 1.0


@contextmanager
def cpu_limit(seconds: float, phase: str) -> Iterator[None]:
    """Raise ``OverCap(phase)`` in the main thread once the process has used ``seconds``
    more CPU time inside this block (ITIMER_PROF counts user and system time of all threads)."""

    def expire(signum: int, frame: object) -> None:
        raise OverCap(phase, seconds)

    previous = signal.signal(signal.SIGPROF, expire)
    signal.setitimer(signal.ITIMER_PROF, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0.0)
        signal.signal(signal.SIGPROF, previous)


class EpochMonitor:
    """``TrainingData.monitor`` of a tuning trial: after each epoch it records the validation
    loss, stops the trial if its projected training CPU time passes ``cap`` (``OverCap``),
    and reports the loss to the optuna trial, whose pruner may stop it (``TrialPruned``).

    ``start`` is the process CPU time at which the fit began; ``epochs`` the configured
    epoch count (None: no projection)."""

    def __init__(self, trial: optuna.Trial, epochs: int | None, cap: float, start: float) -> None:
        self.trial, self.epochs, self.cap, self.start = trial, epochs, cap, start
        self.val_losses: list[float] = []
        self._first_epoch_end: float | None = None

    def __call__(self, epoch: int, val_loss: float) -> None:
        import optuna

        now = time.process_time() - self.start
        self.val_losses.append(float(val_loss))
        if self._first_epoch_end is None:
            self._first_epoch_end = now
        elif self.epochs is not None:  # the first epoch carries the warm-up, so it is left out
            per_epoch = (now - self._first_epoch_end) / epoch
            projected = now + per_epoch * (self.epochs - epoch - 1)
            if projected > self.cap:
                raise OverCap("fit", self.cap, projected)
        self.trial.report(float(val_loss), epoch)
        if self.trial.should_prune():
            raise optuna.TrialPruned(f"validation loss {val_loss:.4g} behind the median at epoch {epoch}")
