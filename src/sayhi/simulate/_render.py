"""From world state to MediaPipe-like features: pose, face, hands, blendshapes.

A pinhole camera at the robot projects the 3-D body into normalised image
coordinates as MediaPipe reports them (x right, y down, both 0..1 inside the
image; z relative depth in x units: pose relative to the hip midpoint, face
to the head centre, hands to the wrist; smaller is nearer). Then what makes
real MediaPipe output hard: jitter that grows with distance, tracking
glitches, visibilities that fall for landmarks out of frame or turned away,
a face that is only found when it is large enough and turned to the camera,
hands that are often missed, blendshapes that are noisy on small faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi.schema import (
    BLENDSHAPE_SLICE,
    BLENDSHAPES,
    FACE_SLICE,
    LEFT_HAND_SLICE,
    N_FEATURES,
    POSE_SLICE,
    RIGHT_HAND_SLICE,
    apply_visibility_rule,
    detection_flags,
    focal_lengths,
    schema_id,
)
from sayhi.simulate._body import (
    HEAD_CENTER_Y,
    HEAD_POINTS,
    LEFT_ARM,
    LEFT_LEG,
    REF_HEIGHT,
    RIGHT_ARM,
    RIGHT_LEG,
    face_templates,
    hand_template,
    pose_template,
)
from sayhi.simulate._scenario import Scenario

#: The feature parts the simulator renders (no audio: that part is absent).
RENDERED_PARTS = ("pose", "face", "left_hand", "right_hand", "blendshapes")
#: The schema id of simulated datasets.
SIMULATED_SCHEMA_ID = schema_id(RENDERED_PARTS)

__all__ = ["Camera", "RENDERED_PARTS", "SIMULATED_SCHEMA_ID", "render"]

_B = {name: i for i, name in enumerate(BLENDSHAPES)}


@dataclass(frozen=True)
class Camera:
    """The robot's front camera."""

    hfov_deg: float = 70.0
    aspect: float = 4.0 / 3.0
    height_m: float = 1.45
    width_px: int = 640

    @property
    def fx(self) -> float:
        return focal_lengths(self.hfov_deg, self.aspect)[0]

    @property
    def fy(self) -> float:
        return focal_lengths(self.hfov_deg, self.aspect)[1]


def _rot_y(a: np.ndarray) -> np.ndarray:
    """Rotations about the vertical axis, shape (N, 3, 3); a > 0 turns left."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)  # fmt: skip


def _rot_x(a: np.ndarray) -> np.ndarray:
    """Rotations about the body's left axis (pitch/swing), shape (N, 3, 3)."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)  # fmt: skip


def _rot_z(a: np.ndarray) -> np.ndarray:
    """Rotations in the body's frontal plane (raising an arm sideways)."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)  # fmt: skip


def _about(points: np.ndarray, pivot: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Rotate (N, K, 3) points about per-frame pivots (N, 3) by rot (N, 3, 3)."""
    return np.einsum("nij,nkj->nki", rot, points - pivot[:, None]) + pivot[:, None]


def _to_world(body: np.ndarray, sc: Scenario) -> np.ndarray:
    """Body frame (N, K, 3) -> world (N, K, 3): x lateral, y up, z depth."""
    yaw = sc.body_yaw
    left = np.stack([np.cos(yaw), np.zeros_like(yaw), np.sin(yaw)], -1)  # -> (N, 3)
    front = np.stack([np.sin(yaw), np.zeros_like(yaw), -np.cos(yaw)], -1)
    up = np.array([0.0, 1.0, 0.0])
    pos = np.stack([sc.x, np.zeros_like(sc.x), sc.z], -1)
    return (pos[:, None] + body[..., :1] * left[:, None] + body[..., 1:2] * up
            + body[..., 2:3] * front[:, None])  # fmt: skip


def _project(world: np.ndarray, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """World (N, K, 3) -> image x, y (N, K) normalised."""
    depth = np.maximum(world[..., 2], 0.2)
    return 0.5 + cam.fx * world[..., 0] / depth, 0.5 - cam.fy * (
        world[..., 1] - cam.height_m
    ) / depth


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-np.clip(x, -60, 60)))


def _ar1(rng, shape, sd: float, a: float) -> np.ndarray:
    """AR(1) noise along axis 0, stationary sd."""
    e = rng.normal(0.0, sd * np.sqrt(1 - a * a), shape)
    out = np.empty(shape)
    out[0] = rng.normal(0.0, sd, shape[1:])
    for i in range(1, shape[0]):
        out[i] = a * out[i - 1] + e[i]
    return out


