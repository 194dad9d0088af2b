"""The live robot acts on what the evaluation scores: the policy's own decision, as deployed."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from sayhi.cli import main
from sayhi.data import open_dataset
from sayhi.evaluate import policy_runs
from sayhi.runtime import StationOptions, constant_greeter
from sayhi.runtime._launch import LIVE_SMOOTHING, LaunchOptions, build_loop
from sayhi.schema import N_FEATURES
from sayhi.timing import Smoothing, load_policy


class _Interaction:
    def __init__(self, interaction_id, features):
        self.interaction_id, self.features = interaction_id, features


def _log(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]


def _first(actions, action="speak"):
    actions = list(actions)
    return actions.index(action) if action in actions else None


def test_a_replayed_window_policy_greets_at_the_frame_the_evaluation_scores(
    sim_dataset, window_policy, tmp_path, capsys
):
    # nobody speaks; a listen timeout of 1 s that would greet long before the 3 s deadline;
    # --min-dwell, which is the paper's pipeline's, is ignored with a notice
    script = tmp_path / "silent.txt"
    script.write_text("\n")
    log = tmp_path / "log"
    code = main(["run", "--replay", str(sim_dataset), "--split", "test", "--model",
                 str(window_policy), "--robot", f"console:{script}", "--greeting", "Hallo!",
                 "--log", str(log), "--listen-timeout", "1", "--min-dwell", "3"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0, err[-2000:]
    assert "--min-dwell/--hysteresis ignored: WindowPolicy's own commit rule decides" in err
    ds = open_dataset(sim_dataset)
    policy = load_policy(window_policy)
    folders = [p for p in log.iterdir() if (p / "session.jsonl").is_file()]
    folders.sort(key=lambda p: _log(p)[1]["data"]["at"])
    assert len(folders) == len(ds.split_ids("test")) == 4
    for folder, iid in zip(folders, ds.split_ids("test"), strict=True):
        entries = _log(folder)
        rows = np.fromfile(folder / "features.f32", dtype=np.float32).reshape(-1, N_FEATURES)
        live = [x["data"] for x in entries if x["type"] == "timing_decision"]
        # frame for frame the station did what the evaluation's run of these frames says
        acted, _ = policy_runs(policy, [_Interaction(iid, rows)])
        assert [d["action"] for d in live] == [d["policy_action"] for d in live]
        assert [d["action"] for d in live] == list(acted[iid])
        greets = [(c["data"]["frame"], c["data"]["why"]) for c in entries
                  if c["type"] == "commit" and c["data"]["action"] == "greet"]  # fmt: skip
        assert greets == ([] if _first(acted[iid]) is None else [(_first(acted[iid]), "policy")])
        # and that is the frame policy_runs gives the whole interaction: the session saw it
        # from frame k on (presence confirmed, consent), the visitor still far away then
        original = ds.interaction(iid).features
        (k,) = [k for k in range(12) if np.array_equal(original[k], rows[0])]
        whole, _ = policy_runs(policy, [ds.interaction(iid)])
        first = _first(whole[iid])
        assert first is not None and greets == [(first - k, "policy")]


def test_the_paper_s_pipeline_gets_the_live_smoothing_inside_the_policy(
    sim_dataset, tiny_model, window_policy, tmp_path
):
    def policy_of(model, smoothing):
        notices = []
        o = LaunchOptions(
            model=model,
            replay=sim_dataset,
            policy_smoothing=smoothing,
            log=tmp_path / "log",
            station=StationOptions(consent="always"),
        )
        loop = build_loop(o, constant_greeter("Hallo!"), notice=notices.append,
                          robot_options={"out": io.StringIO()})  # fmt: skip
        loop.source.close()
        return loop.station.policy, [n for n in notices if "ignored" in n]

    policy, notices = policy_of(tiny_model, None)
    assert policy.smoothing == LIVE_SMOOTHING == Smoothing(min_dwell=8) and notices == []
    policy, notices = policy_of(tiny_model, Smoothing(3, 0.1))
    assert policy.smoothing == Smoothing(3, 0.1) and notices == []
    assert not policy.decides_greeting
    policy, notices = policy_of(window_policy, None)
    assert policy.decides_greeting and notices == []
