"""``sayhi view demo``: the back-end with the live view and a replayed visit, end to end."""

from __future__ import annotations

import re

from sayhi.cli import main


def test_view_demo_replays_a_visit_into_the_back_end(tmp_path, capsys):
    code = main(["view", "demo", "--port", "0", "--visits", "1", "--speed", "25", "--no-stay",
                 "--data-dir", str(tmp_path)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0, err
    assert re.search(r"live view: http://127\.0\.0\.1:\d+/view", err)
    assert re.search(r"viewer key: \S{16,}", err)
    assert re.search(r"stored as session [0-9a-f-]{36}", err)
    assert (tmp_path / "view-demo.db").is_file()
