"""Rosbags in: ROS 1 and ROS 2 bags of the carphone clip read back frame for frame."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from bag_media import T0_NS, write_bag

from sayhi.errors import VideoError
from sayhi.features import VideoOptions, extract_video
from sayhi.features.video import VideoReader, find_videos, open_recording


@pytest.fixture(scope="module")
def clip_stream(clip):
    """Every frame of the clip with its presentation time."""
    with VideoReader(clip) as video:
        rows = [(t, rgb) for _, t, rgb in video]
    return [t for t, _ in rows], [rgb for _, rgb in rows]


@pytest.fixture(scope="module")
def bags(tmp_path_factory, clip_stream):
    """The whole clip as a ROS 2 sqlite3 bag, a ROS 2 MCAP bag and a ROS 1 bag."""
    times, frames = clip_stream
    root = tmp_path_factory.mktemp("bags")
    return {
        storage: write_bag(root / name, frames, times, storage=storage)
        for storage, name in (("sqlite3", "carphone_db3"), ("mcap", "carphone_mcap"),
                              ("ros1", "carphone.bag"))
    }  # fmt: skip


@pytest.mark.parametrize("storage", ["sqlite3", "mcap", "ros1"])
def test_a_bag_gives_the_clips_frames_and_times(bags, clip_stream, storage):
    times, frames = clip_stream
    with open_recording(bags[storage]) as bag:
        got = list(bag)
        assert bag.topic == "/camera/image_raw"
        assert (bag.info.width, bag.info.height, bag.info.n_frames) == (176, 144, 120)
        assert bag.info.fps == pytest.approx(29.97, abs=0.05)
    assert len(got) == len(frames) == 120
    assert np.allclose([t for _, t, _ in got], times, atol=1e-6)
    assert all(np.array_equal(rgb, f) for (_, _, rgb), f in zip(got, frames, strict=True))


def test_a_bag_extracts_to_the_same_rows_as_the_clip(bags, clip_extraction):
    from_bag = extract_video(bags["mcap"]).interaction
    from_clip = clip_extraction.interaction
    assert from_bag.interaction_id == "carphone_mcap"
    assert len(from_bag) == len(from_clip) == 40
    assert np.array_equal(from_bag.timestamps, from_clip.timestamps)
    assert np.array_equal(from_bag.detected, from_clip.detected)
    off = np.flatnonzero(np.any(from_bag.features != from_clip.features, axis=1))
    assert off.size == 0, f"{off.size} frames differ"


@pytest.mark.parametrize(
    ("encoding", "fmt", "tol"),
    [
        ("bgr8", None, 0),
        ("bgra8", None, 0),
        ("mono8", None, 0),
        (None, "png", 0),
        (None, "jpeg", 3),
    ],
)
def test_common_encodings_and_compressed_images(tmp_path, clip_stream, encoding, fmt, tol):
    times, frames = (x[:5] for x in clip_stream)
    path = write_bag(tmp_path / "b", frames, times, encoding=encoding or "rgb8", fmt=fmt)
    with open_recording(path) as bag:
        got = [rgb for _, _, rgb in bag]
    want = frames
    if encoding == "mono8":  # gray in, gray out on all three channels
        want = [
            np.repeat(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY)[..., None], 3, axis=2) for f in frames
        ]
    for g, w in zip(got, want, strict=True):
        assert g.shape == (144, 176, 3) and g.dtype == np.uint8
        diff = np.abs(g.astype(int) - np.asarray(w).astype(int))
        assert (np.mean(diff) if fmt == "jpeg" else diff.max()) <= tol


def test_times_count_from_the_bags_first_message_and_trim(tmp_path, clip_stream):
    times, frames = (x[:45] for x in clip_stream)
    # the camera starts 0.5 s after the bag's first message (a /rosout line)
    later = [t + 0.5 for t in times]
    path = write_bag(tmp_path / "b", frames, later, extra_topics=[("/rosout_text", "up")])
    with open_recording(path) as bag:
        first = next(iter(bag))[1]
    assert first == pytest.approx(0.5, abs=1e-6)
    ex = extract_video(path, VideoOptions(start_s=0.6, end_s=1.7))
    assert ex.offset_s == pytest.approx(0.6)
    assert len(ex.interaction) == 12
    assert ex.interaction.meta["source"].endswith("b#t=0.600,1.700")


def test_a_missing_topic_names_the_topics_the_bag_has(tmp_path, clip_stream):
    times, frames = (x[:3] for x in clip_stream)
    path = write_bag(tmp_path / "b", frames, times, extra_topics=[("/chatter", "hi")])
    with pytest.raises(VideoError) as err:
        open_recording(path, topic="/camera/rgb")
    assert str(err.value) == (
        f"bag '{path}' has no topic '/camera/rgb'; its topics: /camera/image_raw "
        "(sensor_msgs/msg/Image), /chatter (std_msgs/msg/String)"
    )
    with pytest.raises(VideoError, match="'/chatter' carries std_msgs/msg/String, not"):
        open_recording(path, topic="/chatter")


def test_the_only_image_topic_is_found_and_none_or_an_empty_one_is_an_error(tmp_path, clip_stream):
    times, frames = (x[:3] for x in clip_stream)
    a = write_bag(tmp_path / "a", frames, times)
    with pytest.raises(VideoError, match="has no image topic; its topics: /chatter"):
        open_recording(
            write_bag(tmp_path / "s", [], [], topic=None, extra_topics=[("/chatter", "x")])
        )
    with pytest.raises(VideoError, match="topic '/camera/image_raw' has no messages"):
        open_recording(write_bag(tmp_path / "e", [], []))
    assert open_recording(a).topic == "/camera/image_raw"


def test_damaged_and_empty_bags_are_one_clear_error(tmp_path):
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    with pytest.raises(VideoError, match="is empty"):
        open_recording(empty)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)
    with pytest.raises(VideoError, match=r"could not be read: .*\(damaged or not a rosbag\?\)"):
        open_recording(junk)
    folder = tmp_path / "ros2"
    folder.mkdir()
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 99}\n")
    with pytest.raises(VideoError, match="could not be read"):
        open_recording(folder)


def test_folders_are_searched_for_bags_as_for_videos(tmp_path, bags, clip):
    import shutil

    root = tmp_path / "lab"
    (root / "day1").mkdir(parents=True)
    shutil.copytree(bags["mcap"], root / "day1" / "s1")
    shutil.copy(bags["ros1"], root / "day1" / "s2.bag")
    shutil.copy(clip, root / "v.mp4")
    found = find_videos([root])
    assert found == [root / "day1" / "s1", root / "day1" / "s2.bag", root / "v.mp4"]
    assert T0_NS > 0


def test_several_image_topics_need_a_choice():
    from sayhi.features._rosbag import choose_topic

    topics = {
        "/a/image": "sensor_msgs/msg/Image",
        "/b/compressed": "sensor_msgs/msg/CompressedImage",
    }
    with pytest.raises(
        VideoError, match=r"has 2 image topics \(/a/image .*\); choose one with --topic"
    ):
        choose_topic(Path("x.bag"), topics, None)
    assert choose_topic(Path("x.bag"), topics, "/b/compressed") == "/b/compressed"
