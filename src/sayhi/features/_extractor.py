"""Frames → people → feature rows with MediaPipe Tasks: the one extractor for files and cameras.

Per frame, :class:`FeatureExtractor`

1. finds people: the PoseLandmarker on the whole frame (the most prominent
   body, tracked from frame to frame) and MediaPipe's face detector (the
   one inside ``face_landmarker.task``) on square tiles of the frame, so that
   every visible face counts as a person; a person found by face alone gets
   a pose from the PoseLandmarker run on a crop where that face's body is;
2. gives each person a stable id (:class:`~sayhi.features._people.PersonTracker`:
   overlap, then appearance for a person hidden for a few seconds);
3. runs the FaceLandmarker on a square crop around each person's head and
   the HandLandmarker on a crop around each wrist in view, each crop
   resampled to the model's input size (so a face 20 px wide is looked for
   at 256 px), with landmarkers of their own per person (in ``"video"``
   mode they track from frame to frame and skip their detectors); a wrist
   out of view costs nothing;
4. builds one schema row per person (:func:`~sayhi.features._row.build_row`):
   every part of a row comes from that person's crops, and its left hand
   is the one at the body's left wrist.

The extractor does not care where a frame came from: it takes an RGB
``uint8`` array and a timestamp. Reading files and cameras is in
:mod:`sayhi.features.video`.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from sayhi._option import option
from sayhi.errors import ConfigError, VideoError
from sayhi.features._detector import DetectorOptions, PersonDetector
from sayhi.features._people import (
    ARM,
    Box,
    Crop,
    HandOptions,
    PersonTracker,
    appearance,
    assign_hands,
    body_crop_from_face,
    face_crop,
    face_crop_from_box,
    hand_crop,
    merge_hands,
    non_max_suppression,
    pose_box,
)
from sayhi.features._row import PersonLandmarks, build_row
from sayhi.features.model_files import ModelPaths, bundled_model, find_model
from sayhi.schema import (
    BLENDSHAPES,
    N_FEATURES,
    PARTS,
    VISIBILITY_THRESHOLD,
    DistanceOptions,
    distance_m,
)

__all__ = [
    "native_logs_silenced",
    "ExtractorOptions", "FrameFeatures", "FeatureExtractor", "PersonFeatures", "as_rgb",
    "extract_image",
]  # fmt: skip

#: The model files an extractor needs.
LANDMARKERS = ("pose", "face", "hand")

#: Whose face and hands are landmarked in a frame.
PEOPLE_MODES = ("all", "nearest")


@dataclass(frozen=True)
class ExtractorOptions:
    """Settings of people finding and the landmarkers (frozen: one set per extractor).

    Parameters
    ----------
    models : ModelPaths
        Where the model files are (see :mod:`sayhi.features.model_files`).
    max_people : int
        People followed per frame at most (the largest boxes are kept).
    people : {"all", "nearest"}
        Whose face and hands are landmarked: every person (rows for all, as
        ``sayhi extract`` needs to choose a person or write them all), or
        only the row's person (the nearest, or the one followed: the live
        loop; the others get pose-only rows).
    min_detection_confidence, min_presence_confidence, min_tracking_confidence : float
        MediaPipe's thresholds, shared by the landmarkers and the face detector.
    visibility_threshold : float
        Pose landmarks below it get zero coordinates (the paper's 0.5); a
        wrist below it is out of view (its hand is not looked for).
    mirrored : bool
        Frames are mirrored (selfie preview): they are flipped back first, so
        rows follow the convention of an unmirrored camera.
    face_crop_px, hand_crop_px, body_crop_px : int
        Side of the square crops the face, hand and pose landmarkers get
        (their detectors' input sizes: 256 for the face model, 192 for the
        palm detector, 224 for the pose detector, with some margin).
    min_hand_px : int
        A wrist's crop smaller than this (pixels of the frame) is not looked
        in: the hand in it (about 0.4 of the crop) is too small for the palm
        detector, which then runs on every frame for nothing (a walker far
        away on ``vtest.avi``: about 10 ms a wrist).
    find_faces : bool
        Look for faces on tiles of the frame to find people the pose
        detector misses (a second or third person). Off: people are only
        the PoseLandmarker's.
    min_new_face_confidence : float
        A face at no body's head is a person of its own only with at least
        this detection score (the face detector's false alarms on clutter
        score about 0.5-0.55; real faces 0.5-0.95).
    small_face_tiles : int
        The face detector (MediaPipe's short-range model, 128 px input) finds
        no face under about a sixth of its tile: on tiles of the frame's
        short side, none under about 80 px in a 640x480 frame, a person
        more than about 1.2 m from a webcam. Tiles of half that side (15 on
        640x480, overlapping by half) find faces down to about 40 px (2 m);
        in ``"video"`` mode this many of them are looked at on each face
        scan, in turn (all of them every 5 scans, 2.5 s at 10 fps, with the
        default 3); in ``"image"`` mode all of them. 0: none. A face found
        only there counts with a score of at least ``min_small_face_confidence``.
    min_small_face_confidence : float
        The small tiles' false alarms: up to 0.67 on 36 opencv-doc photos
        without people (at 3 sizes; graffiti faces 0.79), up to 0.76 on
        people (the mission patch on the astronaut's suit, which the pose
        model then "confirmed" with a body: a third person), where the tiles
        of the short side gave none above 0.63; real faces there 0.63-0.98.
    scan_every : int
        In ``"video"`` mode the face detector runs on every this many frames
        (at 10 fps, 5 is twice a second); in between, the faces of the
        previous frame are followed by their landmarkers.
    max_missed : int
        Frames a person may go unseen and keep the id by position alone.
    max_hidden : int
        Frames a person may be hidden and keep the id when they come back
        looking the same (colour histograms of the box) where their motion
        leads (30: 3 s; 0: never).
    num_poses : int
        Bodies looked for on the whole frame (2: a second person close
        enough to reach across the first is found by their body, so both
        arms compete for the hands between them). In ``"video"`` mode the
        tracking PoseLandmarker follows one body and the others are looked
        for on every ``scan_every``-th frame, halfway between two face scans
        (so that no frame pays for both), by a second one in IMAGE mode, then
        followed on crops of their boxes; on those frames the tracked body is
        the scan's (the tracking one skips the frame).
    alone_frames, alone_scan_every : int
        Once at most one person has been seen (by the pose model, the face
        scan and the person detector) for ``alone_frames`` frames in a row,
        the 2-body scan (about 50 ms of CPU, the slowest part of a frame)
        runs only every ``alone_scan_every`` frames: a newcomer whose face
        is in view ends the quiet at the next face scan, one without a face
        in view is looked for at least that often. ``alone_frames=0``: the
        body scan never pauses.
    hands : HandOptions
        How hands found in the wrists' crops are given to people's arms.
    detect_people_every : int, optional
        OpenCV's HOG people detector (:mod:`sayhi.features._detector`) runs
        on every this many frames (0: never) and finds walkers too small for
        the pose model; its boxes count people (``FrameFeatures.n_seen``)
        until its next run. In ``"image"`` mode it runs on every image
        unless 0. None (default): 20 (every 2 s at 10 fps) with
        ``people="all"`` (extraction), 0 with ``"nearest"`` (the live loop,
        where a 0.5-1 s detection would stall the frame it runs on).
    detector : DetectorOptions
    """

    models: ModelPaths = field(default_factory=ModelPaths)
    max_people: int = option(4, "People tracked per frame at most (ExtractorOptions).")
    people: str = "all"
    min_detection_confidence: float = 0.5
    min_presence_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    visibility_threshold: float = VISIBILITY_THRESHOLD
    mirrored: bool = option(False, "Frames are mirrored (selfie view).", flag="--mirrored")
    face_crop_px: int = 256
    hand_crop_px: int = 224
    min_hand_px: int = 40
    body_crop_px: int = 256
    find_faces: bool = True
    min_new_face_confidence: float = 0.6
    small_face_tiles: int = 3
    min_small_face_confidence: float = 0.8
    scan_every: int = 5
    max_missed: int = 10
    max_hidden: int = 30
    num_poses: int = 2
    alone_frames: int = 10
    alone_scan_every: int = 20
    hands: HandOptions = field(default_factory=HandOptions)
    detect_people_every: int | None = None
    detector: DetectorOptions = field(default_factory=DetectorOptions)

    def __post_init__(self):
        for name in (
            "max_people",
            "num_poses",
            "face_crop_px",
            "hand_crop_px",
            "body_crop_px",
            "min_hand_px",
            "scan_every",
            "alone_scan_every",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        for name in ("max_missed", "max_hidden", "alone_frames", "detect_people_every",
                     "small_face_tiles"):  # fmt: skip
            value = getattr(self, name)
            if name == "detect_people_every" and value is None:
                continue
            if not (isinstance(value, int) and value >= 0):
                raise ConfigError(f"{name} must be an integer ≥ 0, got {value!r}")
        if self.people not in PEOPLE_MODES:
            raise ConfigError(f"people must be one of {list(PEOPLE_MODES)}, got {self.people!r}")
        for name in ("min_detection_confidence", "min_presence_confidence",
                     "min_tracking_confidence", "visibility_threshold",
                     "min_new_face_confidence", "min_small_face_confidence"):  # fmt: skip
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {value!r}")

    @property
    def people_stride(self) -> int:
        """Frames between two runs of the person detector (0: it never runs)."""
        if self.detect_people_every is not None:
            return self.detect_people_every
        return 20 if self.people == "all" else 0


@dataclass(frozen=True)
class PersonFeatures:
    """One tracked person in one frame.

    Attributes
    ----------
    person_id : int
        Stable over the stream (1, 2, ...); a person hidden for up to
        ``max_hidden`` frames keeps it if they come back looking the same
        where their motion leads; gone for longer, they get a new id.
    box : Box
        Where the person was found (pose landmarks and/or face detection),
        normalised image coordinates; face and hands are looked for around it.
    features : ndarray (N_FEATURES,), float32, in ``FEATURE_COLUMNS`` order
    detected : ndarray (len(PARTS),), bool, in ``PARTS`` order
    landmarked : bool
        Face and hands were looked for (False: a pose-only row, see
        ``ExtractorOptions.people``).
    distance_m : float
        The schema's distance proxy of the row (``sayhi.schema.distance_m``).
    """

    person_id: int
    box: Box
    features: np.ndarray
    detected: np.ndarray
    landmarked: bool
    distance_m: float


@dataclass(frozen=True)
class FrameFeatures:
    """The features of one frame: the row's person and everyone tracked.

    Attributes
    ----------
    timestamp_s : float
    features : ndarray (N_FEATURES,), float32
        The row of ``person_id`` (all zeros when nobody is there).
    detected : ndarray (len(PARTS),), bool, in ``PARTS`` order; never None
    n_people : int
        People tracked in this frame (``len(people)``).
    timings_ms : dict
        Milliseconds spent per stage: ``pose`` (the tracking pose model, or
        on its frames the 2-body scan that stands for it), ``scan`` (face detector),
        ``body`` (poses on crops), ``face``, ``hand``, ``people`` (the
        person detector, on its stride of frames only).
    people : tuple of PersonFeatures
        Everyone tracked in this frame, nearest first.
    person_id : int or None
        Whose row ``features`` is: the person followed if present, else the
        nearest (lowest distance proxy; with ``people="nearest"`` the last
        frame's person stays until someone else is 25 % nearer); None when
        nobody is there.
    n_ambiguous_hands : int
        Hands found but given to nobody: two people's arms claimed them
        about equally, or no arm continues them
        (:func:`~sayhi.features._people.assign_hands`).
    n_seen : int
        People seen by any detector of the run: the most of the people
        tracked, the bodies the pose model found, the confident faces of the
        last face scan and the walkers of the last person detection (they
        see the same people, so the most, not the sum). What ``--check``'s
        single_user counts.
    walkers : tuple of (Box, float)
        The person detector's boxes and scores from its last run (empty if
        it is off).
    """

    timestamp_s: float
    features: np.ndarray
    detected: np.ndarray
    n_people: int
    timings_ms: dict
    people: tuple = ()
    person_id: int | None = None
    n_ambiguous_hands: int = 0
    n_seen: int = 0
    walkers: tuple = ()

    @property
    def any_detected(self) -> bool:
        return bool(self.detected.any())

    def part(self, name: str) -> bool:
        """Whether a part (``"pose"``, ``"face"``, ``"left_hand"``, ``"right_hand"``) was found."""
        return bool(self.detected[list(PARTS).index(name)])

    def person(self, person_id: int) -> PersonFeatures | None:
        """The tracked person with this id in this frame, or None."""
        return next((p for p in self.people if p.person_id == person_id), None)


def as_rgb(frame: np.ndarray) -> np.ndarray:
    """A contiguous (H, W, 3) uint8 RGB array from RGB, RGBA or grayscale input.

    Raises
    ------
    VideoError
        If the array is not an image.
    """
    a = np.asarray(frame)
    if a.dtype != np.uint8:
        raise VideoError(f"frames must be uint8 RGB arrays, got dtype {a.dtype}")
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    elif a.ndim == 3 and a.shape[2] == 4:
        a = a[:, :, :3]
    if a.ndim != 3 or a.shape[2] != 3 or min(a.shape[:2]) < 1:
        raise VideoError(f"frames must have shape (H, W, 3), got {np.asarray(frame).shape}")
    return np.ascontiguousarray(a)


_SILENCE_LOCK = threading.Lock()
_silence_depth = 0
_saved_stderr: int | None = None


@contextlib.contextmanager
def native_logs_silenced():
    """MediaPipe's C++ side prints INFO/WARNING lines straight to fd 2 while a
    graph starts; they would tear through progress bars, so they go to
    /dev/null for that moment. Errors still surface as Python exceptions.

    fd 2 belongs to the whole process and extractors may start on several
    threads at once (a threaded Dask worker): the first to enter redirects,
    the last to leave restores, under a lock.
    """
    global _silence_depth, _saved_stderr
    if os.environ.get("SAYHI_MEDIAPIPE_LOGS"):
        yield
        return
    with _SILENCE_LOCK:
        if _silence_depth == 0:
            try:
                _saved_stderr = os.dup(2)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 2)
                os.close(devnull)
            except OSError:
                _saved_stderr = None
        _silence_depth += 1
    try:
        yield
    finally:
        with _SILENCE_LOCK:
            _silence_depth -= 1
            if _silence_depth == 0 and _saved_stderr is not None:
                os.dup2(_saved_stderr, 2)
                os.close(_saved_stderr)
                _saved_stderr = None


class _Slot:
    """The per-person landmarkers: a face and one per hand (they track one person each)."""

    def __init__(self, face, left, right):
        self.face, self.hands = face, {"left": left, "right": right}
        self.body = None  # a PoseLandmarker for a person found by face, made when needed
        self.person_id: int | None = None
        # by side, the crop that follows the hand found in the last frame (VIDEO mode)
        self.hand_at: dict[str, Crop] = {}

    def close(self) -> None:
        for task in (self.face, *self.hands.values(), self.body):
            if task is not None:
                task.close()


class _Laps:
    """Milliseconds per stage of one frame: ``lap(key)`` adds the time since the last lap."""

    def __init__(self):
        self.ms = dict.fromkeys(("pose", "scan", "body", "face", "hand", "people"), 0.0)
        self._clock = time.perf_counter()

    def __call__(self, key: str) -> None:
        now = time.perf_counter()
        self.ms[key] += (now - self._clock) * 1000.0
        self._clock = now


class FeatureExtractor:
    """People, their ids and one feature row each, from a stream of frames.

    Parameters
    ----------
    options : ExtractorOptions
    mode : {"video", "image"}
        ``"video"``: tracking across frames, timestamps strictly increasing.
        ``"image"``: independent stills (prefer :func:`extract_image`).

    Raises
    ------
    ConfigError
        If a model file is missing or MediaPipe cannot load it.

    Examples
    --------
    >>> with FeatureExtractor() as ex:                     # doctest: +SKIP
    ...     for t, rgb in frames:
    ...         ff = ex.process(rgb, t)
    ...         row = ff.features                          # the nearest person's row
    ...         boxes = [(p.person_id, p.box) for p in ff.people]
    """

    def __init__(self, options: ExtractorOptions = ExtractorOptions(), mode: str = "video"):
        if mode not in ("video", "image"):
            raise ConfigError(f"mode must be 'video' or 'image', got {mode!r}")
        self.options = options
        self.mode = mode
        self.model_locations = {k: find_model(k, options.models) for k in LANDMARKERS}
        self._last_ms: int | None = None
        self._first = True
        self._tasks: dict = {}
        self._slots: list[_Slot] = []
        self._tracker = PersonTracker(max_missed=options.max_missed, max_hidden=options.max_hidden)
        self._n_frames = 0
        self._alone = 0  # frames in a row with at most one person seen
        self._last_bodies = -(10**9)  # frame of the last 2-body scan
        self._tracked_box: Box | None = None  # the tracked body's box in the last frame
        self._tracked_pose: np.ndarray | None = None  # and its pose in this one
        self._frame_size: tuple[int, int] = (0, 0)  # (height, width) of this frame
        self._last_chosen: int | None = None  # the row's person in "nearest" mode
        # faces of the last frame, (box, score), followed between scans
        self._last_faces: list[tuple[Box, float]] = []
        self._small_tile = 0  # the next of the small face tiles to look at
        # poses of the last frame by person id: an absent body still competes for hands
        self._last_poses: dict[int, np.ndarray] = {}
        self._walkers: tuple = ()  # the person detector's last boxes
        # the bodies the tracking landmarker does not follow, found in the last frame
        # (by the 2-body scan, on a crop): (box, head box or None), looked for again
        self._followed: list[tuple[Box, Box | None]] = []
        self._detector = PersonDetector(options.detector) if options.people_stride else None
        try:
            with native_logs_silenced():
                self._open()
        except BaseException:
            self.close()
            raise

    # -- landmarkers -------------------------------------------------------------------
    def _open(self) -> None:
        import mediapipe as mp
        from mediapipe.tasks.python import vision

        self._mp, self._vision = mp, vision
        o = self.options
        video = self.mode == "video"
        # VIDEO mode with num_poses > 1 would run the pose detector on every frame
        # while fewer bodies are in view: the other bodies are looked for on the
        # face scan's frames only, by a second landmarker in IMAGE mode
        self._tasks["pose"] = self._make("pose", num=1 if video else o.num_poses, video=video)
        if video and o.num_poses > 1:
            self._tasks["bodies"] = self._make("pose", num=o.num_poses, video=False)
        self._slots.append(self._make_slot())
        if self.options.find_faces:
            self._tasks["scan"] = self._make_face_detector()

    def _make(self, kind: str, *, num: int = 1, video: bool):
        """One MediaPipe landmarker of ``kind`` (``pose``, ``face``, ``hand``)."""
        from mediapipe.tasks.python import BaseOptions

        vision, o = self._vision, self.options
        running = vision.RunningMode.VIDEO if video else vision.RunningMode.IMAGE
        base = BaseOptions(model_asset_path=str(self.model_locations[kind].path))
        common = dict(base_options=base, running_mode=running)
        conf = (o.min_detection_confidence, o.min_presence_confidence, o.min_tracking_confidence)
        if kind == "pose":
            opts = vision.PoseLandmarkerOptions(
                **common, num_poses=num, min_pose_detection_confidence=conf[0],
                min_pose_presence_confidence=conf[1], min_tracking_confidence=conf[2],
            )  # fmt: skip
            factory = vision.PoseLandmarker
        elif kind == "face":
            opts = vision.FaceLandmarkerOptions(
                **common, num_faces=num, output_face_blendshapes=True,
                min_face_detection_confidence=conf[0], min_face_presence_confidence=conf[1],
                min_tracking_confidence=conf[2],
            )  # fmt: skip
            factory = vision.FaceLandmarker
        else:
            opts = vision.HandLandmarkerOptions(
                **common, num_hands=num, min_hand_detection_confidence=conf[0],
                min_hand_presence_confidence=conf[1], min_tracking_confidence=conf[2],
            )  # fmt: skip
            factory = vision.HandLandmarker
        try:
            return factory.create_from_options(opts)
        except (RuntimeError, ValueError) as exc:
            path = self.model_locations[kind].path
            raise ConfigError(
                f"{kind} model file '{path}' could not be loaded by MediaPipe ({exc})"
            ) from exc

    def _make_face_detector(self):
        """MediaPipe's FaceDetector with the face detector inside ``face_landmarker.task``."""
        from mediapipe.tasks.python import BaseOptions

        path = self.model_locations["face"].path
        model = bundled_model(path, "face_detector.tflite")
        opts = self._vision.FaceDetectorOptions(
            base_options=BaseOptions(model_asset_buffer=model),
            running_mode=self._vision.RunningMode.IMAGE,
            min_detection_confidence=self.options.min_detection_confidence,
        )
        try:
            return self._vision.FaceDetector.create_from_options(opts)
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(
                f"face model file '{path}' could not be loaded by MediaPipe ({exc})"
            ) from exc

    def _make_slot(self) -> _Slot:
        video = self.mode == "video"
        # one hand a crop: in VIDEO mode two would run the palm detector on every
        # frame with one hand in view (2-3x the hand cost); a hand reaching into
        # someone else's crop still competes, found from there
        return _Slot(self._make("face", video=video), self._make("hand", video=video),
                     self._make("hand", video=video))  # fmt: skip

    def _slot_for(self, person_id: int, live: set[int]) -> _Slot:
        for slot in self._slots:
            if slot.person_id == person_id:
                return slot
        free = next((s for s in self._slots if s.person_id not in live), None)
        if free is None:
            with native_logs_silenced():
                free = self._make_slot()
            self._slots.append(free)
        free.person_id, free.hand_at = person_id, {}
        return free

    # -- context manager -------------------------------------------------------------
    def __enter__(self) -> FeatureExtractor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Release the landmarkers' native resources (idempotent)."""
        tasks, self._tasks = self._tasks, {}
        slots, self._slots = self._slots, []
        with native_logs_silenced():
            for task in tasks.values():
                task.close()
            for slot in slots:
                slot.close()

    # -- frames ------------------------------------------------------------------------
    def process(
        self, frame: np.ndarray, timestamp_s: float = 0.0, *, follow: int | None = None
    ) -> FrameFeatures:
        """Everyone in one frame, and the row of the nearest (or followed) person.

        Parameters
        ----------
        frame : ndarray (H, W, 3) uint8, RGB (grayscale and RGBA are converted)
        timestamp_s : float
            Seconds on the stream's clock; in video mode strictly increasing
            (at millisecond resolution, MediaPipe's clock).
        follow : int, optional
            A person id (from an earlier frame's ``people``): when that
            person is tracked in this frame, the row is theirs.

        Raises
        ------
        VideoError
            If the frame is not an image or the timestamp does not increase.
        """
        if not self._tasks:
            raise VideoError("this FeatureExtractor is closed; make a new one")
        rgb = as_rgb(frame)
        if self.options.mirrored:
            rgb = np.ascontiguousarray(rgb[:, ::-1])
        ms = self._check_time(timestamp_s)
        quiet = native_logs_silenced() if self._first else contextlib.nullcontext()
        self._first = False  # the first frame starts the graphs, which log to fd 2 too
        with quiet:
            return self._process(rgb, float(timestamp_s), ms, follow)

    def _check_time(self, timestamp_s: float) -> int:
        # Taken to the microsecond first: the same instant read from a video
        # (0.5005000000000001 s) and from a bag's nanoseconds (0.5005 s) must
        # give MediaPipe the same millisecond, or its filters drift apart.
        ms = int(round(round(float(timestamp_s), 6) * 1000.0))
        if self.mode == "video":
            if self._last_ms is not None and ms <= self._last_ms:
                raise VideoError(
                    f"timestamps must increase strictly: {timestamp_s:.3f} s after "
                    f"{self._last_ms / 1000:.3f} s"
                )
            self._last_ms = ms
        return ms

    def _detect(self, task, rgb: np.ndarray, ms: int, *, video: bool):
        image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB, data=rgb)
        return task.detect_for_video(image, ms) if video else task.detect(image)

    def _process(self, rgb: np.ndarray, t: float, ms: int, follow: int | None) -> FrameFeatures:
        o, video = self.options, self.mode == "video"
        lap = _Laps()
        people, poses, faces = self._find_people(rgb, ms, video, lap)
        boxes = [p["box"] for p in people]
        heads = [p.get("track_head") for p in people]
        ids = self._tracker.update(boxes, [appearance(rgb, b) for b in boxes], heads)
        chosen = self._row_person(people, ids, follow)
        found_parts, given = self._landmark_people(rgb, ms, video, people, ids, chosen, lap)
        out = self._person_rows(people, found_parts, given)
        out.sort(key=lambda p: p.distance_m)
        if chosen is None and out:
            chosen = out[0].person_id
        me = next((p for p in out if p.person_id == chosen), None)
        row = me.features if me is not None else np.zeros(N_FEATURES, dtype=np.float32)
        detected = me.detected if me is not None else np.zeros(len(PARTS), dtype=bool)
        confident = sum(score >= o.min_new_face_confidence for _, score in faces)
        seen = max(len(out), len(poses), confident, len(self._walkers))
        self._alone = self._alone + 1 if seen <= 1 else 0
        return FrameFeatures(t, row, detected, len(out), lap.ms, tuple(out), chosen,
                             given.n_ambiguous, seen, self._walkers)  # fmt: skip

    def _find_people(self, rgb: np.ndarray, ms: int, video: bool, lap: _Laps):
        """(the frame's people, largest first, the tracked bodies, the scanned faces)."""
        o = self.options
        h, w = self._frame_size = rgb.shape[:2]
        poses, extra = self._poses(rgb, ms, video)
        lap("pose")
        faces = []
        scan = not video or self._n_frames % o.scan_every == 0
        if o.find_faces:
            faces = self._scan_faces(rgb) if scan else self._last_faces
        lap("scan")
        every, fresh = o.people_stride, []
        if every and (not video or self._n_frames % every == 0):
            self._walkers = tuple(self._detector.detect(rgb))
            fresh = [box for box, _ in self._walkers]
        self._n_frames += 1
        lap("people")
        people = _people_from(poses + extra, self._followed, faces, w, h,
                              o.visibility_threshold, o.min_new_face_confidence)  # fmt: skip
        for person in people:  # followed by their own body landmarker until the next scan
            person["walker"] = person.get("walker") or any(person["pose"] is e for e in extra)
        _add_walkers(people, fresh)
        people.sort(key=lambda p: -p["box"].area)
        return people[: o.max_people], poses, faces

    def _landmark_people(self, rgb, ms: int, video: bool, people: list, ids: list,
                         chosen: int | None, lap: _Laps):  # fmt: skip
        """Body, face and hands of the people to landmark: ``(found_parts, given hands)``."""
        o = self.options
        h, w = rgb.shape[:2]
        live = set(ids)
        found_parts, found_hands = [], []
        for k, (person, pid) in enumerate(zip(people, ids, strict=True)):
            parts = PersonLandmarks(pose=person["pose"])
            landmark = o.people == "all" or pid == chosen
            if landmark:
                slot = self._slot_for(pid, live)
                if person["pose"] is None and not self._find_body(slot, rgb, person, people, ms):
                    lap("body")
                    continue  # the body of someone else (a second face box on one person)
                lap("body")
                parts = self._face(slot, rgb, person, ms, video)
                lap("face")
                found_hands += self._hands_in_crops(k, slot, rgb, person["pose"], ms, video)
                lap("hand")
            found_parts.append((k, pid, landmark, parts))
        given = self._assign_hands(found_hands, people, ids, w, h)
        lap("hand")
        if given.disputed and self._second_looks(rgb, people, given.disputed):
            lap("body")
            given = self._assign_hands(found_hands, people, ids, w, h)
            lap("hand")
        self._last_poses = {pid: p["pose"] for p, pid in zip(people, ids, strict=True)
                            if p["pose"] is not None}  # fmt: skip
        return found_parts, given

    def _person_rows(self, people: list, found_parts: list, given) -> list[PersonFeatures]:
        """Each person's row; remembers the faces and walkers to follow until the next scan."""
        o = self.options
        out, faces_seen = [], []
        for k, pid, landmark, parts in found_parts:
            person = people[k]
            parts = replace(parts, pose=person["pose"], left_hand=given.hands.get((k, "left")),
                            right_hand=given.hands.get((k, "right")))  # fmt: skip
            row, detected = build_row(parts, visibility_threshold=o.visibility_threshold)
            if not detected.any() and (landmark or person.get("walker")):
                continue  # a face or a box that neither a body nor a face mesh confirms
            dist = float(distance_m(row[None, :])[0])
            out.append(PersonFeatures(pid, person["box"], row, detected, landmark, dist))
            if parts.face is not None:  # followed until the next scan
                faces_seen.append((Box.around(parts.face[:, :2]), 1.0))
            elif person["face_box"] is not None:
                faces_seen.append((person["face_box"], 1.0))
        self._last_faces = faces_seen
        # every body not from the tracking landmarker is looked for again where it was
        h, w = self._frame_size
        self._followed = [
            (people[k]["box"], _head_box(parts.pose, w, h, o.visibility_threshold))
            for k, _, _, parts in found_parts
            if parts.pose is not None and parts.pose is not self._tracked_pose
        ]  # fmt: skip
        return out

    def _bodies_due(self) -> bool:
        """Whether the 2-body scan runs on this frame (VIDEO mode with ``num_poses`` > 1).

        Halfway between two face scans (no frame pays for both), and on the
        first frame, which starts every graph anyway (its first run costs
        about twice a later one); while one person has been alone for
        ``alone_frames``, only every ``alone_scan_every`` frames.
        """
        o, n = self.options, self._n_frames
        if n == 0:
            return True
        if n % o.scan_every != o.scan_every // 2:
            return False
        alone = o.alone_frames and self._alone >= o.alone_frames
        return not alone or n - self._last_bodies >= o.alone_scan_every

    def _poses(self, rgb: np.ndarray, ms: int, video: bool) -> tuple[list, list]:
        """(the tracked bodies, the other bodies) of the frame.

        On the 2-body scan's frames the scan's body that continues the one
        tracked in the last frame (IoU >= 0.5) stands for it, and the tracking
        PoseLandmarker skips the frame (it would landmark that body a second
        time, about 25 ms); when the scan does not find it, it runs as usual.
        """
        thr = self.options.visibility_threshold
        scanned = []
        if "bodies" in self._tasks and self._bodies_due():
            self._last_bodies = self._n_frames
            scanned = self._scan_bodies(rgb)
        mine = _continuing(scanned, self._tracked_box, thr)
        if mine is None:
            found = self._detect(self._tasks["pose"], rgb, ms, video=video)
            poses = [_points(p, with_visibility=True) for p in found.pose_landmarks]
            box = pose_box(poses[0], thr) if poses else None
            if video and box is not None and not _continues(box, self._tracked_box):
                poses = self._lost_track()
        else:
            poses = [scanned.pop(mine)]
        poses = _distinct(poses)  # IMAGE mode: two of the poses can be one body's
        self._tracked_box = pose_box(poses[0], thr) if poses else None
        self._tracked_pose = poses[0] if poses else None
        known = [b for b in (pose_box(p, thr) for p in poses) if b is not None]
        extra = []
        for pose in scanned:
            box = pose_box(pose, thr)
            if box is not None and all(box.iou(k) < 0.5 for k in known):
                extra.append(pose)
                known.append(box)
        return poses, extra

    def _lost_track(self) -> list:
        """No tracked body this frame: the tracking PoseLandmarker kept one that is not a body.

        After the person it tracked has left, MediaPipe's landmarker can go on
        with a pose shrinking on the background (its presence score stays
        high) and never looks for a body again; a new one (about 80 ms, once
        a departure) detects afresh from the next frame.
        """
        with native_logs_silenced():
            self._tasks.pop("pose").close()
            self._tasks["pose"] = self._make("pose", num=1, video=True)
        return []

    def _scan_bodies(self, rgb: np.ndarray) -> list[np.ndarray]:
        """Every body of the frame: the PoseLandmarker for several, in IMAGE mode."""
        found = self._detect(self._tasks["bodies"], rgb, 0, video=False).pose_landmarks
        return [_points(lm, with_visibility=True) for lm in found]

    def _assign_hands(self, found: list, people: list, ids: list[int], w: int, h: int):
        """Every hand found to the arm it continues, over everyone in view.

        The people seen in the last frame but missed in this one compete too,
        with their last pose (a body the pose model loses for a frame still
        reaches across the others): a hand they claim is left out, counted.
        In VIDEO mode so do the last poses of the people in view, whose arms
        can only make another person's claim ambiguous. The last frame's
        poses: ``_last_poses``, set once a frame (:meth:`_landmark_people`).
        """
        o = self.options
        poses = [p["pose"] for p in people]
        absent = [pose for pid, pose in self._last_poses.items() if pid not in ids]
        given = assign_hands(
            merge_hands(found, w, h, o.hands.same_hand_frac),
            poses + absent, w, h, o.visibility_threshold, o.hands,
            [self._last_poses.get(pid) for pid in ids] if self.mode == "video" else None,
        )  # fmt: skip
        theirs = [key for key in given.hands if key[0] >= len(people)]
        for key in theirs:
            del given.hands[key]
        return replace(given, n_ambiguous=given.n_ambiguous + len(theirs))

    def _second_looks(self, rgb: np.ndarray, people: list, disputed) -> bool:
        """Better arms for the people who disputed a hand, each looked at alone in its crop.

        In a crop that holds two people, a pose model can put one person's
        wrist on the other's arm and lose the arm's own wrist (issue 21: her
        wrist on his forearm, his wrist not in view). Each person in the
        dispute is looked at again on the square around their box with the
        other people's heads greyed (IMAGE mode); an arm whose wrist was not
        in view and is in view there is taken from that pose (the rest of the
        pose stays). Returns whether any arm was replaced (then the hands are
        given again, once).
        """
        h, w = rgb.shape[:2]
        task = self._tasks["pose"] if self.mode == "image" else self._tasks.get("bodies")
        changed = False
        for k in sorted(disputed) if task is not None else ():
            if k >= len(people) or people[k]["pose"] is None:
                continue  # someone seen in the last frame only, or without a body
            again = self._alone_in_crop(task, rgb, people[k], people, w, h)
            if again is not None:
                pose = _with_arms_seen(people[k]["pose"], again, self.options.visibility_threshold)
                changed |= pose is not people[k]["pose"]
                people[k]["pose"] = pose
        return changed

    def _alone_in_crop(self, task, rgb: np.ndarray, person: dict, people: list, w: int, h: int):
        """The person's pose on the square around their box, the others' heads greyed, or None."""
        crop = _square_around(person["box"], w, h, self.options.body_crop_px)
        head = person["face_box"] or person["head"]
        margin = 0.1 * max(head.width, head.height)
        poses = self._poses_on_crop(task, rgb, crop, person, people, 0, False)
        return next((p for p in poses if head.contains(p[:1], margin=margin).all()), None)

    def _poses_on_crop(self, task, rgb: np.ndarray, crop: Crop, person: dict, people: list,
                       ms: int, video: bool) -> list[np.ndarray]:  # fmt: skip
        """The poses ``task`` finds on a crop, the heads of everyone but ``person`` greyed.

        In frame coordinates. The pose detector keys on faces, and a crop
        around one person often holds another.
        """
        h, w = rgb.shape[:2]
        image = _grey_heads(self._crop(rgb, crop), crop, _heads_of_others(person, people), w, h)
        poses = []
        for lm in self._detect(task, image, ms, video=video).pose_landmarks:
            pose = _points(lm, with_visibility=True)
            pose[:, :3] = crop.to_frame(pose[:, :3], w, h)
            poses.append(pose)
        return poses

    def _row_person(self, people: list, ids: list[int], follow: int | None) -> int | None:
        """The person whose face and hands are landmarked in ``"nearest"`` mode."""
        if follow is not None and follow in ids:
            return follow
        if self.options.people == "all" or not people:
            return None  # decided by distance once every row is built
        thr = self.options.visibility_threshold
        rough = dict(zip(ids, (_rough_distance(p, thr) for p in people), strict=True))
        nearest = min(rough, key=rough.get)
        last = self._last_chosen
        # the row stays on its person unless someone else is clearly nearer (by 25 %):
        # the proxies of two people at similar distances cross back and forth
        if last in rough and rough[nearest] > 0.75 * rough[last]:
            nearest = last
        self._last_chosen = nearest
        return nearest

    def _scan_faces(self, rgb: np.ndarray) -> list[tuple[Box, float]]:
        """Faces on square tiles (side = the frame's short side, half overlapping), merged.

        And on some of the tiles of half that side (``small_face_tiles``), in turn.
        """
        h, w = rgb.shape[:2]
        n = self.options.small_face_tiles
        if self.mode == "image" and n:
            n = -1  # a still: all of them
        tiles, self._small_tile = _scan_tiles(w, h, n, self._small_tile)
        boxes: list[tuple[Box, float]] = []
        for x0, y0, size in tiles:
            tile = np.ascontiguousarray(rgb[y0 : y0 + size, x0 : x0 + size])
            for d in self._detect(self._tasks["scan"], tile, 0, video=False).detections:
                score = float(d.categories[0].score) if d.categories else 0.0
                if size < min(h, w) and score < self.options.min_small_face_confidence:
                    continue  # found on a small tile only: its false alarms score higher
                bb = d.bounding_box
                box = Box((x0 + bb.origin_x) / w, (y0 + bb.origin_y) / h,
                          (x0 + bb.origin_x + bb.width) / w, (y0 + bb.origin_y + bb.height) / h)  # fmt: skip
                boxes.append((box, score))
        return _merge_boxes(boxes)

    def _crop(self, rgb: np.ndarray, crop: Crop) -> np.ndarray:
        import cv2

        return cv2.warpAffine(
            rgb, crop.affine(), (crop.size, crop.size), flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0),
        )  # fmt: skip

    def _find_body(self, slot: _Slot, rgb: np.ndarray, person: dict, people: list, ms: int):
        """A pose for a person found without one, on the crop where their body is.

        Where: around the box of the body followed from the last frame, else
        below the face, else the person detector's box. The body must be
        theirs: its nose inside their face box (or their last head box), else
        its centre inside the detector's box. The other people's heads are
        greyed out in the crop: the pose detector keys on faces, and a crop
        around someone reaching across another person holds that person
        too. The slot's own PoseLandmarker (VIDEO mode: it tracks the body
        from frame to frame). Returns False when the body found is already
        another person's (a second face box on one person), True otherwise.
        """
        o, video = self.options, self.mode == "video"
        h, w = rgb.shape[:2]
        if slot.body is None:
            with native_logs_silenced():
                slot.body = self._make("pose", video=video)
        crop, anchor, by_nose = _body_search(person, w, h, o.body_crop_px)
        for pose in self._poses_on_crop(slot.body, rgb, crop, person, people, ms, video):
            probe = pose[:1] if by_nose else np.array([Box.around(pose).center])
            margin = 0.1 * max(anchor.width, anchor.height) if by_nose else 0.0
            if not anchor.contains(probe, margin=margin).all():
                continue
            body = pose_box(pose, o.visibility_threshold)
            if body is None or not _continues(body, person.get("follow")):
                continue
            others = [p for p in people if p is not person and p["pose"] is not None]
            if any(body.iou(p["box"]) > 0.5 or _same_body(pose, p["pose"]) for p in others):
                return False
            face = person["face_box"]
            person["pose"], person["box"] = pose, body.union(face) if face is not None else body
            return True
        return True

    def _face(self, slot: _Slot, rgb, person: dict, ms: int, video: bool) -> PersonLandmarks:
        """The person's pose, and their face mesh from the crop around their head."""
        o = self.options
        h, w = rgb.shape[:2]
        pose = person["pose"]
        face = blend = None
        crop = None
        if pose is not None:
            crop = face_crop(pose, w, h, o.visibility_threshold, o.face_crop_px)
        if crop is None and person["face_box"] is not None:
            crop = face_crop_from_box(person["face_box"], w, h, o.face_crop_px)
        if crop is not None:
            found = self._detect(slot.face, self._crop(rgb, crop), ms, video=video)
            if found.face_landmarks:
                mesh = crop.to_frame(_points(found.face_landmarks[0]), w, h)
                if _centred(mesh, crop, w, h):
                    face = mesh
                    blend = _blendshapes(found.face_blendshapes[0])
        return PersonLandmarks(pose, face, blend)

    def _hands_in_crops(self, k: int, slot: _Slot, rgb, pose, ms: int, video: bool) -> list:
        """(person index, side, hand points) of every hand found in the crops at k's wrists.

        In VIDEO mode a hand found in the last frame is looked for on a crop
        that moves with the hand, by small steps, as long as it is still near
        the wrist: the HandLandmarker tracks it in the crop's coordinates,
        and a crop that moves with the pose's wrist (which lags or jumps when
        arms cross) loses it and pays for the palm detector again. Whose hand
        each is, is decided later, over everyone
        (:func:`~sayhi.features._people.assign_hands`).
        """
        if pose is None:
            return []
        o = self.options
        h, w = rgb.shape[:2]
        found_hands = []
        for side in ("left", "right"):
            hc = hand_crop(pose, side, w, h, o.visibility_threshold, o.hand_crop_px)
            if hc is not None and video:
                hc = _follow_hand(slot.hand_at.get(side), hc)
            slot.hand_at.pop(side, None)
            if hc is None or hc.side < o.min_hand_px:
                continue
            found = self._detect(slot.hands[side], self._crop(rgb, hc), ms, video=video)
            hands = [hc.to_frame(_points(lm), w, h) for lm in found.hand_landmarks]
            if hands:
                slot.hand_at[side] = _kept_around(hc, hands[0][:, :2].mean(axis=0) * (w, h))
            found_hands += [(k, side, points) for points in hands]
        return found_hands


