"""The MediaPipe extractor on real images and frames."""

import numpy as np
import pytest

from sayhi.errors import ConfigError, VideoError
from sayhi.features import (
    ExtractorOptions,
    FeatureExtractor,
    ModelPaths,
    as_rgb,
    extract_image,
)
from sayhi.features.video import VideoReader, read_image
from sayhi.schema import BLENDSHAPE_SLICE, FACE_SLICE, HAND_COLUMNS, POSE_SLICE

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def astronaut_features(astronaut):
    return extract_image(read_image(astronaut))


def test_astronaut_pose_and_face_are_found(astronaut_features):
    f = astronaut_features
    assert f.part("pose") and f.part("face")
    assert not f.part("left_hand") and not f.part("right_hand")  # no hands in the picture
    assert f.n_people == 1
    face = f.features[FACE_SLICE].reshape(468, 3)
    assert face[:, :2].min() > 0.1 and face[:, :2].max() < 0.9  # her face is inside the picture
    assert 0.1 < np.ptp(face[:, 0]) < 0.5  # and takes a plausible width
    bs = f.features[BLENDSHAPE_SLICE]
    assert bs.min() >= 0 and bs.max() <= 1 and bs.max() > 0.1
    pose = f.features[POSE_SLICE].reshape(33, 4)
    assert pose[0, 3] > 0.9  # nose clearly visible
    nose_x, nose_y = pose[0, :2]
    fx, fy = face[:, 0], face[:, 1]
    assert fx.min() < nose_x < fx.max() and fy.min() < nose_y < fy.max()
    low = pose[:, 3] < 0.5
    assert not pose[low, :3].any()  # the visibility rule
    from sayhi.schema import FEATURE_COLUMNS

    hands = [FEATURE_COLUMNS.index(c) for c in HAND_COLUMNS]
    assert not f.features[hands].any()


def test_stills_get_fresh_landmarkers(astronaut, astronaut_features):
    again = extract_image(read_image(astronaut))
    np.testing.assert_allclose(again.features, astronaut_features.features, atol=1e-6)


def test_no_person_in_a_blank_image_gives_an_empty_result():
    f = extract_image(np.full((240, 320, 3), 127, dtype=np.uint8))
    assert not f.any_detected and f.n_people == 0 and not f.features.any()


def test_camera_frames_and_file_frames_give_the_same_features(clip, clip_extraction):
    # the live path: plain arrays and timestamps, as a camera reader gives them
    with VideoReader(clip) as video:
        frames = [(t, rgb) for _, t, rgb in video]
    ticks = np.arange(10) / 10.0
    picks = [min(frames, key=lambda fr, tk=tk: abs(fr[0] - tk)) for tk in ticks]
    with FeatureExtractor() as ex:
        rows = np.stack([ex.process(rgb, t).features for t, rgb in picks])
    np.testing.assert_allclose(rows, clip_extraction.interaction.features[:10], atol=1e-5)


def test_video_mode_needs_increasing_timestamps():
    frame = np.zeros((64, 64, 3), np.uint8)
    with FeatureExtractor() as ex:
        ex.process(frame, 0.5)
        with pytest.raises(VideoError, match="timestamps must increase strictly"):
            ex.process(frame, 0.5)
    with pytest.raises(VideoError, match="closed"):
        ex.process(frame, 1.0)


def test_grayscale_and_rgba_frames_are_converted():
    assert as_rgb(np.zeros((8, 9), np.uint8)).shape == (8, 9, 3)
    assert as_rgb(np.zeros((8, 9, 4), np.uint8)).shape == (8, 9, 3)
    with pytest.raises(VideoError, match="uint8"):
        as_rgb(np.zeros((8, 9, 3), np.float32))
    with pytest.raises(VideoError, match="shape"):
        as_rgb(np.zeros((8, 9, 2), np.uint8))


def test_a_corrupt_model_file_is_named(tmp_path):
    bad = tmp_path / "face_landmarker.task"
    bad.write_bytes(b"not a model")
    with pytest.raises(ConfigError, match="face model file '.*' could not be loaded"):
        FeatureExtractor(ExtractorOptions(models=ModelPaths(face=bad)))


def test_option_checks():
    with pytest.raises(ConfigError, match="max_people"):
        ExtractorOptions(max_people=0)
    with pytest.raises(ConfigError, match="people must be one of"):
        ExtractorOptions(people="everyone")
    with pytest.raises(ConfigError, match="visibility_threshold"):
        ExtractorOptions(visibility_threshold=1.5)
    with pytest.raises(ConfigError, match="mode"):
        FeatureExtractor(mode="live")


def test_the_hand_model_runs_only_at_a_wrist_in_view(clip, clip_frames, monkeypatch):
    # the carphone man's wrists are out of view (his hand holds the phone at his ear,
    # the wrist below the frame): no hand model call at all, and no hand in the row
    frames = clip_frames(clip, 4)
    with FeatureExtractor() as ex:
        calls = []
        detect = ex._detect
        hand_tasks = {id(t) for s in ex._slots for t in s.hands.values()}

        def counting(task, rgb, ms, *, video):
            calls.append("hand" if id(task) in hand_tasks else "other")
            return detect(task, rgb, ms, video=video)

        monkeypatch.setattr(ex, "_detect", counting)
        for k, rgb in enumerate(frames):
            f = ex.process(rgb, k / 10)
            pose = f.features[POSE_SLICE].reshape(33, 4)
            assert not (pose[15:17, 3] >= 0.5).any()
            assert not f.part("left_hand") and not f.part("right_hand")
    assert "hand" not in calls and "other" in calls


