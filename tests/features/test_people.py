"""People geometry, tracking and the choice of person: pure, no model."""

import numpy as np
import pytest

from sayhi.errors import ConfigError
from sayhi.features import Box, PeopleOptions, PersonTracker, choose_person, summarise_tracks
from sayhi.features._people import (
    Crop,
    assign_hands,
    face_crop,
    hand_crop,
    merge_hands,
    pose_box,
)


def _body(cx, scale=0.3, vis=0.9):
    """A schematic standing body centred at x=cx (33 BlazePose points)."""
    p = np.zeros((33, 4), np.float32)
    p[:, 3] = vis
    p[:, 0], p[:, 1] = cx, 0.5
    p[0, :2] = (cx, 0.2)  # nose
    for i in range(1, 11):
        p[i, :2] = (cx + (0.02 if i in (1, 2, 3, 7, 9) else -0.02) * scale / 0.3, 0.19)
    p[11, :2], p[12, :2] = (cx + 0.08, 0.32), (cx - 0.08, 0.32)  # shoulders: left is image right
    p[13, :2], p[14, :2] = (cx + 0.12, 0.45), (cx - 0.12, 0.45)  # elbows
    p[15, :2], p[16, :2] = (cx + 0.14, 0.58), (cx - 0.14, 0.58)  # wrists
    for i, side in ((17, 1), (19, 1), (21, 1), (18, -1), (20, -1), (22, -1)):
        p[i, :2] = (cx + side * 0.15, 0.62)
    p[23, :2], p[24, :2] = (cx + 0.05, 0.6), (cx - 0.05, 0.6)
    return p


def test_crops_map_back_to_the_frame():
    crop = Crop(cx=100.0, cy=50.0, side=40.0, size=256)
    pts = np.array([[0.0, 0.0, 0.1], [1.0, 1.0, 0.0], [0.5, 0.5, 0.0]])
    back = crop.to_frame(pts, 200, 100)
    np.testing.assert_allclose(back[:, :2], [[0.4, 0.3], [0.6, 0.7], [0.5, 0.5]], atol=1e-6)
    assert back[0, 2] == pytest.approx(0.1 * 40 / 200)
    m = crop.affine()
    np.testing.assert_allclose(m @ [80, 30, 1], [0, 0])  # the crop's corner
    np.testing.assert_allclose(m @ [120, 70, 1], [256, 256])


def test_face_and_hand_crops_sit_on_the_body_and_need_a_visible_wrist():
    body = _body(0.3)
    w, h = 640, 480
    face = face_crop(body, w, h, 0.5, 256)
    assert face.cx / w == pytest.approx(0.3, abs=0.02) and face.cy / h == pytest.approx(
        0.19, abs=0.02
    )
    left = hand_crop(body, "left", w, h, 0.5, 224)
    assert left.cx / w > 0.42  # the body's left wrist is on the image's right
    body[15, 3] = 0.2  # left wrist out of view: no hand is looked for there
    assert hand_crop(body, "left", w, h, 0.5, 224) is None
    assert hand_crop(body, "right", w, h, 0.5, 224) is not None
    off = _body(0.3)
    off[15, 0] = 1.3  # a wrist outside the frame is not in view either
    assert hand_crop(off, "left", w, h, 0.5, 224) is None


def _hand_at(x: float, y: float, dy: float = 0.05) -> np.ndarray:
    """A hand whose wrist is at (x, y), pointing down (along the forearm) by ``dy``."""
    t = np.linspace(0, 1, 21)[:, None]
    return np.hstack([np.full((21, 1), x), y + dy * t, np.zeros((21, 1))]).astype(np.float32)


def test_a_hand_belongs_to_the_wrist_it_is_at_not_to_its_label():
    body = _body(0.5)
    w, h = 640, 480
    at_left = _hand_at(body[15, 0], body[15, 1] + 0.01)
    at_right = _hand_at(body[16, 0], body[16, 1])
    hands = merge_hands([(0, "left", at_right), (0, "left", at_left)], w, h, 0.3)
    given = assign_hands(hands, [body], w, h, 0.5)
    assert given.hands[(0, "left")] is at_left and given.hands[(0, "right")] is at_right


def test_one_hand_found_in_both_wrists_crops_is_stored_once():
    body = _body(0.5)
    w, h = 640, 480
    hand = _hand_at(body[15, 0], body[15, 1])
    same = hand + np.float32(0.002)  # the same hand, found again in the right wrist's crop
    hands = merge_hands([(0, "left", hand), (0, "right", same)], w, h, 0.3)
    assert len(hands) == 1
    given = assign_hands(hands, [body], w, h, 0.5)
    assert list(given.hands) == [(0, "left")]


