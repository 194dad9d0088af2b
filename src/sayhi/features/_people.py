"""People in a frame: boxes, crops, tracking, and which person a row is about. Pure.

Everything here works on plain arrays in normalised image coordinates
(x right, y down, both in [0, 1] over the frame); the extractor feeds it
MediaPipe's outputs and cuts the crops it describes.

One person, one row
-------------------
A person is a body (a pose) and/or a face, with a box. The face and the
hands of a row are looked for *inside that person's crops* (around the
pose's head and wrists), so a row can only hold one person's parts, and a
hand is the left hand because it is at the body's left wrist (the
HandLandmarker's own handedness guess is not used).

Tracking
--------
:class:`PersonTracker` gives each person a stable id (1, 2, ...) across
frames by box overlap (greedy, largest overlap first), with a centre-distance
fallback for fast movers. A person unseen for up to ``max_hidden`` frames
(hidden behind someone) is found again by a cheap appearance signature of
their box (colour histograms) where their motion, carried on, would have
taken them, or where they were last seen (someone hidden behind another
person often waits there, and the last frames of a person going out of
view give a motion that is not theirs); after that they are gone and a
newcomer gets a fresh id.

The person the paper means
--------------------------
:func:`choose_person` picks, over a whole video, the track that spends the
most frames in the interaction area (distance proxy at most
``interaction_area_m``); ties go to the one that comes closest (lowest 10th
percentile of distance), then to the one seen longest, then to the lower id.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi._option import option
from sayhi.errors import ConfigError

__all__ = [
    "Box",
    "Crop",
    "HandAssignment",
    "HandDetection",
    "HandOptions",
    "PersonTracker",
    "PeopleOptions",
    "TrackSummary",
    "appearance",
    "assign_hands",
    "choose_person",
    "face_crop",
    "hand_crop",
    "merge_hands",
    "non_max_suppression",
    "body_crop_from_face",
    "pose_box",
    "similarity",
    "summarise_tracks",
]

#: Pose landmark indices (BlazePose 33).
NOSE, L_EAR, R_EAR, L_SHOULDER, R_SHOULDER = 0, 7, 8, 11, 12
L_ELBOW, R_ELBOW, L_WRIST, R_WRIST = 13, 14, 15, 16
L_PINKY, R_PINKY, L_INDEX, R_INDEX = 17, 18, 19, 20
HEAD_POINTS = tuple(range(11))  # nose, eyes, ears, mouth
#: wrist, elbow, pinky, index of each side
ARM = {"left": (L_WRIST, L_ELBOW, L_PINKY, L_INDEX), "right": (R_WRIST, R_ELBOW, R_PINKY, R_INDEX)}


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in normalised image coordinates."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        return max(0.0, self.x1 - self.x0)

    @property
    def height(self) -> float:
        return max(0.0, self.y1 - self.y0)

    @property
    def area(self) -> float:
        return self.width * self.height

    @property
    def center(self) -> tuple[float, float]:
        return (self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2

    def intersection(self, other: Box) -> float:
        """The area the two boxes share."""
        w = min(self.x1, other.x1) - max(self.x0, other.x0)
        h = min(self.y1, other.y1) - max(self.y0, other.y0)
        return max(0.0, w) * max(0.0, h)

    def iou(self, other: Box) -> float:
        inter = self.intersection(other)
        union = self.area + other.area - inter
        return inter / union if union > 0 else 0.0

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which of the (N, >=2) points lie inside the box grown by ``margin`` (normalised)."""
        p = np.asarray(points)
        return (
            (p[:, 0] >= self.x0 - margin)
            & (p[:, 0] <= self.x1 + margin)
            & (p[:, 1] >= self.y0 - margin)
            & (p[:, 1] <= self.y1 + margin)
        )

    def union(self, other: Box) -> Box:
        return Box(
            min(self.x0, other.x0), min(self.y0, other.y0),
            max(self.x1, other.x1), max(self.y1, other.y1),
        )  # fmt: skip

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.x0, self.y0, self.x1, self.y1)

    @classmethod
    def around(cls, points: np.ndarray) -> Box:
        p = np.asarray(points)
        return cls(float(p[:, 0].min()), float(p[:, 1].min()),
                   float(p[:, 0].max()), float(p[:, 1].max()))  # fmt: skip