def _scans(frames, monkeypatch, options=None) -> dict[str, list[int]]:
    """The frames on which the face scan and the 2-body scan ran (video mode)."""
    ran = {"faces": [], "bodies": []}
    with FeatureExtractor(options or ExtractorOptions()) as ex:
        scan_faces, scan_bodies = ex._scan_faces, ex._scan_bodies
        k = 0

        def faces(rgb):
            ran["faces"].append(k)
            return scan_faces(rgb)

        def bodies(rgb):
            ran["bodies"].append(k)
            return scan_bodies(rgb)

        monkeypatch.setattr(ex, "_scan_faces", faces)
        monkeypatch.setattr(ex, "_scan_bodies", bodies)
        for k, rgb in enumerate(frames):  # noqa: B007 (read by the closures)
            assert ex.process(rgb, k / 10).person_id is not None
    return ran


def test_the_face_scan_and_the_body_scan_never_share_a_frame(clip, clip_frames, monkeypatch):
    """Each runs on every 5th frame, the body scan halfway between two face scans:
    the slowest frame (the p99) pays for one of them, not both; both run on the
    first frame, which starts every graph. The man alone for 10 frames (1 s):
    the body scan pauses, and runs again 20 frames after its last run."""
    frames = clip_frames(clip, 30)
    ran = _scans(frames, monkeypatch)
    assert ran == {"faces": [0, 5, 10, 15, 20, 25], "bodies": [0, 2, 7, 27]}
    # positive control: alone_frames=0, the body scan never pauses
    always = _scans(frames, monkeypatch, ExtractorOptions(alone_frames=0))
    assert always["bodies"] == [0, 2, 7, 12, 17, 22, 27]


def test_no_body_is_landmarked_twice_on_a_body_scan_frame(clip, clip_frames, monkeypatch):
    """Where the 2-body scan finds the tracked body, the tracking PoseLandmarker skips
    the frame; on every other frame (and the first, nothing tracked yet) it runs."""
    tracked = []
    with FeatureExtractor() as ex:
        detect, k = ex._detect, 0

        def spy(task, rgb, ms, *, video):
            if task is ex._tasks["pose"]:
                tracked.append(k)
            return detect(task, rgb, ms, video=video)

        monkeypatch.setattr(ex, "_detect", spy)
        for k, rgb in enumerate(clip_frames(clip, 9)):  # noqa: B007 (read by spy)
            ff = ex.process(rgb, k / 10)
            assert ff.part("pose") and ff.n_people == 1
    assert tracked == [0, 1, 3, 4, 5, 6, 8]


def test_the_body_scan_does_not_pause_while_two_people_are_seen(clip, astronaut, monkeypatch):
    from people_media import two_people_frames

    ran = _scans(two_people_frames(clip, astronaut, n=23), monkeypatch)
    assert ran["bodies"] == [0, 2, 7, 12, 17, 22]


@pytest.mark.parametrize("name", ["alone_frames", "alone_scan_every"])
def test_bad_alone_options_are_refused(name):
    with pytest.raises(ConfigError, match=name):
        ExtractorOptions(**{name: -1})


def test_public_names():
    import sayhi.features as f

    assert sorted(f.__all__) == sorted(set(f.__all__))
    for name in f.__all__:
        assert hasattr(f, name), name


def test_silencing_native_logs_from_many_threads_restores_stderr(capfd):
    import os
    import threading
    import time

    from sayhi.features import native_logs_silenced

    def work():
        for _ in range(30):
            with native_logs_silenced():
                os.write(2, b"hidden\n")
                time.sleep(0.0005)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    os.write(2, b"visible\n")
    err = capfd.readouterr().err
    assert "visible" in err and "hidden" not in err


def test_the_face_scan_looks_at_every_small_tile_in_turn():
    from sayhi.features._extractor import _scan_tiles

    whole, _ = _scan_tiles(640, 480, 0, 0)
    assert whole == [(0, 0, 480), (160, 0, 480)]  # the short side, half overlapping
    everything, _ = _scan_tiles(640, 480, -1, 0)
    small = everything[2:]
    assert len(small) == 15 and {s for _, _, s in small} == {240}
    seen, start = [], 0
    for _ in range(5):  # 3 a scan: all 15 in 5 scans, none twice
        tiles, start = _scan_tiles(640, 480, 3, start)
        assert tiles[:2] == whole and len(tiles) == 5
        seen += tiles[2:]
    assert sorted(seen) == sorted(small) and start == 0
    tiles, start = _scan_tiles(640, 480, 4, 13)  # wraps round
    assert tiles[2:] == small[13:] + small[:2] and start == 2


def test_a_second_pose_on_one_body_is_dropped_two_people_side_by_side_are_not():
    """IMAGE mode's multi-pose landmarker can land twice on one body (issue 21)."""
    from sayhi.features._extractor import _distinct

    def pose(nose, left, right):  # pixels of a 640x480 frame
        p = np.zeros((33, 4))
        p[[0, 11, 12], :2] = np.array([nose, left, right], dtype=float) / (640, 480)
        return p

    messi = pose((292, 176), (339, 198), (272, 192))
    again = pose((332, 182), (342, 192), (278, 195))  # noses 40 px apart, shoulders 7 px
    beside = pose((405, 136), (450, 200), (360, 195))  # the astronaut next to him
    kept = _distinct([messi, again, beside])
    assert len(kept) == 2 and kept[0] is messi and kept[1] is beside
    assert len(_distinct([messi, pose((330, 180), (380, 200), (310, 196))])) == 2  # half a body off
