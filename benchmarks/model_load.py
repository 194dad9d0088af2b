"""Benchmark what checking a shared model costs: loading an action classifier with and without.

Fits the paper's SVC (all 1,714 features) on random rows in the schema
(``--rows``; the number of support vectors, hence the file size, grows with
it), saves it with skops, then alternately, ``--repeat`` times in one
process:

- baseline: ``skops.io.load`` trusting what the file asks for (sayhi's old
  rule, unsafe);
- sayhi: ``load_action_classifier`` (audit of every node and array header,
  skops build with the exact list, content checks);
- the sha256 of the file (what ``read_manifest`` adds per file).

Run from the repository root::

    PYTHONPATH=src python benchmarks/model_load.py [--rows 2000] [--repeat 7]

Prints median and p99 in ms and the ratio of sayhi's load to the baseline.
"""

from __future__ import annotations

import argparse
import hashlib
import tempfile
import time
from pathlib import Path

import numpy as np


def _stats(times: list[float]) -> tuple[float, float]:
    ms = np.asarray(times) * 1000
    return float(np.median(ms)), float(np.percentile(ms, 99))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    import skops.io as sio

    from sayhi.models import load_action_classifier, make_action_classifier, save_action_classifier
    from sayhi.schema import LABELS, N_FEATURES

    rng = np.random.default_rng(0)
    X = rng.random((args.rows, N_FEATURES), dtype=np.float32)
    y = np.asarray(LABELS, dtype=object)[rng.integers(0, 3, args.rows)]
    model = make_action_classifier("svc").fit(X, y)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "action.skops"
        save_action_classifier(model, path)
        size = path.stat().st_size
        times: dict[str, list[float]] = {"baseline": [], "sayhi": [], "sha256": []}
        for _ in range(args.repeat):
            t = time.perf_counter()
            sio.load(path, trusted=sio.get_untrusted_types(file=path))
            times["baseline"].append(time.perf_counter() - t)
            t = time.perf_counter()
            load_action_classifier(path)
            times["sayhi"].append(time.perf_counter() - t)
            t = time.perf_counter()
            with open(path, "rb") as fh:
                hashlib.file_digest(fh, "sha256")
            times["sha256"].append(time.perf_counter() - t)
    n_sv = len(model[-1].support_vectors_)
    print(f"SVC with {n_sv} support vectors, action.skops {size / 1e6:.1f} MB, "
          f"{args.repeat} repeats (random rows, not real data)")  # fmt: skip
    base = _stats(times["baseline"])[0]
    for name, values in times.items():
        med, p99 = _stats(values)
        print(f"{name:9} median {med:8.1f} ms  p99 {p99:8.1f} ms  ratio {med / base:5.2f}")


if __name__ == "__main__":
    main()