@dataclass(frozen=True)
class Crop:
    """A square region of a W×H frame (pixels), resampled to ``size`` × ``size``.

    Landmarks found in the crop (normalised to the crop) go back to the frame
    with :meth:`to_frame`.
    """

    cx: float
    cy: float
    side: float
    size: int

    @property
    def x0(self) -> float:
        return self.cx - self.side / 2

    @property
    def y0(self) -> float:
        return self.cy - self.side / 2

    def to_frame(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """(N, 3) crop-normalised x, y, z → frame-normalised (z scaled like x, as MediaPipe's)."""
        p = np.array(points, dtype=np.float32, copy=True)
        p[:, 0] = (self.x0 + p[:, 0] * self.side) / width
        p[:, 1] = (self.y0 + p[:, 1] * self.side) / height
        if p.shape[1] > 2:
            p[:, 2] = p[:, 2] * self.side / width
        return p

    def box(self, width: int, height: int) -> Box:
        return Box(self.x0 / width, self.y0 / height,
                   (self.x0 + self.side) / width, (self.y0 + self.side) / height)  # fmt: skip

    def affine(self) -> np.ndarray:
        """The 2×3 matrix taking frame pixels to crop pixels (for ``cv2.warpAffine``)."""
        s = self.size / self.side
        return np.array([[s, 0.0, -self.x0 * s], [0.0, s, -self.y0 * s]], dtype=np.float64)


def _visible(pose: np.ndarray, idx, thr: float) -> np.ndarray:
    """Indices among ``idx`` that are visible and inside the frame."""
    idx = np.asarray(idx)
    p = pose[idx]
    ok = (p[:, 3] >= thr) & (p[:, 0] >= 0) & (p[:, 0] <= 1) & (p[:, 1] >= 0) & (p[:, 1] <= 1)
    return idx[ok]


def pose_box(pose: np.ndarray, thr: float) -> Box | None:
    """The box of a pose's visible, in-frame landmarks (None if fewer than 3)."""
    idx = _visible(pose, range(len(pose)), thr)
    if len(idx) < 3:
        return None
    return Box.around(pose[idx])


def face_crop(pose: np.ndarray, width: int, height: int, thr: float, size: int) -> Crop | None:
    """The square around a pose's head in which its face is looked for.

    The face is about 0.37 shoulder widths wide and the ears mark its width;
    the crop is 2.2 face widths, so the face fills about half of it (what
    the face detector of the FaceLandmarker finds best).
    """
    head = _visible(pose, HEAD_POINTS, thr)
    if len(head) < 2:
        return None
    px = pose[:, :2] * (width, height)
    cx, cy = px[head].mean(axis=0)
    return Crop(float(cx), float(cy), 2.2 * _face_width(pose, width, height, thr), size)


def _face_width(pose: np.ndarray, width: int, height: int, thr: float) -> float:
    """A pose's face width in pixels: its head points' spread, ears, 0.37 shoulder widths."""
    head = _visible(pose, HEAD_POINTS, thr)
    px = pose[:, :2] * (width, height)
    widths = [float(np.ptp(px[head, 0]))] if len(head) else []
    if all(i in head for i in (L_EAR, R_EAR)):
        widths.append(float(np.linalg.norm(px[L_EAR] - px[R_EAR])))
    if min(pose[L_SHOULDER, 3], pose[R_SHOULDER, 3]) >= thr:
        widths.append(0.37 * float(np.linalg.norm(px[L_SHOULDER] - px[R_SHOULDER])))
    return max(max(widths, default=0.0), 8.0)


def face_crop_from_box(face: Box, width: int, height: int, size: int) -> Crop:
    """The crop around a face detector's box (for a person found by face only)."""
    cx, cy = face.center
    side = 2.2 * max(face.width * width, face.height * height, 8.0)
    return Crop(cx * width, cy * height, side, size)


def body_crop_from_face(face: Box, width: int, height: int, size: int) -> Crop:
    """Where to look for the body of a person whose face alone was found.

    A standing adult is about 7.5 heads tall; the crop is a square of 7 face
    heights, its top a little above the face, clipped to the frame's height.
    """
    fh = max(face.height * height, face.width * width, 8.0)
    side = min(7.0 * fh, float(max(width, height)))
    cx = face.center[0] * width
    cy = face.y0 * height - 0.5 * fh + side / 2
    return Crop(cx, cy, side, size)


#: A hand crop is at least this many face widths (a hand is about 1.3 face widths
#: long): a forearm pointing at the camera, or a pose whose wrist lags behind the
#: hand, gives a crop too small to hold the hand.
HAND_CROP_FACES = 3.0


def hand_crop(
    pose: np.ndarray, side: str, width: int, height: int, thr: float, size: int
) -> Crop | None:
    """The square around one of the body's hands, or None if its wrist is not in view.

    Centred between the wrist and the pose's finger points; about 1.2 forearm
    lengths wide (a hand is about 0.7 forearms long), at least three times
    the wrist-to-finger distance.
    """
    wrist, elbow, pinky, index = ARM[side]
    if len(_visible(pose, [wrist], thr)) == 0:
        return None
    px = pose[:, :2] * (width, height)
    fingers = [i for i in (pinky, index) if pose[i, 3] >= thr * 0.5]
    centre = px[[wrist, *fingers]].mean(axis=0)
    sizes = [24.0]
    if fingers:
        sizes.append(3.0 * float(np.linalg.norm(px[fingers].mean(axis=0) - px[wrist])))
    if pose[elbow, 3] >= thr * 0.5:
        sizes.append(1.2 * float(np.linalg.norm(px[elbow] - px[wrist])))
    sizes.append(HAND_CROP_FACES * _face_width(pose, width, height, thr))
    return Crop(float(centre[0]), float(centre[1]), max(sizes), size)


#: Hand landmarks: wrist, and the knuckle of the middle finger (the hand's axis).
HAND_WRIST, HAND_MIDDLE_MCP = 0, 9
#: BlazePose shoulders by side.
SHOULDER = {"left": L_SHOULDER, "right": R_SHOULDER}


@dataclass(frozen=True)
class HandOptions:
    """How detected hands are given to people's wrists (:func:`assign_hands`).

    Parameters
    ----------
    max_wrist_forearms : float
        A hand's wrist must lie within this many forearm lengths of a pose
        wrist to be that arm's (half the hand crop: 0.6).
    min_alignment : float
        Least cosine between the forearm (elbow to wrist) and the hand
        (wrist to middle knuckle): a hand continues its forearm.
    other_crop_cost : float
        Added to the cost of an arm whose own crop did not find the hand.
    ambiguity_margin : float
        A hand whose best arm and the best arm of another person cost within
        this of each other is left out (counted as ambiguous). Wide, because
        in a crossing the other person's pose can put its wrist on the
        sleeve of the arm the hand continues, and then the poses say the
        opposite of the truth as well as they say it (issue 21: her wrist
        on his hand at a cost of 0.06 against his wrist's 0.51, in a still
        where 0.15 was the margin; 0.5 was the margin against a reaching
        arm before, and is now the margin against any other person's arm).
    same_hand_frac : float
        Two detections are one hand when their landmarks lie within this
        fraction of the hand's size of each other (the same hand found in
        two crops).
    max_reach : float
        An arm whose elbow (not its wrist) is in view, or whose wrist fell
        short of a hand ahead of it along the forearm, reaches a hand whose
        wrist lies within this many upper-arm lengths of the elbow: it can
        claim no hand, but it makes a hand it reaches as well as another
        arm does ambiguous (a pose that put its wrist on someone else's
        sleeve is not believed).
    """

    max_wrist_forearms: float = 0.6
    min_alignment: float = -0.2
    other_crop_cost: float = 0.25
    ambiguity_margin: float = 0.5
    same_hand_frac: float = 0.3
    max_reach: float = 2.0


@dataclass(frozen=True)
class HandDetection:
    """A hand found in the crop of ``person`` (an index) around their ``side`` wrist.

    ``points`` are (21, 3) frame-normalised landmarks; ``crops`` every
    (person, side) crop the same hand was found in.
    """

    points: np.ndarray
    crops: frozenset


@dataclass(frozen=True)
class HandAssignment:
    """Which hand went where: ``hands[(person, side)]``, the hands left out, and by whom.

    ``disputed`` holds the people (indices) whose arms competed for a hand
    that was left out because two people's arms claimed it about equally.
    """

    hands: dict
    n_ambiguous: int
    disputed: frozenset = frozenset()


def merge_hands(found: list[tuple[int, str, np.ndarray]], width: int, height: int,
                frac: float) -> list[HandDetection]:  # fmt: skip
    """One detection per physical hand from (person, side, points) found in crops."""
    scale = np.array([width, height], dtype=np.float64)
    merged: list[tuple[np.ndarray, set]] = []
    for person, side, pts in found:
        px = pts[:, :2] * scale
        size = max(float(np.linalg.norm(px[HAND_MIDDLE_MCP] - px[HAND_WRIST])), 1.0)
        for other, crops in merged:
            gap = float(np.linalg.norm(other[:, :2] * scale - px, axis=1).mean())
            if gap <= frac * size:
                crops.add((person, side))
                break
        else:
            merged.append((pts, {(person, side)}))
    return [HandDetection(p, frozenset(c)) for p, c in merged]


def _arm_cost(hand: HandDetection, pose: np.ndarray, person: int, side: str, width: int,
              height: int, thr: float, o: HandOptions) -> float | None:  # fmt: skip
    """How well a hand continues one arm (lower is better), None if it cannot be that arm's."""
    wrist, elbow, _, _ = ARM[side]
    if len(_visible(pose, [wrist], thr)) == 0:
        return None
    scale = np.array([width, height], dtype=np.float64)
    w_px, h_px = pose[wrist, :2] * scale, hand.points[:, :2] * scale
    hand_axis = h_px[HAND_MIDDLE_MCP] - h_px[HAND_WRIST]
    hand_len = max(float(np.linalg.norm(hand_axis)), 1.0)
    forearm = None
    if pose[elbow, 3] >= thr * 0.5:
        forearm = w_px - pose[elbow, :2] * scale
    elif pose[SHOULDER[side], 3] >= thr * 0.5:
        forearm = 0.5 * (w_px - pose[SHOULDER[side], :2] * scale)
    length = float(np.linalg.norm(forearm)) if forearm is not None else 0.0
    length = max(length, 1.4 * hand_len)  # a forearm is about 1.4 palms (wrist to knuckle)
    gap = float(np.linalg.norm(h_px[HAND_WRIST] - w_px)) / length
    if gap > o.max_wrist_forearms:
        return None
    # a forearm shorter than the palm points at the camera (or is wrong): it gives no
    # direction for the hand to continue, so it costs as much as a right-angle bend
    bend = 0.5
    if forearm is not None and np.linalg.norm(forearm) >= hand_len:
        cos = float(forearm @ hand_axis) / (np.linalg.norm(forearm) * hand_len)
        if cos < o.min_alignment:
            return None
        bend = 0.5 * (1.0 - cos)
    crop = 0.0 if _in_own_crop(hand, pose, side, width, height, thr) else o.other_crop_cost
    return gap + bend + crop


def _in_own_crop(hand: HandDetection, pose: np.ndarray, side: str, width: int, height: int,
                 thr: float) -> bool:  # fmt: skip
    """Whether a hand's wrist lies in the square the arm's own hand is looked for in."""
    crop = hand_crop(pose, side, width, height, thr, 1)
    if crop is None:
        return False
    return bool(crop.box(width, height).contains(hand.points[HAND_WRIST : HAND_WRIST + 1]).all())


def _reach_cost(hand: HandDetection, pose: np.ndarray, side: str, width: int, height: int,
                thr: float, o: HandOptions) -> float | None:  # fmt: skip
    """How well an arm could reach a hand from its elbow (shoulder to elbow continued)."""
    _, elbow, _, _ = ARM[side]
    shoulder = SHOULDER[side]
    if pose[shoulder, 3] < thr or pose[elbow, 3] < thr * 0.5:  # an elbow as in _arm_cost
        return None
    scale = np.array([width, height], dtype=np.float64)
    e_px, s_px = pose[elbow, :2] * scale, pose[shoulder, :2] * scale
    upper = max(float(np.linalg.norm(e_px - s_px)), 1.0)
    reach = float(np.linalg.norm(hand.points[HAND_WRIST, :2] * scale - e_px)) / upper
    if reach > o.max_reach:
        return None
    return o.other_crop_cost + 0.5 * abs(reach - 1.0)


def _falls_short(hand: HandDetection, pose: np.ndarray, side: str, width: int, height: int,
                 thr: float) -> bool:  # fmt: skip
    """Whether a hand lies ahead of an arm's wrist, along its forearm: the pose's wrist fell short.

    Ahead: within 2 forearm lengths of the wrist (a forearm at least 1.4
    palms), in the forearm's direction (cosine at least 0.8). A pose that
    loses an outstretched arm over another person puts the wrist short of
    the hand (issue 21: Messi's, 29 px short, 1.3 of his foreshortened
    forearm, while her pose put its wrist on his hand).
    """
    wrist, elbow, _, _ = ARM[side]
    if pose[elbow, 3] < thr * 0.5:
        return False
    scale = np.array([width, height], dtype=np.float64)
    w_px, e_px = pose[wrist, :2] * scale, pose[elbow, :2] * scale
    h_px = hand.points[:, :2] * scale
    palm = float(np.linalg.norm(h_px[HAND_MIDDLE_MCP] - h_px[HAND_WRIST]))
    forearm, ahead = w_px - e_px, h_px[HAND_WRIST] - w_px
    norm, gap = float(np.linalg.norm(forearm)), float(np.linalg.norm(ahead))
    if norm == 0.0 or gap == 0.0 or gap > 2.0 * max(norm, 1.4 * palm, 1.0):
        return False
    return float(forearm @ ahead) / (norm * gap) >= 0.8


def _arms_for(hand: HandDetection, poses: list, width: int, height: int, thr: float,
              o: HandOptions, holding: set,
              previous: list) -> list[tuple[float, bool | None, int, str]]:  # fmt: skip
    """Every arm that could be a hand's: (cost, can receive it, person, side), cheapest first.

    Can receive: True (its wrist continues the hand), False (it reaches the
    hand from its elbow) or None: it can only make another person's claim
    ambiguous. None is an arm that reaches while its wrist is in view
    elsewhere with no hand found there (``holding`` names the arms whose
    wrist continues some hand of the frame), and an arm of the person's pose
    in the last frame (``previous``, by person) whose wrist continued the
    hand. An arm whose wrist is in view elsewhere and holds a hand there
    does not reach.
    """
    arms = []
    for person, pose in enumerate(poses):
        if pose is None:
            continue
        last = previous[person] if person < len(previous) else None
        for side in ("left", "right") if last is not None else ():
            cost = _arm_cost(hand, last, person, side, width, height, thr, o)
            if cost is not None:
                arms.append((cost, None, person, side))
        for side in ("left", "right"):
            cost = _arm_cost(hand, pose, person, side, width, height, thr, o)
            if cost is not None:
                arms.append((cost, True, person, side))
                continue
            elsewhere = bool(len(_visible(pose, [ARM[side][0]], thr))) and not _falls_short(
                hand, pose, side, width, height, thr
            )
            if elsewhere and (person, side) in holding:
                continue  # its wrist is in view elsewhere: its hand is there
            reach = _reach_cost(hand, pose, side, width, height, thr, o)
            if reach is not None:
                arms.append((reach, None if elsewhere else False, person, side))
    return sorted(arms, key=lambda a: a[0])


def _holding(hands: list[HandDetection], poses: list, width: int, height: int, thr: float,
             o: HandOptions) -> set[tuple[int, str]]:  # fmt: skip
    """The arms (person, side) whose wrist continues at least one of the hands."""
    return {(person, side) for hand in hands for person, pose in enumerate(poses)
            if pose is not None for side in ("left", "right")
            if _arm_cost(hand, pose, person, side, width, height, thr, o) is not None}  # fmt: skip


def assign_hands(
    hands: list[HandDetection],
    poses: list[np.ndarray | None],
    width: int,
    height: int,
    thr: float,
    options: HandOptions = HandOptions(),
    previous: list | None = None,
) -> HandAssignment:
    """Give each hand to the arm it continues; at most one arm a hand, one hand an arm.

    Every visible wrist of every person competes for every hand: its cost is
    the wrist gap in forearm lengths, the bend from the forearm's direction
    to the hand's and whether it lies in the arm's own hand crop; an arm
    whose wrist is not in view, or whose wrist fell short of the hand along
    its forearm, competes by its reach from the elbow, and can only make a
    hand ambiguous; so, against another person's claim only, do an arm
    whose wrist is in view where no hand was found and the arms of each
    person's last pose (``previous``). A hand that two people's arms claim about equally
    (within ``ambiguity_margin``), or that an arm without a wrist in view
    claims best, goes to nobody; the rest are matched greedily, cheapest first, one
    hand an arm. Every hand found and given to nobody (ambiguous, no arm
    continues it, or its arms all had a hand) is counted in
    ``n_ambiguous``; the people whose arms disputed a hand are in
    ``disputed`` (the extractor looks at them again, each alone in its crop,
    and gives the hands once more).

    Parameters
    ----------
    hands : list of HandDetection
        From :func:`merge_hands` (one per physical hand).
    poses : list of ndarray (33, 4) or None
        Each person's pose (index = the person of ``HandDetection.crops``).
    width, height : int
        Frame size in pixels (distances are measured in pixels).
    thr : float
        Visibility threshold of a wrist in view.
    options : HandOptions
    previous : list of ndarray or None, optional
        Each person's pose in the last frame (VIDEO mode): an arm of it that
        continues a hand makes another person's claim on it ambiguous (a
        pose that lost the arm this frame still reaches across the others;
        issue 21: Messi's elbow fell onto his shoulder, and her lone claim
        took his hand).

    Returns
    -------
    HandAssignment
        ``hands[(person, side)]`` is an (21, 3) array.
    """
    costs = []  # (cost, hand, person, side)
    n_ambiguous, disputed = 0, set()
    holding = _holding(hands, poses, width, height, thr, options)
    for k, hand in enumerate(hands):
        arms = _arms_for(hand, poses, width, height, thr, options, holding, previous or [])
        mine = next((a[2] for a in arms if a[1]), None)  # a wrist seen elsewhere only rivals
        arms = [a for a in arms if a[1] is not None or a[2] != mine]
        if not arms:  # nobody's arm continues it (a pose that lost its wrist): left out
            n_ambiguous += 1
            continue
        best = arms[0]
        rival = next((a for a in arms if a[2] != best[2]), None)
        if not best[1] or (rival is not None and rival[0] - best[0] < options.ambiguity_margin):
            n_ambiguous += 1
            if rival is not None:  # two people's arms: a better look at them may settle it
                disputed.update((best[2], rival[2]))
            continue
        costs.extend((c, k, person, side) for c, ok, person, side in arms
                     if ok and person == best[2])  # fmt: skip
    out: dict = {}
    taken: set[int] = set()
    for _, k, person, side in sorted(costs, key=lambda a: a[0]):
        if k in taken or (person, side) in out:
            continue
        taken.add(k)
        out[(person, side)] = hands[k].points
    n_ambiguous += len({k for _, k, _, _ in costs} - taken)  # its arms all had a hand
    return HandAssignment(out, n_ambiguous, frozenset(disputed))


def non_max_suppression(boxes: list[tuple[Box, float]], iou: float) -> list[tuple[Box, float]]:
    """One (box, score) per object: the best-scoring box of each group overlapping above ``iou``."""
    kept: list[tuple[Box, float]] = []
    for box, score in sorted(boxes, key=lambda b: -b[1]):
        if all(box.iou(k) < iou for k, _ in kept):
            kept.append((box, score))
    return kept


# tracking ------------------------------------------------------------------------------


def appearance(rgb: np.ndarray, box: Box) -> np.ndarray:
    """A cheap appearance signature of a person's box: colour and brightness histograms.

    Chromaticity (r, g of r+g+b) in 6x6 bins and brightness in 4, each
    summing to 0.5, from at most about 2,000 pixels of the middle of the box
    (the middle half across, 15-65 % down: mostly the torso, while the whole
    box is mostly background, alike for everyone in front of one wall): the same
    clothes under a little more or less light give about the same
    signature. Compare two with :func:`similarity`.
    """
    h, w = rgb.shape[:2]
    bw, bh = box.width, box.height  # the torso: the middle half across, 15-65 % down
    inner = Box(box.x0 + 0.25 * bw, box.y0 + 0.15 * bh, box.x1 - 0.25 * bw, box.y0 + 0.65 * bh)
    x0, x1 = int(max(0, inner.x0) * w), int(min(1, inner.x1) * w)
    y0, y1 = int(max(0, inner.y0) * h), int(min(1, inner.y1) * h)
    patch = rgb[y0:y1, x0:x1]
    if patch.size == 0:
        return np.zeros(40, dtype=np.float32)
    step = max(1, int(np.sqrt(patch.shape[0] * patch.shape[1] / 2000)))
    px = patch[::step, ::step].reshape(-1, 3).astype(np.float32)
    total = px.sum(axis=1) + 1e-6
    # bin indices directly (np.histogram2d's edge search costs about 1 ms a box)
    r, g = (np.minimum(px[:, c] / total * 6, 5).astype(np.intp) for c in (0, 1))
    chroma = np.bincount(6 * r + g, minlength=36).astype(np.float64)
    bright = np.bincount(np.minimum(total / 192, 3).astype(np.intp), minlength=4)
    sig = np.r_[chroma / max(chroma.sum(), 1), bright / max(bright.sum(), 1)] / 2
    return sig.astype(np.float32)


def similarity(a: np.ndarray, b: np.ndarray) -> float:
    """Histogram intersection of two :func:`appearance` signatures, in [0, 1]."""
    return float(np.minimum(a, b).sum())


@dataclass
class _Track:
    id: int
    box: Box
    missed: int = 0
    signature: np.ndarray | None = None
    velocity: tuple[float, float] = (0.0, 0.0)  # centre motion per frame (normalised)
    head: Box | None = None

    def follow(self, box: Box, signature: np.ndarray | None, head: Box | None = None) -> None:
        """The track continues with ``box`` (after ``missed`` frames unseen)."""
        self.head = head if head is not None else self.head
        (tx, ty), (bx, by) = self.box.center, box.center
        steps = self.missed + 1
        vx, vy = (bx - tx) / steps, (by - ty) / steps
        self.velocity = (0.5 * self.velocity[0] + 0.5 * vx, 0.5 * self.velocity[1] + 0.5 * vy)
        if signature is not None:
            old = self.signature
            self.signature = signature if old is None else 0.8 * old + 0.2 * signature
        self.box, self.missed = box, 0

    def predicted(self) -> tuple[float, float]:
        """Where the track's centre should be now, its motion carried on (at most 0.3 away)."""
        (x, y), (vx, vy) = self.box.center, self.velocity
        dx, dy = np.clip(np.array([vx, vy]) * self.missed, -0.3, 0.3)
        return float(x + dx), float(y + dy)


def _within(a: Box, b: Box) -> float:
    """The share of the smaller box inside the other (1: one holds the other)."""
    return a.intersection(b) / max(min(a.area, b.area), 1e-12)


class PersonTracker:
    """Stable ids for people from frame to frame, by box overlap, then appearance.

    Parameters
    ----------
    max_missed : int
        Frames a person may go unseen and keep the id by position (with
        signatures and ``max_hidden``, only if they also look alike: someone
        else standing where a person was seen last is not them).
    min_iou : float
        Least overlap for a box to continue a track; below it, a box whose
        centre is within half the track's box size of the track's centre,
        or that holds the track's box or lies in it (a body seen whole after
        only its head, or the other way round), still continues it.
    max_hidden : int
        Frames a person may be hidden (behind someone, out of view) and be
        found again by appearance: a box that continues no track takes the
        id of a hidden track whose :func:`appearance` signature is at least
        ``min_similarity`` alike and whose motion, carried on, ends near
        it, or who was last seen near it. 0: no re-identification.
    min_similarity : float
        Least :func:`similarity` of signatures for a re-identification.
    """

    def __init__(
        self,
        max_missed: int = 10,
        min_iou: float = 0.2,
        max_hidden: int = 0,
        min_similarity: float = 0.7,
    ):
        self.max_missed = max_missed
        self.min_iou = min_iou
        self.max_hidden = max_hidden
        self.min_similarity = min_similarity
        self._tracks: list[_Track] = []
        self._heads: list[Box | None] = []  # this frame's, while update runs
        self._next = 1

    def update(self, boxes: list[Box], signatures: list[np.ndarray] | None = None,
               heads: list[Box | None] | None = None) -> list[int]:  # fmt: skip
        """The id of each box of this frame (new people get new ids).

        ``signatures`` (one :func:`appearance` per box) let hidden people be
        found again; without them only position counts. ``heads`` (a box a
        person, None where no head is known) add the overlap of the heads to
        that of the boxes: when two people cross, an arm across the other
        makes the boxes overlap every way, their heads do not.
        """
        sigs = list(signatures) if signatures is not None else [None] * len(boxes)
        self._heads = list(heads) if heads is not None else [None] * len(boxes)
        ids: list[int | None] = [None] * len(boxes)
        used: set[int] = set()
        for stage in (self._by_position, self._by_appearance):
            for _, t_i, b_i in sorted(stage(boxes, sigs), reverse=True):
                if t_i in used or ids[b_i] is not None:
                    continue
                used.add(t_i)
                ids[b_i] = self._tracks[t_i].id
                self._tracks[t_i].follow(boxes[b_i], sigs[b_i], self._heads[b_i])
        for t_i, track in enumerate(self._tracks):
            if t_i not in used:
                track.missed += 1
        keep = max(self.max_missed, self.max_hidden)
        self._tracks = [t for t in self._tracks if t.missed <= keep]
        for b_i, box in enumerate(boxes):
            if ids[b_i] is None:
                ids[b_i] = self._next
                self._tracks.append(_Track(self._next, box, signature=sigs[b_i],
                                           head=self._heads[b_i]))  # fmt: skip
                self._next += 1
        return [int(i) for i in ids]

    def _by_position(self, boxes: list[Box], sigs: list) -> list[tuple[float, int, int]]:
        """(score, track, box) pairs by overlap, or centre distance for fast movers."""
        pairs = []
        for t_i, track in enumerate(self._tracks):
            if track.missed > self.max_missed:
                continue
            for b_i, box in enumerate(boxes):
                if track.missed and not self._looks_alike(track, sigs[b_i]):
                    continue  # unseen since: someone else where they were
                score = track.box.iou(box)
                head = self._heads[b_i]
                if head is not None and track.head is not None:
                    score += track.head.iou(head)
                if score < self.min_iou:
                    (tx, ty), (bx, by) = track.box.center, box.center
                    reach = 0.5 * max(track.box.width, track.box.height, 1e-6)
                    if np.hypot(tx - bx, ty - by) > reach and _within(track.box, box) < 0.7:
                        continue
                    score = 1e-3  # a weak match, after every real overlap
                pairs.append((score, t_i, b_i))
        return pairs

    def _looks_alike(self, track: _Track, sig: np.ndarray | None) -> bool:
        """Whether a box may continue a track by appearance (True without signatures)."""
        if sig is None or track.signature is None or not self.max_hidden:
            return True
        return similarity(track.signature, sig) >= self.min_similarity

    def _by_appearance(self, boxes: list[Box], sigs: list) -> list[tuple[float, int, int]]:
        """(similarity, track, box) pairs of unseen tracks and boxes that look alike."""
        pairs = []
        for t_i, track in enumerate(self._tracks):
            if track.missed == 0 or track.signature is None or not self.max_hidden:
                continue
            places = (track.predicted(), track.box.center)
            reach = 0.5 * max(track.box.width, track.box.height) + 0.01 * track.missed
            for b_i, (box, sig) in enumerate(zip(boxes, sigs, strict=True)):
                bx, by = box.center
                if sig is None or min(np.hypot(bx - x, by - y) for x, y in places) > reach:
                    continue
                score = similarity(track.signature, sig)
                if score >= self.min_similarity:
                    pairs.append((score, t_i, b_i))
        return pairs


# which person ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PeopleOptions:
    """How the person of an interaction is chosen.

    Parameters
    ----------
    interaction_area_m : float
        The interaction area: distance proxy (``sayhi.schema.distance_m``) at
        most this far from the camera (the robot).
    min_frames : int
        Tracks seen in fewer frames are not people of their own (flicker);
        with ``--people all`` they are not written.
    """

    interaction_area_m: float = option(
        1.5, "Metres (distance proxy) within which a person is in the interaction area "
        "(PeopleOptions).", flag="--interaction-area")  # fmt: skip
    min_frames: int = 10

    def __post_init__(self):
        if not self.interaction_area_m > 0:
            raise ConfigError(f"interaction_area_m must be positive, got {self.interaction_area_m}")
        if not (isinstance(self.min_frames, int) and self.min_frames >= 1):
            raise ConfigError(f"min_frames must be a positive integer, got {self.min_frames!r}")


@dataclass(frozen=True)
class TrackSummary:
    """One tracked person over a video."""

    person_id: int
    n_frames: int
    frames_in_area: int
    closest_m: float
    first_frame: int
    last_frame: int


def summarise_tracks(
    frame_idx: np.ndarray,
    ids: np.ndarray,
    distances_m: np.ndarray,
    options: PeopleOptions = PeopleOptions(),
) -> list[TrackSummary]:
    """Per person id: frames seen, frames in the interaction area, how close it came.

    Parameters
    ----------
    frame_idx, ids, distances_m : ndarray (M,)
        One entry per (frame, person) observation: the frame, the person's
        id, its distance proxy in metres.
    options : PeopleOptions

    Returns
    -------
    list of TrackSummary, by id
    """
    frame_idx, ids, dist = map(np.asarray, (frame_idx, ids, distances_m))
    out = []
    for pid in np.unique(ids):
        sel = ids == pid
        d = dist[sel]
        out.append(
            TrackSummary(
                person_id=int(pid),
                n_frames=int(sel.sum()),
                frames_in_area=int((d <= options.interaction_area_m).sum()),
                closest_m=float(np.percentile(d, 10)),
                first_frame=int(frame_idx[sel].min()),
                last_frame=int(frame_idx[sel].max()),
            )
        )
    return out


def choose_person(tracks: list[TrackSummary]) -> int | None:
    """The id of the person the paper's interaction is about (see the module's rule)."""
    if not tracks:
        return None
    best = max(tracks, key=lambda t: (t.frames_in_area, -t.closest_m, t.n_frames, -t.person_id))
    return best.person_id
