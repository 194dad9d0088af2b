"""One real video → one interaction table of the dataset schema."""

import numpy as np
import pytest

from sayhi.data import check_table
from sayhi.errors import AnnotationError, ConfigError, VideoError
from sayhi.features import VideoOptions, extract_video, parse_source, source_of
from sayhi.schema import (
    BLENDSHAPE_SLICE,
    DETECTION_COLUMNS,
    FACE_SLICE,
    FEATURE_COLUMNS,
    META_COLUMNS,
    POSE_SLICE,
)


def test_the_clip_becomes_a_valid_unlabelled_table(clip_extraction):
    r = clip_extraction
    inter = r.interaction
    assert r.source_fps == pytest.approx(29.97, abs=0.01) and r.n_source_frames == 120
    assert len(inter) == 40  # 3.97 s at 10 fps, by timestamp
    np.testing.assert_allclose(inter.timestamps, np.arange(40) / 10)
    table = inter.to_table()
    assert list(table.columns) == [*META_COLUMNS, *FEATURE_COLUMNS]
    assert check_table(table, "clip", require_labels=False) == []
    assert table["label"].isna().all()
    assert inter.interaction_id == "carphone_pristine"
    assert parse_source(inter.meta["source"])[0] == r.path.resolve()


def test_the_man_is_found_with_plausible_values(clip_extraction):
    r = clip_extraction
    rates = r.detection_rates
    assert rates["pose"] >= 0.9 and rates["face"] >= 0.9
    x = r.interaction.features
    face = x[:, FACE_SLICE].reshape(len(x), 468, 3)
    detected_face = r.interaction.detected[:, 1]
    assert face[detected_face][..., :2].min() > -0.05 and face[detected_face][..., :2].max() < 1.05
    bs = x[:, BLENDSHAPE_SLICE]
    assert bs.min() >= 0 and bs.max() <= 1
    # he talks: the jaw opens and closes during the clip
    jaw = bs[:, 25]
    assert jaw.max() - jaw.min() > 0.05
    pose = x[:, POSE_SLICE].reshape(len(x), 33, 4)
    assert not pose[pose[..., 3] < 0.5][:, :3].any()  # visibility rule
    assert (pose[:, 0, 3] > 0.5).mean() > 0.9  # the nose is seen
    assert r.ms_per_frame["total"] > 0 and set(r.ms_per_frame) == {
        "pose",
        "scan",
        "people",
        "body",
        "face",
        "hand",
        "total",
    }
    assert not np.isnan(x).any()
    assert r.interaction.detected.shape == (40, len(DETECTION_COLUMNS))


def test_trimming_by_start_and_end(short_clip):
    r = extract_video(short_clip, VideoOptions(start_s=0.2, end_s=1.3))
    assert len(r.interaction) == 12 and r.offset_s == pytest.approx(0.2)
    assert r.interaction.meta["source"].endswith("#t=0.200,1.300")
    assert parse_source(r.interaction.meta["source"])[1] == pytest.approx(0.2)


def test_labels_come_in_through_the_labeler_seam(short_clip):
    seen = {}

    def labeler(path, times):
        seen["times"] = times
        return ["wait" if t < 0.8 else "listen" if t < 1.2 else None for t in times]

    r = extract_video(short_clip, VideoOptions(trim_to_labels=False), labeler=labeler)
    assert len(seen["times"]) == len(r.interaction) == 15
    assert list(r.interaction.labels[:8]) == ["wait"] * 8
    assert r.interaction.labels[-1] is None
    trimmed = extract_video(short_clip, VideoOptions(trim_to_labels=True), labeler=labeler)
    assert len(trimmed.interaction) == 12 and None not in list(trimmed.interaction.labels)
    assert check_table(trimmed.interaction.to_table(), "t") == []


def test_a_labeler_that_does_not_fit_is_an_annotation_error(short_clip):
    with pytest.raises(AnnotationError, match="gave 3 labels for 15 frames"):
        extract_video(short_clip, labeler=lambda p, t: ["wait"] * 3)
    with pytest.raises(AnnotationError, match=r"unknown label\(s\) \['hello'\]"):
        extract_video(short_clip, labeler=lambda p, t: ["hello"] * len(t))


def test_too_short_after_trimming(short_clip):
    with pytest.raises(VideoError, match="gives 6 frame.*at least 10"):
        extract_video(short_clip, VideoOptions(start_s=0.0, end_s=0.5))
    with pytest.raises(VideoError, match="no frames between"):
        extract_video(short_clip, VideoOptions(start_s=30.0))


def test_trim_options_are_checked(short_clip):
    with pytest.raises(ConfigError, match="must come after start"):
        VideoOptions(start_s=2, end_s=1)
    with pytest.raises(ConfigError, match="must be ≥ 0 s"):
        VideoOptions(start_s=-1)
    with pytest.raises(ConfigError, match="trim_to_labels needs labels"):
        extract_video(short_clip, VideoOptions(trim_to_labels=True))


def test_source_fragment_round_trip(tmp_path):
    p = tmp_path / "a b.mp4"
    assert parse_source(source_of(p)) == (p.resolve(), 0.0)
    assert parse_source(source_of(p, 1.5, 9.0)) == (p.resolve(), 1.5)


def test_nobody_in_view_gives_a_zero_table_or_a_clear_error_per_person(tmp_path, write_video):
    from sayhi.errors import VideoError

    blank = write_video(
        tmp_path / "empty_hall.mp4", [np.full((96, 128, 3), 120, np.uint8)] * 15, 10.0
    )
    r = extract_video(blank, VideoOptions(require_person=False))
    assert r.n_frames == 15 and not r.interaction.features.any() and r.people == ()
    with pytest.raises(VideoError, match="nobody tracked in at least 10 frames"):
        extract_video(blank, VideoOptions(require_person=False, people="all"))
    with pytest.raises(VideoError, match="no person detected in any of 15 frames"):
        extract_video(blank)