def _kept_around(crop: Crop, hand: np.ndarray) -> Crop:
    """The crop to look for a hand next, found at ``hand`` (pixels) in ``crop``.

    Moved towards the hand by at most a tenth of its side: the HandLandmarker
    tracks the hand in the crop's coordinates, and follows it over a small
    shift, not over a jump.
    """
    step = np.clip(hand - (crop.cx, crop.cy), -0.1 * crop.side, 0.1 * crop.side)
    return Crop(float(crop.cx + step[0]), float(crop.cy + step[1]), crop.side, crop.size)


def _follow_hand(last: Crop | None, at_wrist: Crop) -> Crop:
    """The crop to look for a hand in: where it was found last (``last``), if still near.

    Near: its centre within one crop side of the wrist's crop. Its side stays
    unless the wrist's crop has grown or shrunk by a third (the person came
    nearer or went away).
    """
    if last is None or np.hypot(last.cx - at_wrist.cx, last.cy - at_wrist.cy) > at_wrist.side:
        return at_wrist
    side = last.side if 0.75 <= at_wrist.side / last.side <= 1.33 else at_wrist.side
    return Crop(last.cx, last.cy, side, at_wrist.size)


def _continuing(poses: list, last: Box | None, thr: float) -> int | None:
    """The index of the pose whose box continues ``last`` best (IoU >= 0.5), or None."""
    if last is None:
        return None
    overlap = [b.iou(last) if b is not None else 0.0 for b in (pose_box(p, thr) for p in poses)]
    if not overlap or max(overlap) < 0.5:
        return None
    return int(np.argmax(overlap))


