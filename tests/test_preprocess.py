"""Network input from camera images: normalisation values and the resize filter."""

import cv2
import numpy as np
import pytest

from unified_net.core.preprocess import MEAN_RGB, STD_RGB, letterbox, normalize, prepare


def reference_normalize(images_bgr: np.ndarray) -> np.ndarray:
    rgb = images_bgr[..., ::-1].astype(np.float32) / 255.0
    return ((rgb - MEAN_RGB) / STD_RGB).transpose(0, 3, 1, 2)


@pytest.mark.parametrize("shape", [(1, 384, 512, 3), (2, 64, 96, 3), (1, 5, 7, 3)])
def test_normalize_is_imagenet_rgb_chw(shape):
    images = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    got = normalize(images)
    assert got.shape == (shape[0], 3, shape[1], shape[2]) and got.dtype == np.float32
    np.testing.assert_allclose(got, reference_normalize(images), atol=1e-5)
    np.testing.assert_array_equal(normalize(images[0]), got[:1])  # a single (H, W, 3) image
    strided = np.ascontiguousarray(images[..., ::-1])[..., ::-1]  # same pixels, reversed strides
    np.testing.assert_array_equal(normalize(strided), got)


@pytest.mark.parametrize("orig_hw, net_hw, interp", [((480, 640), (384, 512), cv2.INTER_LINEAR), ((480, 640), (192, 256), cv2.INTER_AREA), ((240, 320), (384, 512), cv2.INTER_LINEAR)])
def test_letterbox_filter_is_bilinear_down_to_half_size_then_area(orig_hw, net_hw, interp):
    image = np.random.default_rng(1).integers(0, 256, (*orig_hw, 3), dtype=np.uint8)
    canvas, lb = letterbox(image, net_hw)
    h, w = lb.content_hw
    np.testing.assert_array_equal(canvas[:h, :w], cv2.resize(image, (w, h), interpolation=interp))
    assert not canvas[h:].any() and not canvas[:, w:].any()
    x, lb2 = prepare(image, net_hw=net_hw)
    assert lb2 == lb and x.shape == (1, 3, *net_hw)
