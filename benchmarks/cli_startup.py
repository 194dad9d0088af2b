"""How long a newcomer waits for ``sayhi --version`` / ``--help``: wall time of the real script.

Each run is a fresh process (the installed ``sayhi`` beside this Python), so
the figure includes the interpreter's start and every import the CLI makes at
module level. The baseline, run alternately in the same process, is the bare
interpreter (``python -c pass``); the ratio is sayhi over it. ``--src`` runs
the script against another source tree on ``PYTHONPATH`` (e.g. an exported
older commit, ``git archive <rev> src | tar -x -C /tmp/old``) for a
before/after figure on the same machine.

    python benchmarks/cli_startup.py --runs 10 --args --version
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _wall(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def _line(name: str, times: list[float]) -> str:
    p99 = statistics.quantiles(times, n=100, method="inclusive")[98] if len(times) > 1 else times[0]
    return f"{name:>14}: median {statistics.median(times):.3f} s  p99 {p99:.3f} s  (n={len(times)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--args", nargs="+", default=["--version"])
    ap.add_argument("--src", type=Path, help="Another source tree to compare (PYTHONPATH).")
    opts = ap.parse_args()
    script = [str(Path(sys.executable).parent / "sayhi"), *opts.args]
    cases = {"python -c pass": ([sys.executable, "-c", "pass"], dict(os.environ)),
             "sayhi": (script, dict(os.environ))}  # fmt: skip
    if opts.src:
        cases["sayhi (--src)"] = (script, {**os.environ, "PYTHONPATH": str(opts.src)})
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(opts.runs):
        for name, (cmd, env) in cases.items():
            times[name].append(_wall(cmd, env))
    print(f"sayhi {' '.join(opts.args)}: wall time of a fresh process")
    for name, t in times.items():
        print(_line(name, t))
    base = statistics.median(times["python -c pass"])
    for name in list(cases)[1:]:
        ratio = statistics.median(times[name]) / base
        print(f"ratio {name} / python -c pass (median): {ratio:.1f}")


if __name__ == "__main__":
    main()
