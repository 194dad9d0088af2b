"""Bad input at the video edge: each gets one clear error naming the file."""

import numpy as np
import pytest

from sayhi.errors import VideoError
from sayhi.features import extract_video
from sayhi.features.video import CameraReader, VideoReader, find_videos, probe_video, read_image


def test_missing_empty_folder_and_text_files(tmp_path):
    with pytest.raises(VideoError, match=r"video '.*nothere.mp4' does not exist"):
        probe_video(tmp_path / "nothere.mp4")
    (tmp_path / "empty.mp4").write_bytes(b"")
    with pytest.raises(VideoError, match=r"'.*empty.mp4' is empty \(0 bytes\)"):
        probe_video(tmp_path / "empty.mp4")
    with pytest.raises(VideoError, match="is a folder"):
        probe_video(tmp_path)
    (tmp_path / "notes.mp4").write_text("these are my notes, not a video\n" * 20)
    with pytest.raises(VideoError, match=r"'.*notes.mp4' could not be opened: not a video"):
        probe_video(tmp_path / "notes.mp4")


def test_an_image_is_not_a_video_and_an_unsupported_container_neither(tmp_path, astronaut):
    with pytest.raises(VideoError, match="astronaut.png' is a still image, not a video"):
        probe_video(astronaut)
    (tmp_path / "fake.mkv").write_bytes(b"\x1a\x45\xdf\xa3" + b"\x00" * 500)
    with pytest.raises(VideoError, match="fake.mkv"):
        probe_video(tmp_path / "fake.mkv")


def test_a_truncated_mp4_without_index(tmp_path, clip):
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(clip.read_bytes()[:150_000])  # its index (moov) is at the end
    with pytest.raises(VideoError, match="cut.mp4' could not be opened"):
        extract_video(cut)


def test_a_truncated_stream_stops_with_the_frame_number(tmp_path, clip, clip_frames, write_video):
    avi = write_video(tmp_path / "m.avi", clip_frames(clip, 60), 30.0, fourcc="MJPG")
    cut = tmp_path / "cut.avi"
    cut.write_bytes(avi.read_bytes()[: avi.stat().st_size // 2])
    with pytest.raises(VideoError, match=r"cut.avi' could not be decoded after frame \d+ of 60"):
        extract_video(cut)


def test_a_tiny_video_is_refused(tmp_path, write_video):
    tiny = write_video(tmp_path / "tiny.mp4", [np.zeros((16, 16, 3), np.uint8)] * 20, 10.0)
    with pytest.raises(VideoError, match=r"tiny.mp4' is too small \(16x16\)"):
        extract_video(tiny)


def test_a_video_with_nobody_is_an_error(tmp_path, write_video):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 40, (144, 176, 3), dtype=np.uint8) for _ in range(15)]
    empty = write_video(tmp_path / "room.mp4", frames, 10.0)
    with pytest.raises(VideoError, match=r"room.mp4': no person detected in any of 15 frames"):
        extract_video(empty)


def test_a_grayscale_video_is_extracted_and_noted(tmp_path, clip, clip_frames, write_video):
    gray = [np.repeat(f.mean(axis=2, keepdims=True).astype(np.uint8), 3, axis=2)
            for f in clip_frames(clip, 36)]  # fmt: skip
    path = write_video(tmp_path / "gray.avi", gray, 30.0, fourcc="MJPG")
    r = extract_video(path)
    assert r.grayscale and len(r.interaction) == 12
    assert r.detection_rates["face"] > 0.8


def test_reader_gives_rgb_frames_with_increasing_times(clip):
    with VideoReader(clip) as video:
        frames = list(video)
        assert not video.variable_rate
    assert len(frames) == 120
    times = np.array([t for _, t, _ in frames])
    assert np.all(np.diff(times) > 0) and times[-1] == pytest.approx(119 / 29.97, abs=1e-3)
    assert frames[0][2].shape == (144, 176, 3) and frames[0][2].dtype == np.uint8


