import numpy as np
import pytest

from sayhi.errors import ConfigError
from sayhi.simulate import SUITES, simulate_one, variant, variant_options
from sayhi.simulate._scenario import _cue_span
from sayhi.simulate._variants import SUITE_FINGERPRINT, SUITE_VERSION, suite_fingerprint


def test_the_suite_table_is_frozen_under_its_version():
    # changing a variant's knobs or seeds must come with a new SUITE_VERSION (and fingerprint)
    assert suite_fingerprint(SUITE_VERSION) == SUITE_FINGERPRINT
    names = set(SUITES["v1"])
    assert {"default", "no-cue", "weak-cue", "late-cue", "tablet", "separation-0.4",
            "separation-0.6", "openers-40", "openers-75"} <= names  # fmt: skip


def test_test_seeds_are_held_out_from_training_and_development():
    for v in SUITES["v1"].values():
        assert len(v.test_seeds) >= 3 and v.n_per_test_seed == 60
        assert not set(v.test_seeds) & (set(v.train_seeds) | set(v.dev_seeds)), v.name


def _cue_rates(name, **overrides):
    opts = variant_options(variant(name), seed=0, n=2, **overrides)
    rng = np.random.SeedSequence(0).spawn(40)
    return [simulate_one(s, "female", "user", opts)[2].visitor.cue_rate for s in rng]


def test_no_cue_has_no_mouth_cue_and_weak_cue_half_of_it():
    default, weak = np.array(_cue_rates("default")), np.array(_cue_rates("weak-cue"))
    assert (default > 0).sum() > 25  # positive control: 90 % of openers show it
    assert not any(_cue_rates("no-cue"))
    np.testing.assert_allclose(weak, default / 2)  # same seeds: the same draws, halved


def test_explicit_knobs_override_the_variant():
    opts = variant_options(variant("separation-0.4"), seed=1, n=4)
    assert opts.behaviour.separation == 0.4
    assert (
        variant_options(variant("separation-0.4"), 1, 4, separation=0.9).behaviour.separation == 0.9
    )
    assert variant_options(variant("openers-75"), 1, 4).user_opens_share == 0.75
    assert (
        variant_options(variant("openers-75"), 1, 4, user_opens_share=0.5).user_opens_share == 0.5
    )


def test_late_cue_span_is_the_last_second_before_the_first_word():
    span = _cue_span(100, end_close=90, utter_i=85, last_s=1.0)
    assert np.flatnonzero(span).tolist() == list(range(75, 85))
    assert _cue_span(100, 90, 85, None).sum() == 90  # default: until the close phase ends


def test_unknown_variant_names_the_known_ones():
    with pytest.raises(ConfigError, match="unknown variant 'x'.*no-cue"):
        variant("x")


def test_simulate_cli_takes_a_variant_and_refuses_an_unknown_one(tmp_path, capsys):
    import json

    from sayhi.cli import main

    out = tmp_path / "d"
    assert main(["simulate", "--variant", "openers-75", "--n", "8", "--n-test", "2",
                 "--separation", "0.5", "-o", str(out)]) == 0  # fmt: skip
    extra = json.loads((out / "info.json").read_text())["extra"]
    assert extra["variant"] == "openers-75" and extra["separation"] == 0.5
    assert extra["user_opens_share"] == 0.75
    assert main(["simulate", "--variant", "nope", "-o", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert "unknown variant 'nope'" in err and "Traceback" not in err
    assert not (tmp_path / "e").exists()


def test_docs_hold_the_suite_and_sources_tables_as_in_code():
    from pathlib import Path

    from sayhi.simulate._sources import SOURCES, sources_markdown
    from sayhi.simulate._variants import variants_markdown

    doc = (Path(__file__).parents[2] / "docs" / "simulator.md").read_text()
    assert variants_markdown() in doc and sources_markdown() in doc
    assert {s.kind for s in SOURCES} == {"paper", "measured", "assumption"}
    assert all(s.drives for s in SOURCES if s.kind == "assumption")  # listed beside their figures
