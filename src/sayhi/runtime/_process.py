"""Process-wide settings of a station: the thread counts it runs with, and SIGPROF.

Threads: torch, OpenMP and BLAS start as many threads as there are cores; on a
station that also decodes and extracts, they fight over the cores and the
frame's p99 grows (the paper's pipeline took 34 / 118 ms per frame, median /
p99, against 2.2 / 7.4 ms with one thread). :func:`limit_threads` sets them all.

SIGPROF: MediaPipe (0.10 / 1.2's ``libmediapipe.so``) arms per-thread CPU
timers that raise SIGPROF (``/proc/<pid>/timers``: signal 27, one per
MediaPipe thread) and sets SIGPROF to *ignored* in the kernel, behind
Python's back: ``signal.getsignal(SIGPROF)`` still answers ``SIG_DFL``. Code
that saves and restores signal handlers through Python then sets SIGPROF back
to its default action, which ends the process at the next tick of a timer.
PyTorch Lightning's trainer does exactly that for every signal at the end of
each ``fit`` / ``predict`` (``_SignalConnector.teardown``): MediaPipe, then
darts training, then MediaPipe again was killed by SIGPROF (exit 155).
:func:`ignore_sigprof` makes the ignoring Python's own, so such a restore
keeps it.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from dataclasses import dataclass

from sayhi.errors import ConfigError

__all__ = ["ThreadSettings", "check_threads", "ignore_sigprof", "limit_threads"]

#: Read by OpenMP / BLAS libraries loaded after :func:`limit_threads` ran.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

_interop: list[int] = []  # torch's inter-op threads can be set once per process


@dataclass(frozen=True)
class ThreadSettings:
    """The thread counts a station runs with (None: that library is not loaded)."""

    threads: int
    torch_intra: int | None
    torch_interop: int | None
    pools: tuple[tuple[str, int], ...]  # threadpoolctl: (openblas / openmp / ..., threads)
    opencv: int | None

    def notice(self) -> str:
        """One line for the operator."""
        torch = ("torch not loaded" if self.torch_intra is None
                 else f"torch {self.torch_intra} (inter-op {self.torch_interop})")  # fmt: skip
        pools = ", ".join(f"{name} {n}" for name, n in self.pools) or "no BLAS/OpenMP loaded"
        cv = "" if self.opencv is None else f", OpenCV {self.opencv}"
        return f"threads: {self.threads} ({torch}, {pools}{cv}); change with --threads N"


def limit_threads(n: int) -> ThreadSettings:
    """Run torch (intra- and inter-op), OpenMP, BLAS and OpenCV with ``n`` threads each.

    Libraries already loaded are set now (torch, threadpoolctl's BLAS and
    OpenMP pools, OpenCV); ``OMP_NUM_THREADS`` and the BLAS variables are set
    for those loaded later. Call it again after loading the models. torch's
    inter-op threads can be set only once in a process: later calls keep them.

    Raises
    ------
    ConfigError
        If ``n`` is not a positive integer.
    """
    check_threads(n)
    for var in THREAD_VARS:
        os.environ[var] = str(n)
    intra, interop = _torch_threads(n)
    return ThreadSettings(n, intra, interop, _pools(n), _opencv(n))


def check_threads(n) -> None:
    """Raise :class:`ConfigError` unless ``n`` is a positive integer."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"--threads must be a positive integer, got {n!r}")


def _torch_threads(n: int) -> tuple[int | None, int | None]:
    torch = sys.modules.get("torch")
    if torch is None:
        return None, None
    torch.set_num_threads(n)
    if not _interop:
        try:
            torch.set_num_interop_threads(n)
        except RuntimeError:  # parallel work has started: torch keeps what it has
            pass
        _interop.append(n)
    return torch.get_num_threads(), torch.get_num_interop_threads()


def _pools(n: int) -> tuple[tuple[str, int], ...]:
    try:
        from threadpoolctl import threadpool_info, threadpool_limits
    except ImportError:
        return ()
    threadpool_limits(limits=n)  # stays in force: not used as a context manager
    pools: dict[str, set[int]] = {}
    for pool in threadpool_info():  # numpy's, scipy's, torch's ... each its own copy
        pools.setdefault(pool["internal_api"], set()).add(pool["num_threads"])
    return tuple((api, n) for api, counts in sorted(pools.items()) for n in sorted(counts))


def _opencv(n: int) -> int | None:
    cv2 = sys.modules.get("cv2")
    if cv2 is None:
        return None
    cv2.setNumThreads(n)
    return cv2.getNumThreads()


def ignore_sigprof() -> bool:
    """Ignore SIGPROF through Python (see the module docstring); False off the main thread.

    MediaPipe ignores it natively already; here Python's record of the
    handler says so too, so a library that restores handlers from
    ``signal.getsignal`` (Lightning) keeps it ignored instead of resetting it
    to the default action, which kills the process.
    """
    if not hasattr(signal, "SIGPROF") or threading.current_thread() is not threading.main_thread():
        return False
    signal.signal(signal.SIGPROF, signal.SIG_IGN)
    return True
