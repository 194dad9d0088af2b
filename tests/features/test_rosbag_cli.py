"""`sayhi extract` on rosbags: a folder of ROS 1 and ROS 2 bags, --topic, --check, bad topics."""

import re

import pytest
from bag_media import write_bag

from sayhi.cli import main
from sayhi.data import open_dataset
from sayhi.features.video import VideoReader


@pytest.fixture(scope="module")
def lab(tmp_path_factory, clip):
    """A study folder: a ROS 2 MCAP bag and a ROS 1 bag, 1.5 s of the clip each."""
    with VideoReader(clip) as video:
        rows = [(t, rgb) for _, t, rgb in video][:45]
    times, frames = [t for t, _ in rows], [rgb for _, rgb in rows]
    root = tmp_path_factory.mktemp("lab")
    write_bag(root / "visit1", frames, times, storage="mcap", topic="/xtion/rgb/image_raw")
    write_bag(root / "visit2.bag", frames, times, storage="ros1", topic="/xtion/rgb/image_raw",
              fmt="png")  # fmt: skip
    return root


def test_extract_a_folder_of_bags_with_topic(tmp_path, lab, capsys):
    out = tmp_path / "ds"
    assert main(["extract", str(lab), "--out", str(out), "--topic", "/xtion/rgb/image_raw"]) == 0
    assert "2 done; 30 frames at 10 fps" in capsys.readouterr().out
    ds = open_dataset(out, require_labels=False)
    assert ds.ids == ["visit1", "visit2"]
    assert list(ds.manifest["n_frames"]) == [15, 15]


def test_check_judges_a_bag_as_it_judges_the_video(tmp_path, lab, short_clip, capsys, monkeypatch):
    # the carphone man is seen from the chest up: the paper's fully_visible check fails
    monkeypatch.setenv("COLUMNS", "400")

    def rejection(path):
        assert main(["extract", str(path), "--out", str(tmp_path / path.stem), "--check"]) == 0
        return re.findall(r"^rejected \S+: (.+)$", capsys.readouterr().out, re.M)

    why = rejection(short_clip)
    assert len(why) == 1 and why[0].startswith("fully_visible:")
    assert rejection(lab / "visit1") == why


def test_a_topic_a_bag_lacks_is_one_line_naming_its_topics(tmp_path, lab, capsys):
    out = tmp_path / "ds"
    assert (
        main(["extract", str(lab / "visit1"), "--out", str(out), "--topic", "/camera/image_raw"])
        == 2
    )
    err = capsys.readouterr().err
    assert err == (
        f"error: bag '{lab / 'visit1'}' has no topic '/camera/image_raw'; its topics: "
        "/xtion/rgb/image_raw (sensor_msgs/msg/Image)\n"
    )
    assert not out.exists()


def test_a_topic_for_videos_only_is_refused(tmp_path, clip, capsys):
    assert main(["extract", str(clip), "--out", str(tmp_path / "ds"), "--topic", "/x"]) == 2
    assert "--topic /x is for rosbags, and none of the inputs is one" in capsys.readouterr().err


def test_annotations_of_a_bag_count_from_its_first_message(tmp_path, clip, capsys):
    # the camera starts 0.5 s into the recording; extracted from 1.0 s; the annotation
    # (bag time) says wait until 1.5 s, then listen: frames at 1.0..1.4 s wait, from 1.5 s listen
    with VideoReader(clip) as video:
        rows = [(t, rgb) for _, t, rgb in video][:75]
    bag = write_bag(tmp_path / "visit3", [r for _, r in rows], [t + 0.5 for t, _ in rows],
                    storage="mcap", extra_topics=[("/rosout_text", "up")])  # fmt: skip
    out = tmp_path / "ds"
    assert main(["extract", str(bag), "--out", str(out), "--start", "1.0"]) == 0
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "visit3.csv").write_text("start_s,end_s,label\n0,1.5,wait\n1.5,3.0,listen\n")
    assert main(["labels", "apply", str(out), "-a", str(notes)]) == 0, capsys.readouterr()
    inter = open_dataset(out).interaction("visit3")
    assert list(inter.labels[:7]) == ["wait"] * 5 + ["listen"] * 2
