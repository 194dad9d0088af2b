"""How long choose_greeting takes for a visitor's first words, beside the keyword baseline.

Usage::

    PYTHONPATH=src python benchmarks/greeting_latency.py [--repeat N]

Times ``choose_greeting(text, now)`` with the shipped model over the test split
of the shipped greeting utterances (each utterance ``--repeat`` times), and the
keyword baseline on the same utterances in the same process; prints the load
time of the model, median and p99 in ms, and the ratio of the medians.
"""

from __future__ import annotations

import argparse
import datetime
import time

import numpy as np

from sayhi.models import choose_greeting, load_greeting_classifier
from sayhi.models._greeting_data import keyword_greeting, read_greeting_examples


def timed(fn, texts, repeat: int) -> np.ndarray:
    out = []
    for _ in range(repeat):
        for text in texts:
            start = time.perf_counter()
            fn(text)
            out.append(time.perf_counter() - start)
    return np.asarray(out) * 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    start = time.perf_counter()
    classifier = load_greeting_classifier()
    load_ms = (time.perf_counter() - start) * 1000.0
    texts = [e.text for e in read_greeting_examples() if e.split == "test"]
    now = datetime.datetime(2026, 5, 4, 14, 0)
    model = timed(lambda t: choose_greeting(t, now, "de-DE", classifier), texts, args.repeat)
    baseline = timed(keyword_greeting, texts, args.repeat)
    print(f"model load (JSON -> scikit-learn): {load_ms:.0f} ms, once per process")
    print(f"{len(model)} calls on {len(texts)} test utterances")
    for name, ms in (("choose_greeting", model), ("keyword baseline", baseline)):
        print(f"  {name:>16}: median {np.median(ms):.3f} ms, p99 {np.percentile(ms, 99):.3f} ms")
    print(f"  ratio of medians: {np.median(model) / np.median(baseline):.0f}x the baseline")


if __name__ == "__main__":
    main()
