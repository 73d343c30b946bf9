"""Peak finding, map resizing and field boundary on synthetic maps with known answers."""

import numpy as np
import pytest

from heads import decoding
from heads.decoding import argmax_over_zero, cell_to_input, field_boundary, find_peaks, find_peaks_per_map, finite_or, input_to_cell, resize_maps, sample_grid


def blob(shape, x, y, sigma=2.0, peak=1.0):
    ys, xs = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float32)
    return peak * np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / (2 * sigma**2))


def test_peaks_are_found_best_first_with_sub_pixel_positions():
    heat = np.maximum(blob((40, 50), 20.3, 10.7), blob((40, 50), 35.0, 30.0, peak=0.8))
    peaks = find_peaks(heat, threshold=0.1)
    assert peaks.shape == (2, 3)
    np.testing.assert_allclose(peaks[0, :2], [20.3, 10.7], atol=0.02)
    np.testing.assert_allclose(peaks[1], [35.0, 30.0, 0.8], atol=1e-4)


def test_threshold_top_k_and_distance_suppression():
    heat = blob((40, 60), 10, 10, peak=0.9) + blob((40, 60), 16, 10, sigma=1.0, peak=0.5) + blob((40, 60), 40, 30, peak=0.05)
    assert len(find_peaks(heat, threshold=0.1)) == 2  # the 0.05 blob is below threshold
    assert len(find_peaks(heat, threshold=0.01)) == 3
    assert len(find_peaks(heat, threshold=0.01, top_k=1)) == 1
    close = find_peaks(heat, threshold=0.1, min_distance=8)
    assert len(close) == 1 and abs(close[0, 0] - 10) < 0.5


def test_larger_nms_kernel_merges_neighbouring_maxima():
    heat = blob((20, 30), 10, 10, sigma=0.7) + blob((20, 30), 13, 10, sigma=0.7, peak=0.9)
    assert len(find_peaks(heat, 0.1, kernel=3)) == 2
    assert len(find_peaks(heat, 0.1, kernel=7)) == 1


@pytest.mark.parametrize("value", [np.nan, 0.0, 0.5, 3.0, np.inf])
def test_nan_and_constant_maps_have_no_peaks(value):
    assert find_peaks(np.full((24, 32), value, dtype=np.float32), threshold=0.1).shape == (0, 3)


def test_nan_pixels_do_not_break_a_real_peak():
    heat = blob((30, 30), 15, 15)
    heat[0:5, 0:5] = np.nan
    heat[14, 20] = np.inf
    peaks = find_peaks(heat, 0.1)
    assert len(peaks) == 1 and np.all(np.isfinite(peaks))
    np.testing.assert_allclose(peaks[0, :2], [15, 15], atol=0.05)


def test_plateau_gives_one_peak():
    heat = np.zeros((10, 10), dtype=np.float32)
    heat[4:6, 4:7] = 0.7
    assert len(find_peaks(heat, 0.1)) == 1


def reference_peaks(values, threshold, kernel):
    """The NMS rule written pixel by pixel: above threshold, higher than every earlier (raster
    order) neighbour in the window, not lower than any later one, and some neighbour lower."""
    r, (h, w) = kernel // 2, values.shape
    values = np.where(np.isfinite(values), values, -np.inf)
    found = set()
    for y in range(h):
        for x in range(w):
            v = values[y, x]
            if not v > threshold:
                continue
            window = [(y + dy, x + dx, dy < 0 or (dy == 0 and dx < 0)) for dy in range(-r, r + 1) for dx in range(-r, r + 1) if (dy or dx) and 0 <= y + dy < h and 0 <= x + dx < w]
            if all(v > values[ny, nx] if earlier else v >= values[ny, nx] for ny, nx, earlier in window) and any(v > values[ny, nx] for ny, nx, _ in window):
                found.add((x, y))
    return found


@pytest.mark.parametrize("prefilter_above", [0, 10**9])  # with and without the dilation prefilter
@pytest.mark.parametrize("kernel", [3, 5])
def test_peak_rule_matches_a_pixel_by_pixel_reference_on_plateaus_nan_and_edges(kernel, prefilter_above, monkeypatch):
    monkeypatch.setattr(decoding, "PREFILTER_ABOVE", prefilter_above)
    rng = np.random.default_rng(kernel)
    for _ in range(40):
        h, w = rng.integers(1, 14, 2)
        values = (rng.integers(0, 4, (h, w)) / 3).astype(np.float32)  # many ties and plateaus
        values[rng.random((h, w)) < 0.1] = np.nan
        values[rng.random((h, w)) < 0.05] = np.inf
        peaks = find_peaks(values, 0.2, kernel=kernel, refine=False)
        assert {(int(x), int(y)) for x, y, _ in peaks} == reference_peaks(values, 0.2, kernel)


