"""One thread for BLAS / OpenMP and torch: the same figures on every machine and run.

The paper's pipeline scores frames through a float32 BLAS product (the SVC's
kernel, :class:`~sayhi.models._fast_svc.CompiledSVC`); its last bits depend
on how many threads BLAS splits it over (measured: the same pipeline's
scores differ bit for bit between 1 and 2 threads, identical across runs
with the same count). A frame near a tie then flips its argmax, and a
visitor's greeting with it. The most likely cause of the paper's
pipeline's collisions reading 97.1 % in one `sayhi demo` run (2026-12-13)
and 98.1 % in a later one (2026-12-17): the pipeline's code did not change
between them and sayhi's policy's figures were identical to the last
digit. Evaluation runs inside :func:`single_threaded`.
"""

from __future__ import annotations

import contextlib

__all__ = ["single_threaded"]


def single_threaded() -> contextlib.ExitStack:
    """A context holding BLAS / OpenMP (threadpoolctl) and torch (if installed) to one thread."""
    from threadpoolctl import threadpool_limits

    stack = contextlib.ExitStack()
    stack.enter_context(threadpool_limits(1))
    try:
        import torch
    except ImportError:
        return stack
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    stack.callback(torch.set_num_threads, before)
    return stack
