"""Augmentation: labels land on the warped image content, flips swap sides, masks pad right."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from unified_net.core.config import AugmentConfig, SourceConfig
from unified_net.core.labels import Boxes, Keypoints, Mask
from unified_net.core.preprocess import letterbox
from unified_net.core.sample import Sample
from unified_net.core.vocab import KEYPOINT_NAMES, SEG_IGNORE, SEGMENTATION_CLASSES
from unified_net.data.augment import Augmenter, fit_sample, warp_sample
from unified_net.data.sources import load_source

OUT = (384, 384)
GEOMETRY_ONLY = dict(brightness=0.0, contrast=0.0, saturation=0.0, hue=0.0, blur=0.0, noise=0.0)


def marker_image(h: int, w: int, x: float, y: float, sigma: float = 4.0) -> np.ndarray:
    """A Gaussian spot centred at continuous (x, y) (pixel i covers [i, i+1))."""
    xs, ys = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    spot = np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / (2 * sigma**2))
    return np.repeat((spot * 255).astype(np.uint8)[..., None], 3, axis=2)


def pose_sample(image: np.ndarray, xy: tuple[float, float], joint: int = 0) -> Sample:
    kps = np.zeros((1, len(KEYPOINT_NAMES), 3), np.float32)
    kps[0, :, :2] = (10, 10)
    kps[0, joint] = (*xy, 1)
    return Sample(image=image, labels={"keypoints": Keypoints(kps, KEYPOINT_NAMES)})


def brightest(image: np.ndarray) -> np.ndarray:
    grey = image.astype(np.float32).sum(axis=2)
    y, x = np.unravel_index(int(np.argmax(grey)), grey.shape)
    return np.array([x + 0.5, y + 0.5])


def test_keypoint_lands_on_the_warped_marker():
    aug = Augmenter(AugmentConfig(**GEOMETRY_ONLY, scale=(0.7, 1.5)), OUT, seed=0)
    rng = np.random.default_rng(1)
    checked = 0
    for i in range(40):
        x, y = rng.uniform(60, 580), rng.uniform(60, 420)
        out = aug(pose_sample(marker_image(480, 640, x, y), (x, y)), aug.rng(0, i))
        assert out.image.shape == (*OUT, 3) and out.valid.shape == OUT
        kp = out.labels["keypoints"].xyv[0]
        visible = kp[:, 2] > 0
        if not visible.any():
            continue  # warped out of view: v = 0 is the right answer, nothing to find
        assert visible.sum() == 1
        assert np.linalg.norm(brightest(out.image) - kp[visible][0, :2]) <= 1.5
        checked += 1
    assert checked >= 20


def test_keypoints_warped_out_of_view_become_invisible():
    s = pose_sample(marker_image(480, 640, 320, 240), (320, 240))
    shift = np.array([[1.0, 0, 1000], [0, 1, 0], [0, 0, 1]])
    out = warp_sample(s, shift, OUT, flipped=False)
    assert (out.labels["keypoints"].xyv[..., 2] == 0).all()
    assert (out.valid == 0).all()


def test_flip_swaps_left_and_right_and_mirrors():
    cfg = AugmentConfig(**GEOMETRY_ONLY, flip=1.0, scale=(1.0, 1.0), rotation=0.0, translation=0.0)
    right_hand = KEYPOINT_NAMES.index("right_hand")
    left_hand = KEYPOINT_NAMES.index("left_hand")
    x, y = 150.0, 200.0
    s = pose_sample(marker_image(480, 640, x, y), (x, y), joint=right_hand)
    out = Augmenter(cfg, OUT, seed=0)(s, np.random.default_rng(0))
    kp = out.labels["keypoints"].xyv[0]
    # The marker that was the right hand is where the left hand is now (the mirrored robot).
    assert kp[left_hand, 2] > 0 and kp[right_hand, 2] == 0
    assert np.linalg.norm(brightest(out.image) - kp[left_hand, :2]) <= 1.5
    fitted = fit_sample(s, OUT).labels["keypoints"].xyv[0, right_hand, :2]
    assert kp[left_hand, 0] > OUT[1] / 2 > fitted[0]  # left half of the image went right


def test_boxes_follow_the_content_under_rotation():
    # A disc (ball): its box after any rotation is the warped disc's box.
    image = np.zeros((480, 640, 3), np.uint8)
    cx, cy, r = 300, 220, 40
    cv2.circle(image, (cx, cy), r, (255, 255, 255), -1, lineType=cv2.LINE_AA)
    box = np.array([[cx - r + 0.5, cy - r + 0.5, cx + r + 0.5, cy + r + 0.5]], np.float32)
    s = Sample(image=image, labels={"boxes": Boxes(box, ["ball"], {"ball"})})
    aug = Augmenter(AugmentConfig(**GEOMETRY_ONLY, translation=0.2), OUT, seed=3)
    checked = 0
    for i in range(20):
        out = aug(s, aug.rng(0, i))
        ys, xs = np.nonzero(out.image[..., 0] > 127)
        if len(out.labels["boxes"].xyxy) == 0:
            continue
        seen = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float32)
        if (seen[:2] <= 0).any() or seen[2] >= OUT[1] or seen[3] >= OUT[0]:
            continue  # clipped by the canvas border
        assert np.abs(out.labels["boxes"].xyxy[0] - seen).max() <= 1.5
        assert out.labels["boxes"].classes == ("ball",)
        checked += 1
    assert checked >= 8


def test_boxes_mostly_outside_are_dropped():
    boxes = np.array([[10, 10, 110, 110], [500, 300, 600, 400]], np.float32)
    s = Sample(image=np.zeros((480, 640, 3), np.uint8), labels={"boxes": Boxes(boxes, ["robot", "ball"], {"robot", "ball"})})
    shift = np.array([[1.0, 0, -80], [0, 1, 0], [0, 0, 1]])  # first box 70 % out on the left
    out = warp_sample(s, shift, (480, 640), flipped=False)
    assert out.labels["boxes"].classes == ("ball",)
    np.testing.assert_allclose(out.labels["boxes"].xyxy, [[420, 300, 520, 400]])


def test_seg_and_valid_masks_are_padded_with_ignore_and_zero():
    seg = np.ones((480, 640), np.uint8)
    valid = np.ones((480, 640), np.uint8)
    valid[100:200, 100:200] = 0  # a crowd region
    s = Sample(image=np.full((480, 640, 3), 200, np.uint8), labels={"segmentation": Mask(seg, SEGMENTATION_CLASSES)}, valid=valid)
    aug = Augmenter(AugmentConfig(**GEOMETRY_ONLY, scale=(0.5, 0.6), translation=0.0), OUT, seed=0)
    out = aug(s, aug.rng(0, 0))
    assert set(np.unique(out.labels["segmentation"].values)) == {1, SEG_IGNORE}
    content = out.image[..., 0] > 100
    # Same nearest warp: padding is ignore in seg and 0 in valid, content is labelled.
    assert ((out.labels["segmentation"].values == SEG_IGNORE) == ~content).mean() > 0.99
    assert (out.valid[out.labels["segmentation"].values == SEG_IGNORE] == 0).all()
    crowd_left = ((out.valid == 0) & (out.labels["segmentation"].values == 1)).sum()
    expected = 100 * 100 * np.abs(np.linalg.det(out.meta["affine"][:, :2]))
    assert abs(crowd_left - expected) < 0.1 * expected


def test_fit_sample_matches_preprocess_letterbox(shared_data):
    samples = load_source(SourceConfig(kind="yolo", path=str(shared_data / "yoeo_custom")), progress=False)
    s = samples[0]
    out = fit_sample(s, OUT)
    expected, lb = letterbox(s.image, OUT)
    np.testing.assert_array_equal(out.image, expected)
    np.testing.assert_allclose(out.labels["boxes"].xyxy, s.labels["boxes"].xyxy * lb.scale, atol=1e-3)
    content_h, content_w = lb.content_hw
    assert (out.valid[: content_h - 1, : content_w - 1] == 1).all() and (out.valid[content_h + 1 :] == 0).all()
    assert (out.labels["segmentation"].values[content_h + 1 :] == SEG_IGNORE).all()
    off = Augmenter(AugmentConfig(enabled=False), OUT, seed=0)(s, np.random.default_rng(5))
    np.testing.assert_array_equal(off.image, out.image)


def test_real_sample_augmentation_is_seeded(shared_data):
    s = load_source(SourceConfig(kind="yolo", path=str(shared_data / "yoeo_custom")), progress=False)[1]
    aug = Augmenter(AugmentConfig(), OUT, seed=7)
    a, b, c = aug(s, aug.rng(2, 5)), aug(s, aug.rng(2, 5)), aug(s, aug.rng(3, 5))
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.labels["boxes"].xyxy, b.labels["boxes"].xyxy)
    assert not np.array_equal(a.image, c.image)
    assert a.image.dtype == np.uint8 and a.labels["segmentation"].values.shape == OUT and a.valid.shape == OUT
    assert len(a.labels["boxes"].xyxy) == len(a.labels["boxes"].classes) and a.labels["boxes"].labelled == s.labels["boxes"].labelled
    # The training dataset draws item i of an epoch from Augmenter.rng: seeded by (seed, epoch, i).
    from unified_net.data.dataset import TaskDataset

    ds = TaskDataset([s], {}, OUT, AugmentConfig(), seed=7)
    ds.set_epoch(2)
    np.testing.assert_array_equal(ds.prepare(s, 5).image, a.image)
    np.testing.assert_array_equal(aug(s, np.random.default_rng([7, 2, 5])).image, a.image)


@pytest.mark.parametrize("field", ["brightness", "contrast", "saturation", "hue", "noise", "gamma", "white_balance", "darken", "motion_blur"])
def test_each_photometric_change_alters_only_colours(shared_data, field):
    image = cv2.imread(str(shared_data / "frames" / "frame0256.jpg"))
    amount = {"hue": 0.2, "darken": 1.0, "motion_blur": 1.0}.get(field, 0.5)
    cfg = AugmentConfig(**{**GEOMETRY_ONLY, field: amount}, flip=0.0, scale=(1.0, 1.0), rotation=0.0, translation=0.0)
    base = Augmenter(AugmentConfig(**GEOMETRY_ONLY, flip=0.0, scale=(1.0, 1.0), rotation=0.0, translation=0.0), OUT, 0)
    out = Augmenter(cfg, OUT, seed=0)(Sample(image=image), np.random.default_rng(4))
    ref = base(Sample(image=image), np.random.default_rng(4))
    assert np.abs(out.image.astype(int) - ref.image.astype(int)).mean() > 1.0
    np.testing.assert_array_equal(out.valid, ref.valid)


def test_hall_options_darken_tint_and_smear(shared_data):
    """darken lowers the mean, white_balance changes the channel ratios, motion_blur removes
    fine detail; each one alone, the rest of the jitter off."""
    image = cv2.imread(str(shared_data / "frames" / "frame0256.jpg"))
    fixed = dict(GEOMETRY_ONLY, flip=0.0, scale=(1.0, 1.0), rotation=0.0, translation=0.0)
    ref = Augmenter(AugmentConfig(**fixed), OUT, 0)(Sample(image=image), np.random.default_rng(1)).image.astype(np.float32)

    def run(**opt):
        return Augmenter(AugmentConfig(**fixed, **opt), OUT, 0)(Sample(image=image), np.random.default_rng(1)).image.astype(np.float32)

    assert run(darken=1.0).mean() < 0.75 * ref.mean()
    ratios = run(white_balance=0.5).reshape(-1, 3).mean(0) / ref.reshape(-1, 3).mean(0)
    assert ratios.max() - ratios.min() > 0.02

    def detail(img):
        return float(np.abs(cv2.Laplacian(img.mean(axis=2), cv2.CV_32F)).mean())

    assert detail(run(motion_blur=1.0)) < 0.9 * detail(ref)