def _tracked(rng, p: np.ndarray, sd: float = 0.15) -> np.ndarray:
    """Detection with tracking: a noisy, time-correlated score above 0.5."""
    return (p + _ar1(rng, p.shape, sd, 0.7)) > 0.5


def render(rng: np.random.Generator, sc: Scenario, cam: Camera = Camera()):
    """Render a scenario into feature rows.

    Returns
    -------
    features : ndarray (N, N_FEATURES), float32 (the audio part absent: 0.0)
    detected : ndarray (N, len(PARTS)), bool (pose, face, left hand, right hand; audio False)
    """
    v = sc.visitor
    n = len(sc.x)
    s = v.height / REF_HEIGHT
    out = np.zeros((n, N_FEATURES), dtype=np.float64)

    body, head_c, head_rot = _skeleton(sc)
    pivot = np.broadcast_to(head_c, (n, 3))
    meshes, real_bs = face_templates()
    face = _face_mesh(sc, meshes, s, head_c, pivot, head_rot)
    hands = _hands(sc, body, s)

    world_pose = _to_world(body, sc)
    world_face = _to_world(face, sc)
    world_hands = [_to_world(h, sc) for h in hands]
    head_world = _to_world(np.broadcast_to(head_c, (n, 1, 3)).copy(), sc)[:, 0]
    depth = head_world[:, 2]

    pose_ok = _render_pose(rng, out, world_pose, sc, cam, depth)
    face_ok = _render_face(rng, out, world_face, sc, cam, depth, s)
    _render_blendshapes(rng, out, sc, depth, real_bs)
    hand_ok = _render_hands(rng, out, world_hands, sc, cam, s)

    detected = detection_flags(n, pose=pose_ok, face=face_ok, left_hand=hand_ok[0],
                               right_hand=hand_ok[1])  # the audio flag False: not rendered
    out[~detected[:, 0], POSE_SLICE] = 0.0
    out[~detected[:, 1], FACE_SLICE] = 0.0
    out[~detected[:, 1], BLENDSHAPE_SLICE] = 0.0
    out[~detected[:, 2], LEFT_HAND_SLICE] = 0.0
    out[~detected[:, 3], RIGHT_HAND_SLICE] = 0.0
    feats = out.astype(np.float32)
    apply_visibility_rule(feats)
    return feats, detected