def test_images(tmp_path, astronaut):
    assert read_image(astronaut).shape == (512, 512, 3)
    (tmp_path / "x.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(VideoError, match=r"image '.*x.png' could not be decoded"):
        read_image(tmp_path / "x.png")
    with pytest.raises(VideoError, match="does not exist"):
        read_image(tmp_path / "y.png")


def test_camera_reader_serves_each_frame_once_in_order(clip):
    # OpenCV opens a file like a camera; the reader must not care
    with CameraReader(str(clip)) as cam:
        got = []
        for t, rgb in cam:
            got.append(t)
            assert rgb.shape == (144, 176, 3)
            if len(got) == 5:
                break
    assert np.all(np.diff(got) > 0)


def test_camera_that_does_not_open():
    with pytest.raises(VideoError, match="camera '/nonexistent/cam' could not be opened"):
        CameraReader("/nonexistent/cam")


def test_find_videos_takes_folders_and_files(tmp_path):
    (tmp_path / "a").mkdir()
    for name in ("a/2.mp4", "a/1.MOV", "a/notes.txt", "z.bin"):
        (tmp_path / name).write_bytes(b"x")
    found = find_videos([tmp_path / "a", tmp_path / "z.bin", tmp_path / "a" / "2.mp4"])
    assert [p.name for p in found] == ["1.MOV", "2.mp4", "z.bin"]


@pytest.fixture(scope="module")
def vfr_video(tmp_path_factory, clip, clip_frames):
    """The clip re-muxed with irregular frame times (20-70 ms apart): a variable-rate mp4."""
    av = pytest.importorskip("av")
    from fractions import Fraction

    frames = clip_frames(clip)
    rng = np.random.default_rng(0)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.02, 0.07, len(frames) - 1))])
    path = tmp_path_factory.mktemp("vfr") / "vfr.mp4"
    with av.open(str(path), "w") as out:
        stream = out.add_stream("mpeg4", rate=30)
        stream.width, stream.height, stream.pix_fmt = 176, 144, "yuv420p"
        stream.codec_context.time_base = Fraction(1, 1000)
        for rgb, t in zip(frames, times, strict=True):
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            frame.pts, frame.time_base = int(round(t * 1000)), Fraction(1, 1000)
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path, times


def test_a_variable_frame_rate_video_is_resampled_by_its_timestamps(vfr_video, tmp_path):
    from sayhi.features._batch import extract_batch

    path, times = vfr_video
    with VideoReader(path) as video:
        read = np.array([t for _, t, _ in video])
        assert video.variable_rate
    np.testing.assert_allclose(read, times, atol=1e-3)  # the container's times, not i / fps
    report = extract_batch([path], tmp_path / "ds")
    v = report.videos[0]
    # 120 frames over 5.6 s: 10 fps by the clock gives 57 frames (by count at 30 fps: 40)
    assert v.status == "done" and v.n_frames == int(times[-1] * 10) + 1
    assert "variable frame rate" in v.message
    assert v.detection_rates["face"] > 0.8


def test_video_writer_is_atomic(tmp_path):
    from sayhi.features.video import VideoReader, VideoWriter

    frame = np.full((64, 80, 3), 90, np.uint8)
    out = tmp_path / "o.mp4"
    with VideoWriter(out, 10.0, (80, 64)) as w:
        for _ in range(5):
            w.write(frame)
        assert not out.exists()  # only a temporary file while writing
    with VideoReader(out) as video:
        assert sum(1 for _ in video) == 5
    assert oct(out.stat().st_mode & 0o777) != "0o600"  # published with the usual mode
    with pytest.raises(RuntimeError), VideoWriter(out, 10.0, (80, 64)) as w:
        w.write(frame)
        raise RuntimeError("interrupted")
    with VideoReader(out) as video:  # the earlier file is untouched
        assert sum(1 for _ in video) == 5
    with VideoWriter(tmp_path / "empty.mp4", 10.0, (80, 64)):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.mp4"]  # no leftovers


def test_an_avi_whose_header_says_0_fps_is_noted_with_the_rate_used(
    tmp_path, clip, clip_frames, write_video
):
    import struct

    from sayhi.features._batch import extract_batch
    from sayhi.features.video import avi_header_fps

    good = write_video(tmp_path / "good.avi", clip_frames(clip, 30), 10.0, fourcc="MJPG")
    data = bytearray(good.read_bytes())
    at = data.find(b"strh")
    assert data[at + 8 : at + 12] == b"vids" and avi_header_fps(bytes(data)) == 10.0
    struct.pack_into("<I", data, at + 32, 0)  # the stream's dwRate = 0
    struct.pack_into("<I", data, data.find(b"avih") + 8, 0)  # and no frame time either
    zero = tmp_path / "zero.avi"
    zero.write_bytes(bytes(data))
    assert avi_header_fps(bytes(data)) == 0.0 and avi_header_fps(b"\x00" * 64) is None
    report = extract_batch([good, zero], tmp_path / "ds")
    by_name = {v.path.name: v for v in report.videos}
    assert by_name["good.avi"].status == "done" and "0 fps" not in by_name["good.avi"].message
    note = by_name["zero.avi"].message
    assert by_name["zero.avi"].status == "done", note
    assert "the AVI header says 0 fps; timed at 25 fps, FFmpeg's guess" in note
    assert by_name["zero.avi"].n_frames == 12  # 30 frames at 25 fps = 1.2 s, at 10 fps