def test_a_hand_two_peoples_wrists_claim_equally_goes_to_nobody():
    w, h = 640, 480
    a, b = _body(0.4), _body(0.6)
    b[16, :2] = a[15, :2]  # b's right wrist drawn onto a's left wrist
    b[14, :2] = a[13, :2]
    hand = _hand_at(*a[15, :2])
    both = merge_hands([(0, "left", hand), (1, "right", hand.copy())], w, h, 0.3)
    given = assign_hands(both, [a, b], w, h, 0.5)
    assert given.hands == {} and given.n_ambiguous == 1
    b[16, 3] = b[14, 3] = 0.1  # b's arm not in view: a's again
    given = assign_hands(both, [a, b], w, h, 0.5)
    assert list(given.hands) == [(0, "left")] and given.n_ambiguous == 0


def test_an_arm_with_no_hand_at_its_wrist_or_its_last_pose_disputes_another_persons_claim():
    """Issue 21: Messi's pose put his wrist on his knee, or lost his arm, and her lone claim won."""
    w, h = 640, 480
    a, b = _body(0.27), _body(0.6)
    hand = _hand_at(*b[16, :2])  # b's own right hand, at b's wrist
    a[15, :2] = (0.36, 0.75)  # a's left wrist seen far below, a's elbow near b's hand
    found = merge_hands([(1, "right", hand)], w, h, 0.3)
    given = assign_hands(found, [a, b], w, h, 0.5)
    assert given.hands == {} and given.n_ambiguous == 1 and given.disputed == {0, 1}
    at_a = _hand_at(*a[15, :2])  # a hand found at a's wrist: a's arm holds it
    both = merge_hands([(1, "right", hand), (0, "left", at_a)], w, h, 0.3)
    given = assign_hands(both, [a, b], w, h, 0.5)
    assert given.hands[(1, "right")] is hand and given.hands[(0, "left")] is at_a
    lost, last = a.copy(), a.copy()  # a's arm lost this frame; in the last, a's wrist was there
    lost[13, 3] = lost[15, 3] = 0.1
    last[15, :2] = b[16, :2]
    given = assign_hands(found, [lost, b], w, h, 0.5, previous=[last, b])
    assert given.hands == {} and given.n_ambiguous == 1
    given = assign_hands(found, [lost, b], w, h, 0.5, previous=[None, b])  # b's own last pose
    assert given.hands[(1, "right")] is hand


def test_tracker_keeps_ids_while_people_move_and_cross_and_gives_newcomers_new_ids():
    tracker = PersonTracker(max_missed=2)
    a, b = Box(0.1, 0.2, 0.3, 0.9), Box(0.6, 0.2, 0.8, 0.9)
    assert tracker.update([a, b]) == [1, 2]
    ids = []
    for k in range(1, 8):  # both walk 2 % of the frame a step, in opposite directions
        d = 0.02 * k
        boxes = [Box(0.6 - d, 0.2, 0.8 - d, 0.9), Box(0.1 + d, 0.2, 0.3 + d, 0.9)]
        ids.append(tracker.update(boxes))
    assert all(i == [2, 1] for i in ids)  # order in the frame does not matter
    assert tracker.update([]) == [] and tracker.update([]) == [] and tracker.update([]) == []
    assert tracker.update([a]) == [3]  # gone for longer than max_missed: a new person


def test_choice_prefers_time_in_the_interaction_area_then_closeness():
    # person 1 walks past at 3 m for 60 frames; person 2 comes to 1 m for 20 frames
    idx = np.r_[np.arange(60), np.arange(30, 50)]
    ids = np.r_[np.ones(60, int), np.full(20, 2)]
    dist = np.r_[np.full(60, 3.0), np.full(20, 1.0)]
    tracks = summarise_tracks(idx, ids, dist)
    assert [(t.person_id, t.n_frames, t.frames_in_area) for t in tracks] == [
        (1, 60, 0),
        (2, 20, 20),
    ]
    assert choose_person(tracks) == 2
    # nobody in the area: the one who came closest
    far = summarise_tracks(idx, ids, np.r_[np.full(60, 3.0), np.full(20, 2.0)])
    assert choose_person(far) == 2
    # equally close: the one seen longer
    same = summarise_tracks(idx, ids, np.full(80, 3.0))
    assert choose_person(same) == 1
    assert choose_person([]) is None
    with pytest.raises(ConfigError, match="interaction_area_m"):
        PeopleOptions(interaction_area_m=0)


def test_pose_box_uses_visible_in_frame_points_only():
    body = _body(0.5)
    body[25:, 3] = 0.1  # legs not visible
    box = pose_box(body, 0.5)
    assert box.y1 <= 0.62 + 1e-6 and box.x0 == pytest.approx(0.5 - 0.15)
    body[:, 3] = 0.1
    assert pose_box(body, 0.5) is None


