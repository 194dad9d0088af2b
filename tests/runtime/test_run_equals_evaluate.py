"""The robot does what `sayhi evaluate` scores: interaction by interaction, on a held-out seed.

`sayhi evaluate` (its default station protocol) and a replay through `sayhi run` are
scored by the same event definitions; what the run did is read back from its logs
only (the records' interaction_t and each session's meta.json), for both kinds of model
folder. Issue 18: the paper's pipeline's 6-s listen-timeout greeting, which evaluate did
not model, changed 4 of 7 visitor-opened outcomes on a held-out seed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sayhi.cli import main
from sayhi.data import DatasetInfo, open_dataset, write_dataset
from sayhi.evaluate import interaction_events
from sayhi.runtime.recording import session_interaction
from sayhi.schema import FPS
from sayhi.simulate import SimulationOptions, simulate

FIELDS = ("opener", "ready", "collision", "lead_s", "greet_s", "delay_s", "missed", "listen_s")


@pytest.fixture(scope="module")
def held_out(tmp_path_factory) -> Path:
    """12 simulated interactions of a seed no model here was trained or tuned on."""
    root = tmp_path_factory.mktemp("held-out") / "seed41"
    options = SimulationOptions(n_interactions=12, n_test=2, seed=41)
    write_dataset(root, simulate(options), DatasetInfo(name="seed41", simulated=True))
    return root


def _log(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]


def _states_from_log(entries: list[dict], n: int) -> np.ndarray:
    """What the robot did per frame of the interaction, from the run's own records."""
    states = np.full(n, "wait", dtype=object)
    greeted = False
    for e in entries:
        d = e["data"]
        if e["type"] == "commit" and d["action"] == "listen":
            # a listen the visitor's first words started is no readiness: from the next frame
            k = round(d["interaction_t"] * FPS) + (d["why"] == "user_speaking")
            states[k:] = np.where(states[k:] == "speak", "speak", "listen")
        elif e["type"] == "greeting" and d["opener"] == "robot" and not greeted:
            greeted = True
            states[round(d["interaction_t"] * FPS) :] = "speak"
    return states


def _run_events(log: Path, ds) -> dict:
    out = {}
    for folder in (p for p in log.iterdir() if (p / "session.jsonl").is_file()):
        meta = json.loads((folder / "meta.json").read_text())
        inter = ds.interaction(meta["interaction_id"])
        assert meta["interaction_id"] not in out  # one session per replayed visitor
        states = _states_from_log(_log(folder), len(inter))
        ev = interaction_events(inter.interaction_id, inter.opener, states, inter.labels,
                                inter.utterance_frame)  # fmt: skip
        out[inter.interaction_id] = {f: getattr(ev, f) for f in FIELDS}
    return out


@pytest.mark.parametrize("kind", ["paper's pipeline", "window policy"])
def test_run_and_evaluate_agree_on_every_interaction_of_a_held_out_seed(
    kind, held_out, tiny_model, window_policy, tmp_path, capsys
):
    model = tiny_model if kind == "paper's pipeline" else window_policy
    result = tmp_path / "eval.json"
    assert main(["evaluate", str(model), str(held_out), "--split", "all", "--n-boot", "20",
                 "--out", str(result)]) == 0  # fmt: skip
    scored = {r["interaction_id"]: {f: r[f] for f in FIELDS}
              for r in json.loads(result.read_text())["per_interaction"]}  # fmt: skip
    log = tmp_path / "log"
    code = main(["run", "--replay", str(held_out), "--split", "all", "--model", str(model),
                 "--robot", "console", "--greeting", "Hallo!", "--log", str(log)])  # fmt: skip
    assert code == 0, capsys.readouterr().err[-2000:]
    ds = open_dataset(held_out)
    done = _run_events(log, ds)
    assert sorted(done) == sorted(scored) == sorted(ds.ids)
    for iid in ds.ids:
        assert done[iid] == pytest.approx(scored[iid]), iid
    # the run exercised what evaluate models: visitors who opened, robots that greeted
    openers = [scored[i]["opener"] for i in ds.ids]
    assert "user" in openers and "robot" in openers
    assert any(s["greet_s"] is not None for s in scored.values())
    if kind == "paper's pipeline":
        timeouts = [e for f in log.iterdir() if (f / "session.jsonl").is_file()
                    for e in _log(f) if e["type"] == "commit" and e["data"]["why"] == "listen_timeout"]  # fmt: skip
        assert timeouts, "the listen timeout never acted: the test would not catch its absence"


def test_from_sessions_recovers_the_replayed_openers(held_out, window_policy, tmp_path):
    log = tmp_path / "log"
    assert main(["run", "--replay", str(held_out), "--split", "all", "--model",
                 str(window_policy), "--robot", "console", "--log", str(log),
                 "--greeting", "Hallo!"]) == 0  # fmt: skip
    ds = open_dataset(held_out)
    n_user, checked = 0, 0
    for folder in (p for p in log.iterdir() if (p / "session.jsonl").is_file()):
        iid = json.loads((folder / "meta.json").read_text())["interaction_id"]
        entries = _log(folder)
        robot_first = [e for e in entries
                       if e["type"] == "greeting" and e["data"]["opener"] == "robot"]  # fmt: skip
        collided = robot_first and ds.interaction(iid).opener == "user" and (
            robot_first[0]["data"]["interaction_t"] < ds.interaction(iid).meta["utterance_s"])  # fmt: skip
        recovered = session_interaction(folder)
        if recovered is None or collided:
            continue  # too short to keep, or the robot really opened (talked over them)
        checked += 1
        n_user += recovered.opener == "user"
        assert recovered.opener == ds.interaction(iid).opener, iid
    assert checked >= 6 and n_user >= 2  # before: 11 of 12 robot-opened, 7 were visitors'
