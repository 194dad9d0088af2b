"""Per-frame decision latency of sayhi's policy beside the paper's pipeline, on ONE core.

Loads two model folders with ``sayhi.timing.load_policy`` (the demo writes
both: ``sayhi-demo/policy`` and ``sayhi-demo/model``), streams the frames of
the test interactions of a dataset through ``step()`` one at a time (a fresh
``reset()`` per interaction, as live), and prints median and p99 per
decision for each, and the ratio. The process pins itself to ONE core
(``--core``, default the last core it may run on) before numpy loads;
single-threaded BLAS/OpenMP, torch one thread. ``--pace-ms`` sleeps that
long between frames (a live loop waits for the next frame; 0: back to
back). Beside the wall-clock times it prints each decision's CPU time
(``time.thread_time``): on a shared core the wall-clock p99 holds the
other jobs' turns, the CPU time only this process's work. Measured on
simulated data when the dataset is simulated.

    .venv/bin/python benchmarks/policy_latency.py --policy sayhi-demo/policy \\
        --baseline sayhi-demo/model --dataset sayhi-demo/dataset-201-seed0
"""

from __future__ import annotations

import os


def _pin() -> int:
    """Pin this process to one core (``--core N`` or the last allowed one) before numpy loads."""
    import argparse

    core = argparse.ArgumentParser(add_help=False)
    core.add_argument("--core", type=int)
    chosen = core.parse_known_args()[0].core
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1] if chosen is None else chosen})
    return next(iter(os.sched_getaffinity(0)))


CORE = _pin()
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def _latencies(policy, interactions, frames: int, pace_s: float = 0.0) -> np.ndarray:
    """(wall, CPU) milliseconds (2, n) per ``step``; CPU time leaves out other jobs' turns."""
    out = []
    for inter in interactions:
        policy.reset()
        for row in inter.features:
            t0, c0 = time.perf_counter(), time.thread_time()
            policy.step(row)
            out.append((time.perf_counter() - t0, time.thread_time() - c0))
            if pace_s:
                time.sleep(pace_s)
            if len(out) >= frames:
                return np.array(out).T * 1e3
    return np.array(out).T * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True, help="sayhi policy folder")
    ap.add_argument("--baseline", required=True, help="paper's timing model folder")
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--core", type=int, help="the core to pin to (default: the last allowed)")
    ap.add_argument("--pace-ms", type=float, default=0.0, help="sleep between frames")
    args = ap.parse_args()

    import torch

    from sayhi.data import open_dataset
    from sayhi.timing import load_policy

    torch.set_num_threads(1)
    test = list(open_dataset(args.dataset).interactions("test"))
    print(
        f"pinned to core {CORE} (affinity {sorted(os.sched_getaffinity(0))}), "
        f"pace {args.pace_ms:g} ms"
    )
    results = {}
    for name, folder in (("sayhi policy", args.policy), ("paper's pipeline", args.baseline)):
        pol = load_policy(folder)
        _latencies(pol, test[:1], 50)  # warm-up
        ms, cpu = _latencies(pol, test, args.frames, args.pace_ms / 1e3)
        results[name] = ms
        print(
            f"{name:18s} {len(ms)} frames: median {np.median(ms):.3f} ms, "
            f"p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms "
            f"(CPU time: median {np.median(cpu):.3f} ms, p99 {np.percentile(cpu, 99):.3f} ms)"
        )
    a, b = results["sayhi policy"], results["paper's pipeline"]
    print(
        f"ratio (paper's pipeline / sayhi policy): median {np.median(b) / np.median(a):.1f}x, "
        f"p99 {np.percentile(b, 99) / np.percentile(a, 99):.1f}x"
    )


if __name__ == "__main__":
    main()
