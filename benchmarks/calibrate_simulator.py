"""How hard is the simulated default dataset? The paper's SVC on each frame, per separation.

The simulator's difficulty knob (``--separation``) is set so that the paper's
pipeline lands within +-5 points of the paper's 73.6 % and ``listen`` is the
harder class (paper: recall 45 % listen, 72 % speak). The timing classifier
scores about what the SVC scores on each frame (see README), so this script
fits the paper's SVC (C=1, gamma='scale', balanced) on every ``--step``-th
training frame and prints test accuracy and recall per class, for a few
separations and seeds (all on SIMULATED data). The test split is the
paper's 22 interactions, so the recall pattern swings with the seed: check
several (docs/simulator.md, "Calibration", has the figures of
``--step 6 --seeds 0 1``).

    python benchmarks/calibrate_simulator.py --separation 0.6 0.8 1.0 --seeds 0 1
    python benchmarks/calibrate_simulator.py --step 6 --seeds 0 1 --read-share 0.25 0.7 0.05
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from sayhi.errors import SayhiError
from sayhi.evaluate import confusion, report_from_confusion
from sayhi.models import make_action_classifier
from sayhi.simulate import Behaviour, SimulationOptions, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--separation", type=float, nargs="+", default=[Behaviour().separation])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--step", type=int, default=3)
    ap.add_argument("--tell-share", type=float, default=Behaviour().tell_share)
    ap.add_argument(
        "--read-share",
        type=float,
        nargs=3,
        default=Behaviour().read_share,
        metavar=("ALL", "WAITERS", "OPENERS"),
        help="Behaviour.read_share: visitors reading the robot's tablet (off: 0 0 0)",
    )
    args = ap.parse_args()
    print("separation seed accuracy macro_f1 recall_listen recall_speak recall_wait (simulated)")
    for sep in args.separation:
        for seed in args.seeds:
            b = replace(
                Behaviour(),
                separation=sep,
                tell_share=args.tell_share,
                read_share=tuple(args.read_share),
            )
            inters = list(simulate(SimulationOptions(seed=seed, behaviour=b)))
            train = [i for i in inters if i.meta["split"] == "train"]
            test = [i for i in inters if i.meta["split"] == "test"]
            X = np.concatenate([i.features for i in train])[:: args.step]
            y = np.concatenate([i.labels for i in train])[:: args.step]
            model = make_action_classifier("svc", "all").fit(X, y)
            yt = np.concatenate([i.labels for i in test])
            pred = model.predict(np.concatenate([i.features for i in test]))
            rep = report_from_confusion(confusion(yt, pred))
            print(
                f"{sep:10.2f} {seed:4d} {rep.accuracy:8.3f} {rep.macro_f1:8.3f} "
                f"{rep.recall[0]:13.3f} {rep.recall[1]:12.3f} {rep.recall[2]:11.3f}",
                flush=True,
            )


if __name__ == "__main__":
    try:
        main()
    except SayhiError as exc:  # a bad option: one line, no traceback
        raise SystemExit(f"error: {exc}") from None