@pytest.mark.parametrize("prefilter_above", [0, 10**9])
def test_peaks_of_several_maps_at_once_are_each_maps_own(prefilter_above, monkeypatch):
    monkeypatch.setattr(decoding, "PREFILTER_ABOVE", prefilter_above)
    maps = np.stack([blob((30, 40), 5, 6) + blob((30, 40), 9, 6, peak=0.6), np.zeros((30, 40)), blob((30, 40), 39, 29, peak=0.4)]).astype(np.float32)
    maps[1, 0, 0] = 0.9  # a corner peak next to map 0's edge must not see map 0 (or map 2)
    together = find_peaks_per_map(maps, 0.1, top_k=1, min_distance=2)
    assert len(together) == 3
    for got, single in zip(together, maps):
        np.testing.assert_array_equal(got, find_peaks(single, 0.1, top_k=1, min_distance=2))
    assert [len(p) for p in together] == [1, 1, 1] and np.abs(together[1][0, :2]).max() <= 0.5  # the corner, refined


@pytest.mark.parametrize("classes", [1, 2, 3, 5])
def test_argmax_over_margins_is_the_argmax_with_ties_to_the_lowest_class(classes):
    maps = np.random.default_rng(classes).integers(-2, 3, (classes, 7, 9)).astype(np.float32)  # many ties
    np.testing.assert_array_equal(argmax_over_zero(maps[1:] - maps[:1]), np.argmax(maps, axis=0))


def test_grid_sampling_is_bilinear_at_the_given_input_points():
    maps = np.random.default_rng(1).random((2, 6, 8)).astype(np.float32)
    origin, step = (1.3, 2.1), (0.8, 1.7)  # input pixels; stride 4
    out = sample_grid(maps, 4, origin, step, (5, 7))
    for i, j in [(0, 0), (2, 3), (4, 6)]:
        u, v = (origin[0] + step[0] * j) / 4 - 0.5, (origin[1] + step[1] * i) / 4 - 0.5
        u, v = np.clip(u, 0, 7), np.clip(v, 0, 5)  # border replicated
        u0, v0 = int(u), int(v)
        u1, v1 = min(u0 + 1, 7), min(v0 + 1, 5)
        fu, fv = u - u0, v - v0
        want = (maps[:, v0, u0] * (1 - fu) + maps[:, v0, u1] * fu) * (1 - fv) + (maps[:, v1, u0] * (1 - fu) + maps[:, v1, u1] * fu) * fv
        np.testing.assert_allclose(out[:, i, j], want, atol=2e-2)  # OpenCV interpolates in 1/32 cell steps


def test_cell_input_round_trip_and_resize_alignment():
    xy = np.array([[0.0, 0.0], [13.25, 7.5]])
    np.testing.assert_allclose(input_to_cell(cell_to_input(xy, 4), 4), xy, atol=1e-5)
    # A blob centred on cell (10, 6) of a stride-4 map is centred on input coordinate (42, 26):
    # between pixels 41 and 42 (whose centres are 41.5 and 42.5).
    np.testing.assert_allclose(cell_to_input(np.array([10, 6]), 4), [42, 26])
    maps = blob((24, 32), 10, 6)[None]
    up = resize_maps(maps, 4, (96, 128))
    assert up.shape == (1, 96, 128)
    np.testing.assert_allclose(up[0, 25:27, 41:43], up[0, 25, 41])
    np.testing.assert_allclose(find_peaks(up[0], 0.1)[0, :2] + 0.5, [42, 26], atol=0.6)


def test_field_boundary_is_the_topmost_field_pixel_per_column():
    labels = np.zeros((50, 40), dtype=np.uint8)
    for x in range(40):
        labels[20 + x // 4 :, x] = 1  # a sloping field edge
    labels[18:23, 12] = 2  # a line above the field edge counts as field
    labels[:, 32:] = 0  # no field on the right
    line = field_boundary(labels, step=4)
    expected = [(x, 20 + x // 4 if x != 12 else 18) for x in range(0, 32, 4)]
    np.testing.assert_array_equal(line, np.array(expected, dtype=np.float32))
    assert field_boundary(np.zeros((10, 10), np.uint8)).shape == (0, 2)


def test_bad_arguments_are_rejected_with_a_message():
    with pytest.raises(ValueError, match="odd"):
        find_peaks(np.zeros((5, 5)), 0.1, kernel=4)
    with pytest.raises(ValueError, match="shape"):
        find_peaks(np.zeros((2, 5, 5)), 0.1)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_finite_or_replaces_every_kind_of_non_finite_value_and_keeps_finite_maps_as_they_are(bad):
    maps = np.random.default_rng(0).standard_normal((3, 8, 9)).astype(np.float32)
    assert finite_or(maps, 0.0) is maps  # no copy
    spoiled = maps.copy()
    spoiled[1, 4, 5] = bad
    fixed = finite_or(spoiled, -7.0)
    assert fixed[1, 4, 5] == -7.0 and np.isfinite(fixed).all()
    fixed[1, 4, 5] = maps[1, 4, 5]
    np.testing.assert_array_equal(fixed, maps)
    assert finite_or(np.zeros((0, 4, 4), np.float32), 0.0).shape == (0, 4, 4)