def _skeleton(sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The skeleton in the body frame, animated: (body (N, 33, 3), head centre, head rotations)."""
    v = sc.visitor
    n = len(sc.x)
    body = np.broadcast_to(pose_template(v.height, v.shoulder_scale), (n, 33, 3)).copy()
    swing = 0.40 * sc.gait_amp * np.sin(sc.gait)  # leg swing, rad
    hips = body[:, [23, 24]]
    body[:, LEFT_LEG] = _about(body[:, LEFT_LEG], hips[:, 0], _rot_x(swing))
    body[:, RIGHT_LEG] = _about(body[:, RIGHT_LEG], hips[:, 1], _rot_x(-swing))
    sh = body[:, [11, 12]]
    body[:, LEFT_ARM] = _about(body[:, LEFT_ARM], sh[:, 0], _rot_x(-0.6 * swing))
    body[:, RIGHT_ARM] = _about(body[:, RIGHT_ARM], sh[:, 1], _rot_x(0.6 * swing))
    # arms crossed: both arms forward and up to the chest
    body[:, LEFT_ARM] = _about(body[:, LEFT_ARM], sh[:, 0], _rot_x(-1.3 * sc.arms))
    body[:, RIGHT_ARM] = _about(body[:, RIGHT_ARM], sh[:, 1], _rot_x(-1.3 * sc.arms))
    # a wave: the right arm goes up sideways
    body[:, RIGHT_ARM] = _about(body[:, RIGHT_ARM], sh[:, 1], _rot_z(-2.4 * sc.wave))
    head_c = np.array([0.0, HEAD_CENTER_Y * v.height, 0.0])
    head_rot = np.einsum("nij,njk->nik", _rot_y(sc.head_yaw), _rot_x(-sc.head_pitch))
    pivot = np.broadcast_to(head_c, (n, 3))
    body[:, HEAD_POINTS] = _about(body[:, HEAD_POINTS], pivot, head_rot)
    return body, head_c, head_rot


def _face_mesh(
    sc: Scenario,
    meshes: np.ndarray,
    s: float,
    head_c: np.ndarray,
    pivot: np.ndarray,
    head_rot: np.ndarray,
) -> np.ndarray:
    """The face mesh (N, 468, 3) in the body frame, with the jaw opening."""
    v = sc.visitor
    n = len(sc.x)
    mix = np.asarray(v.face_mix)
    mesh = np.einsum("k,kpd->pd", mix, meshes) * s  # a blend of real identities
    mesh[:, 1] = (mesh[:, 1] - mesh[:, 1].mean()) * v.face_aspect + mesh[:, 1].mean()
    mouth_y = mesh[[61, 291], 1].mean()
    chin_y = mesh[152, 1]
    below = np.clip((mouth_y - mesh[:, 1]) / (mouth_y - chin_y), 0.0, 1.0)  # 0 above mouth
    face = np.broadcast_to(mesh + head_c, (n, 468, 3)).copy()
    face[..., 1] -= 0.03 * s * sc.jaw[:, None] * below[None, :]
    return _about(face, pivot, head_rot)


def _hands(sc: Scenario, body: np.ndarray, s: float) -> list[np.ndarray]:
    """Both hands (N, 21, 3) in the body frame: hanging from the wrists, thumbs
    forward; a waving hand is up."""
    n = len(sc.x)
    tmpl = hand_template() * s
    hands = []
    for wrist, side, raised in ((15, 1.0, np.zeros(n)), (16, -1.0, sc.wave)):
        h = np.stack([-side * tmpl[:, 2], tmpl[:, 1], tmpl[:, 0]], -1)  # -> (21, 3) body frame
        h = np.broadcast_to(h, (n, 21, 3)).copy()
        flip = np.where(raised > 0.5, np.pi, 0.0)
        h = np.einsum("nij,nkj->nki", _rot_z(flip), h)
        hands.append(h + body[:, wrist][:, None])
    return hands


def _render_pose(
    rng, out: np.ndarray, world_pose: np.ndarray, sc: Scenario, cam: Camera, depth: np.ndarray
) -> np.ndarray:
    """Pose into ``out``: projection, relative depth, visibility, jitter; returns detected."""
    n = len(sc.x)
    px, py = _project(world_pose, cam)
    hip_depth = world_pose[:, [23, 24], 2].mean(axis=1)
    pz = (world_pose[..., 2] - hip_depth[:, None]) * cam.fx / hip_depth[:, None]
    jitter = (0.002 + 0.0012 * depth)[:, None]
    px = px + rng.normal(0, 1, px.shape) * jitter + _ar1(rng, (n, 1), 0.004, 0.8)
    py = py + rng.normal(0, 1, py.shape) * jitter + _ar1(rng, (n, 1), 0.004, 0.8)
    pz = pz + rng.normal(0, 0.03, pz.shape)
    glitch = rng.random(n) < 0.01
    px[glitch] += rng.normal(0, 0.04, (glitch.sum(), 1))
    py[glitch] += rng.normal(0, 0.04, (glitch.sum(), 1))
    inside = np.minimum.reduce([px, 1 - px, py, 1 - py])
    turned = np.abs(np.sin(sc.body_yaw))[:, None] * np.where(
        np.arange(33) % 2 == 1, np.sign(sc.body_yaw)[:, None], -np.sign(sc.body_yaw)[:, None]
    ).clip(0, 1)
    vis = _sigmoid((inside + 0.02) / 0.015) * (1 - 0.45 * turned)
    vis = np.clip(vis + rng.normal(0, 0.04, vis.shape) - 0.02, 0.0, 1.0)
    pose = np.stack([px, py, pz, vis], -1)  # -> (N, 33, 4)
    out[:, POSE_SLICE] = pose.reshape(n, -1)
    return _tracked(rng, np.full(n, 0.8)) & (inside.max(axis=1) > 0)


def _render_face(
    rng,
    out: np.ndarray,
    world_face: np.ndarray,
    sc: Scenario,
    cam: Camera,
    depth: np.ndarray,
    s: float,
) -> np.ndarray:
    """Face mesh into ``out``; detected when large enough and turned to the camera."""
    n = len(sc.x)
    fx_, fy_ = _project(world_face, cam)
    fz = (world_face[..., 2] - depth[:, None]) * cam.fx / depth[:, None]
    face_px = cam.fx * 0.15 * s / depth * cam.width_px
    yaw_to_cam = sc.body_yaw + sc.head_yaw - np.arctan2(-sc.x, sc.z)
    p_face = _sigmoid((face_px - 24.0) / 6.0) * _sigmoid((1.0 - np.abs(yaw_to_cam)) / 0.1)
    face_ok = _tracked(rng, p_face)
    fj = (0.0008 + 0.0006 * depth)[:, None]
    shift = _ar1(rng, (n, 2), 0.002, 0.7)
    fx_ = fx_ + rng.normal(0, 1, fx_.shape) * fj + shift[:, :1]
    fy_ = fy_ + rng.normal(0, 1, fy_.shape) * fj + shift[:, 1:]
    fz = fz + rng.normal(0, 0.002, fz.shape)
    out[:, FACE_SLICE] = np.stack([fx_, fy_, fz], -1).reshape(n, -1)
    return face_ok


def _render_blendshapes(
    rng, out: np.ndarray, sc: Scenario, depth: np.ndarray, real_bs: np.ndarray
) -> None:
    """Blendshape scores into ``out``.

    The resting face: the median of the real faces' scores (one of them,
    the astronaut, smiles broadly for the photographer; visitors at the
    robot do not), varied per person.
    """
    n = len(sc.x)
    base_bs = np.median(real_bs, axis=0)
    person = base_bs * rng.lognormal(0.0, 0.35, base_bs.shape)
    bs = np.broadcast_to(person, (n, 52)).copy()
    noise_sd = (0.012 + 0.02 * depth / 2.0)[:, None]
    jaw_seen = sc.jaw
    bs[:, _B["jawOpen"]] += jaw_seen
    bs[:, _B["mouthClose"]] *= np.clip(1 - 3 * jaw_seen, 0, 1)
    for name, k in (("mouthLowerDownLeft", 0.5), ("mouthLowerDownRight", 0.5),
                    ("mouthUpperUpLeft", 0.2), ("mouthUpperUpRight", 0.2),
                    ("mouthFunnel", 0.15)):  # fmt: skip
        bs[:, _B[name]] += k * jaw_seen
    for name in ("mouthSmileLeft", "mouthSmileRight", "cheekSquintLeft", "cheekSquintRight"):
        bs[:, _B[name]] += 0.5 * sc.smile
    blinks = np.zeros(n)
    for start in np.cumsum(rng.exponential(3.5 * 10, 1 + n // 20)).astype(int):
        blinks[start : start + 2] = rng.uniform(0.6, 0.95)
    bs[:, _B["eyeBlinkLeft"]] += blinks
    bs[:, _B["eyeBlinkRight"]] += blinks
    look = np.clip(sc.head_yaw, -1, 1)
    bs[:, _B["eyeLookOutLeft"]] += 0.3 * np.clip(look, 0, 1)
    bs[:, _B["eyeLookInRight"]] += 0.3 * np.clip(look, 0, 1)
    bs[:, _B["eyeLookOutRight"]] += 0.3 * np.clip(-look, 0, 1)
    bs[:, _B["eyeLookInLeft"]] += 0.3 * np.clip(-look, 0, 1)
    bs += rng.normal(0, 1, bs.shape) * noise_sd
    out[:, BLENDSHAPE_SLICE] = np.clip(bs, 0.0, 1.0)


def _render_hands(
    rng, out: np.ndarray, world_hands: list[np.ndarray], sc: Scenario, cam: Camera, s: float
) -> list[np.ndarray]:
    """Both hands into ``out``; returns detected for the left and the right hand."""
    n = len(sc.x)
    hand_ok = []
    for sl, h in zip((LEFT_HAND_SLICE, RIGHT_HAND_SLICE), world_hands, strict=True):
        hx, hy = _project(h, cam)
        hdepth = h[:, :1, 2]
        hz = (h[..., 2] - hdepth) * cam.fx / hdepth
        hand_px = cam.fx * 0.18 * s / hdepth[:, 0] * cam.width_px
        in_frame = (hx[:, 0] > 0) & (hx[:, 0] < 1) & (hy[:, 0] > 0) & (hy[:, 0] < 1)
        raised = np.maximum(sc.arms, sc.wave if sl is RIGHT_HAND_SLICE else 0.0)
        p = _sigmoid((hand_px - 55.0) / 8.0) * (0.55 + 0.45 * raised) * in_frame
        ok = _tracked(rng, p)
        hj = (0.002 + 0.001 * hdepth[:, 0])[:, None]
        hx = hx + rng.normal(0, 1, hx.shape) * hj
        hy = hy + rng.normal(0, 1, hy.shape) * hj
        out[:, sl] = np.stack([hx, hy, hz + rng.normal(0, 0.005, hz.shape)], -1).reshape(n, -1)
        hand_ok.append(ok)
    return hand_ok