def test_a_hidden_person_is_found_again_by_appearance_a_stranger_is_not():
    red, blue = np.zeros(40, np.float32), np.zeros(40, np.float32)
    red[[5, 36]], blue[[30, 38]] = 0.5, 0.5
    tracker = PersonTracker(max_missed=2, max_hidden=25)
    a = Box(0.1, 0.2, 0.3, 0.9)
    for k in range(5):  # walking right 1 % a frame
        moved = Box(0.1 + 0.01 * k, 0.2, 0.3 + 0.01 * k, 0.9)
        assert tracker.update([moved], [red]) == [1]
    for _ in range(20):  # hidden for 2 s
        assert tracker.update([], []) == []
    back = Box(0.34, 0.2, 0.54, 0.9)  # where walking on would have taken her
    assert tracker.update([back], [blue]) == [2]  # someone else, looking different
    assert tracker.update([back, Box(0.6, 0.2, 0.8, 0.9)], [blue, red]) == [2, 1]
    assert PersonTracker(max_missed=2).update([a], [red]) == [1]  # max_hidden 0: position only


def test_a_hidden_person_is_found_where_last_seen_when_their_motion_led_elsewhere():
    """The last frames before someone leaves can move their box (a shrinking pose on the
    background): the motion carried on for 2 s ends far away, where they are not."""
    red = np.zeros(40, np.float32)
    red[[5, 36]] = 0.5
    tracker = PersonTracker(max_missed=2, max_hidden=25)
    still = Box(0.1, 0.4, 0.4, 0.9)
    for _ in range(5):
        assert tracker.update([still], [red]) == [1]
    assert tracker.update([Box(0.2, 0.6, 0.35, 0.95)], [red]) == [1]  # a jump down
    for _ in range(17):
        assert tracker.update([], []) == []
    assert tracker.update([still], [red]) == [1]  # back where last seen standing


def test_heads_keep_ids_when_an_arm_makes_the_boxes_overlap_the_wrong_way():
    """His arm across her: his box grows over hers, and hers (her pose on his arm) over his."""
    tracker = PersonTracker()
    him, her = Box(0.15, 0.3, 0.45, 0.9), Box(0.5, 0.25, 0.7, 0.8)
    his_head, her_head = Box(0.26, 0.3, 0.34, 0.42), Box(0.56, 0.25, 0.64, 0.37)
    assert tracker.update([him, her], heads=[his_head, her_head]) == [1, 2]
    # her box now spans his arm (most of his old box), his is narrowed to his torso
    her_wide, him_narrow = Box(0.15, 0.25, 0.7, 0.9), Box(0.3, 0.3, 0.4, 0.9)
    assert tracker.update([her_wide, him_narrow], heads=[her_head, his_head]) == [2, 1]
    boxes_only = PersonTracker()
    boxes_only.update([him, her])
    assert boxes_only.update([her_wide, him_narrow]) == [1, 2]  # by the boxes: swapped


def test_someone_else_where_a_person_was_a_frame_ago_is_not_them():
    """Unseen for a frame, a track is continued by position only by a box that looks alike.

    (A composited clip, issue 21: the astronaut came back from behind Messi where
    he had last been seen, and took his id.)
    """
    red, blue = np.zeros(40, np.float32), np.zeros(40, np.float32)
    red[[5, 36]], blue[[30, 38]] = 0.5, 0.5
    box = Box(0.1, 0.2, 0.3, 0.9)
    tracker = PersonTracker(max_missed=10, max_hidden=30)
    assert tracker.update([box], [red]) == [1]
    assert tracker.update([], []) == []
    assert tracker.update([box], [blue]) == [2]
    same = PersonTracker(max_missed=10, max_hidden=30)
    assert same.update([box], [red]) == [1] and same.update([], []) == []
    assert same.update([box], [red]) == [1]
    blind = PersonTracker(max_missed=10)  # no re-identification: position alone, as before
    assert blind.update([box], [red]) == [1] and blind.update([], []) == []
    assert blind.update([box], [blue]) == [1]


def test_appearance_is_the_colour_and_brightness_histograms_of_the_box():
    """The signature counts bins directly; it must equal NumPy's histograms of the
    same pixels (bin edges aside: a value on an edge may fall on either side): those
    of the box's middle (half its width, 15-65 % of its height down)."""
    from sayhi.features._people import appearance

    rng = np.random.default_rng(0)
    box = Box(0.1, 0.2, 0.9, 0.95)
    for k in range(30):
        rgb = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
        if k % 3 == 0:
            rgb[40:] = rng.integers(0, 256, 3)  # large flat areas: values near bin edges
        # the box spans x 16-144, y 24-114 of 160x120; its middle x 48-112, y 37-82
        patch = rgb[37:82, 48:112].reshape(-1, 3).astype(np.float32)
        total = patch.sum(axis=1) + 1e-6
        chroma, _, _ = np.histogram2d(patch[:, 0] / total, patch[:, 1] / total, bins=6,
                                      range=[[0, 1], [0, 1]])  # fmt: skip
        bright, _ = np.histogram(total / 3, bins=4, range=(0, 256))
        expected = np.r_[chroma.ravel() / chroma.sum(), bright / bright.sum()] / 2
        np.testing.assert_allclose(appearance(rgb, box), expected, atol=2e-3)