def _tiles(w: int, h: int, side: int) -> list[tuple[int, int]]:
    """Top-left corners of square tiles covering a w×h frame, overlapping by half."""

    def starts(length: int) -> list[int]:
        if length <= side:
            return [0]
        n = int(np.ceil((length - side) / (side / 2))) + 1
        return sorted({int(round(v)) for v in np.linspace(0, length - side, n)})

    return [(x, y) for y in starts(h) for x in starts(w)]


def _scan_tiles(w: int, h: int, n_small: int, start: int) -> tuple[list, int]:
    """The face scan's tiles ``(x0, y0, side)`` of a w×h frame, and the next ``start``.

    Every tile of the frame's short side, and ``n_small`` of the tiles of
    half that side from the ``start``-th on, in turn (all of them if
    ``n_small`` is negative or at least their number; none if 0).
    """
    side = min(w, h)
    tiles = [(x0, y0, side) for x0, y0 in _tiles(w, h, side)]
    small = [(x0, y0, side // 2) for x0, y0 in _tiles(w, h, side // 2)] if side >= 64 else []
    if n_small < 0 or n_small >= len(small) or not small:
        return tiles + small, start
    start %= len(small)
    return tiles + (small + small)[start : start + n_small], (start + n_small) % len(small)


def _merge_boxes(boxes: list[tuple[Box, float]], iou: float = 0.3) -> list[tuple[Box, float]]:
    """One (box, score) per face seen in overlapping tiles."""
    return non_max_suppression(boxes, iou)


def _people_from(
    poses: list, followed: list[tuple[Box, Box | None]], faces: list[tuple[Box, float]],
    w: int, h: int, thr: float, min_new: float,
) -> list[dict]:  # fmt: skip
    """People from poses, followed bodies and (face box, score).

    A followed body (``(box, head box or None)`` of a body found in the last
    frame that no pose of this frame continues: overlaps by IoU above 0.5 or
    has its head where the followed head was) is a person whose body is
    looked for again on a crop of that box. A face at a pose's or a followed
    body's head is that person's; a face at nobody's head is a person of its
    own if its score is at least ``min_new`` (faces followed from the last
    frame have score 1).
    """
    people = []
    for pose in poses:
        box = pose_box(pose, thr)
        if box is None:
            continue
        head = _head_box(pose, w, h, thr)
        people.append({"pose": pose, "face_box": None, "box": box, "head": head or box,
                       "track_head": head})  # fmt: skip
    for box, head in followed:
        centre = np.array([(head or box).center])
        if all(p["box"].iou(box) <= 0.5 and not p["head"].contains(centre).all() for p in people):
            people.append({"pose": None, "face_box": None, "box": box, "head": head or box,
                           "walker": True, "follow": box, "follow_head": head,
                           "track_head": head})  # fmt: skip
    for face, score in faces:
        centre = np.array([face.center])
        owner = next((p for p in people if p["head"].contains(centre).all()), None)
        if owner is not None:
            if owner["face_box"] is None:
                owner["face_box"] = face
                owner["box"] = owner["box"].union(face)
                if owner["pose"] is None and owner["track_head"] is None:  # a walker's face
                    owner["track_head"] = face_crop_from_box(face, w, h, 1).box(w, h)
            continue
        if score >= min_new:
            people.append({"pose": None, "face_box": face, "box": _body_box(face), "head": face,
                           "track_head": face_crop_from_box(face, w, h, 1).box(w, h)})  # fmt: skip
    return people


def _add_walkers(people: list[dict], walkers: list[Box]) -> None:
    """A person detector's boxes that are nobody's yet become people whose bodies are looked for.

    A box is somebody's when it overlaps them (IoU > 0.2) or its centre is
    inside their box.
    """
    for box in walkers:
        centre = np.array([box.center])
        if any(p["box"].iou(box) > 0.2 or p["box"].contains(centre).all() for p in people):
            continue
        people.append({"pose": None, "face_box": None, "box": box, "head": box, "walker": True})


def _body_search(person: dict, w: int, h: int, size: int) -> tuple[Crop, Box, bool]:
    """Where to look for a person's body: (crop, anchor box, whether the nose must be in it)."""
    face, follow, head = person["face_box"], person.get("follow"), person.get("follow_head")
    if follow is not None and (face or head) is not None:
        # where their body was in the last frame, and below their face (a crop around
        # the last box alone shrinks with a body seen in part, frame after frame)
        below = body_crop_from_face(face or _shrunk(head, 1 / 2.2), w, h, size)
        region = follow.union(below.box(w, h))
        return _square_around(region, w, h, size), face or head, True
    if face is not None:
        return body_crop_from_face(face, w, h, size), face, True
    return _square_around(person["box"], w, h, size), person["box"], False


def _continues(body: Box, follow: Box | None) -> bool:
    """Whether a body found on the crop of one followed from the last frame can be it.

    Not when it has under half the area of the followed box and overlaps it
    by an IoU under 0.3: the PoseLandmarker in VIDEO mode keeps a pose going
    after the person has left, shrinking on the background (a tower in
    ``home.jpg``), and the id would go on with it. On the test media a
    followed body's box kept at least 0.55 of its area, and an IoU of 0.24.
    """
    return follow is None or body.iou(follow) >= 0.3 or body.area >= 0.5 * follow.area


def _heads_of_others(person: dict, people: list) -> list[Box]:
    """The heads of the other people with a body or a face, except any over this one's head."""
    mine = person["face_box"] or person["head"]
    heads = []
    for p in people:
        if p is person or (p["pose"] is None and p["face_box"] is None):
            continue
        head = p["face_box"] or _shrunk(p["head"], 0.6)
        if head.intersection(mine) == 0.0:
            heads.append(head)
    return heads


def _shrunk(box: Box, factor: float) -> Box:
    """The box scaled by ``factor`` about its centre."""
    (cx, cy), hw, hh = box.center, box.width * factor / 2, box.height * factor / 2
    return Box(cx - hw, cy - hh, cx + hw, cy + hh)


def _grey_heads(image: np.ndarray, crop: Crop, heads: list[Box], w: int, h: int) -> np.ndarray:
    """The crop with the given heads (frame-normalised boxes) painted mid-grey."""
    if not heads:
        return image
    s = crop.size / crop.side
    for head in heads:
        x0, x1 = ((np.array([head.x0, head.x1]) * w - crop.x0) * s).round().astype(int)
        y0, y1 = ((np.array([head.y0, head.y1]) * h - crop.y0) * s).round().astype(int)
        image[max(y0, 0) : max(y1, 0), max(x0, 0) : max(x1, 0)] = 128
    return image


def _with_arms_seen(pose: np.ndarray, again: np.ndarray, thr: float) -> np.ndarray:
    """``pose`` with each arm whose wrist it does not see and ``again`` does taken from ``again``.

    The same array when no arm is taken.
    """
    out = pose
    for wrist, elbow, pinky, index in ARM.values():
        if pose[wrist, 3] < thr <= again[wrist, 3]:
            arm = [elbow, wrist, pinky, index, wrist + 6]  # + 6: the thumb of that side
            out = out.copy() if out is pose else out
            out[arm] = again[arm]
    return out


def _distinct(poses: list) -> list:
    """The poses in order, less each that lies on the body of one before it.

    On it: :func:`_same_body`, or both shoulders within a quarter of the
    shoulder width of the other's. The multi-pose landmarker (IMAGE mode)
    can land twice on one body (issue 21: on Messi in crossing stills, noses
    33 px apart and shoulders 7 px, or noses 13 px and shoulders 6 and 17
    px: a second row of his, which took the astronaut's face for its own).
    """
    kept: list[np.ndarray] = []
    for pose in poses:
        if not any(_same_body(pose, k) or _same_shoulders(pose, k) for k in kept):
            kept.append(pose)
    return kept


def _same_shoulders(a: np.ndarray, b: np.ndarray) -> bool:
    """Both shoulders of two poses within a quarter shoulder width of each other."""
    width = max(float(np.linalg.norm(a[11, :2] - a[12, :2])), 1e-3)
    return float(np.linalg.norm(a[[11, 12], :2] - b[[11, 12], :2], axis=1).max()) < 0.25 * width


def _same_body(a: np.ndarray, b: np.ndarray) -> bool:
    """Two poses of one body: nose and shoulders within a quarter shoulder width of each other."""
    idx = [0, 11, 12]
    gap = float(np.linalg.norm(a[idx, :2] - b[idx, :2], axis=1).mean())
    width = max(float(np.linalg.norm(a[11, :2] - a[12, :2])), 1e-3)
    return gap < 0.25 * width


def _square_around(box: Box, w: int, h: int, size: int) -> Crop:
    """The square crop around a whole-body box, 1.2 times its longer side (pixels)."""
    cx, cy = box.center
    return Crop(cx * w, cy * h, 1.2 * max(box.width * w, box.height * h, 8.0), size)


def _rough_distance(person: dict, thr: float) -> float:
    """The distance proxy before face and hands are landmarked: from the pose, else the face box."""
    if person["pose"] is not None:
        row, _ = build_row(PersonLandmarks(pose=person["pose"]), visibility_threshold=thr)
        return float(distance_m(row[None, :])[0])
    o = DistanceOptions()
    if person["face_box"] is None:
        return o.max_m  # a walker: far (the person detector finds people too small for pose)
    width = max(person["face_box"].width, 1e-6)
    return float(np.clip(o.fx * o.face_width_m / width, o.min_m, o.max_m))  # as distance_m


def _head_box(pose: np.ndarray, w: int, h: int, thr: float) -> Box | None:
    """The square of a pose's head (as its face is looked for in), None if not in view."""
    head = face_crop(pose, w, h, thr, 1)
    return head.box(w, h) if head is not None else None


def _body_box(face: Box) -> Box:
    """Where the body of a face is, roughly (3 face widths wide, 7 face heights down)."""
    cx = face.center[0]
    return Box(max(0.0, cx - 1.5 * face.width), face.y0,
               min(1.0, cx + 1.5 * face.width), min(1.0, face.y0 + 7 * face.height))  # fmt: skip


def _centred(mesh: np.ndarray, crop: Crop, w: int, h: int) -> bool:
    """A face found in a head crop is that head's only if it lies near the crop's centre."""
    cx, cy = mesh[:, 0].mean() * w, mesh[:, 1].mean() * h
    return bool(np.hypot(cx - crop.cx, cy - crop.cy) <= 0.35 * crop.side)


def _points(landmarks, *, with_visibility: bool = False) -> np.ndarray:
    if with_visibility:
        a = [(p.x, p.y, p.z, p.visibility if p.visibility is not None else 0.0) for p in landmarks]
    else:
        a = [(p.x, p.y, p.z) for p in landmarks]
    # MediaPipe never gives NaN in practice; the schema forbids it, so be sure.
    return np.nan_to_num(np.asarray(a, dtype=np.float32), nan=0.0)


def _blendshapes(categories) -> np.ndarray:
    names = tuple(c.category_name for c in categories)
    if names != BLENDSHAPES:
        # A different face model would silently shift every blendshape column.
        raise ConfigError(
            "the face model's blendshapes do not match sayhi.schema.BLENDSHAPES "
            f"(got {len(names)}, first {names[:3]}); use MediaPipe's face_landmarker.task"
        )
    return np.array([c.score for c in categories], dtype=np.float32)


def extract_image(
    frame: np.ndarray, options: ExtractorOptions = ExtractorOptions()
) -> FrameFeatures:
    """Features of one still image, with fresh IMAGE-mode landmarkers.

    Parameters
    ----------
    frame : ndarray (H, W, 3) uint8 RGB
    options : ExtractorOptions

    Returns
    -------
    FrameFeatures
        With ``timestamp_s`` 0.0.
    """
    with FeatureExtractor(options, mode="image") as extractor:
        return extractor.process(frame, 0.0)
