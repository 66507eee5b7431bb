"""Network shapes and sizes, and post-processing on synthetic output maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from harness.contract import ImageGrasp, PolicyError
from policies.networks import GGCNN, AFFGANet, TriangleNet, parameter_count
from policies.postprocess import (
    Candidates,
    angle_mode_bins,
    bin_to_angle,
    oar_candidates,
    oar_read,
    rectangle_candidates,
    rectangle_read,
    triangle_candidates,
    triangle_read,
)


def test_full_size_affga_net_has_the_released_parameter_count():
    assert parameter_count(AFFGANet("resnet101")) == pytest.approx(69.7e6, rel=0.002)


def test_ggcnn_has_62420_parameters():
    assert parameter_count(GGCNN()) == 62_420


@pytest.mark.parametrize("network", [lambda: AFFGANet("resnet18", channels=64),
                                     lambda: TriangleNet("resnet18", channels=64)])
def test_compact_networks_give_maps_at_input_resolution(network):
    net = network().eval()
    with torch.no_grad():
        confidence, angles, width = net(torch.zeros(1, 3, 160, 160))
    assert angles.shape == (1, 120, 160, 160) and width.shape == (1, 1, 160, 160)
    assert confidence.shape[-2:] == (160, 160)


def test_triangle_spp_dilations_are_configurable():
    net = TriangleNet("resnet18", dilations=(1, 6, 12, 18))
    assert [branch[0].dilation[0] for branch in net.spp] == [1, 6, 12, 18]
    assert [branch[0].dilation[0] for branch in TriangleNet("resnet18").spp] == [1, 2, 4, 6]


def _maps(row: int, col: int, angle_bin: int, width: float, size: int = 64):
    confidence = np.zeros((size, size))
    confidence[row, col] = 1.0
    angles = np.zeros((120, size, size))
    angles[angle_bin, row, col] = 1.0
    widths = np.full((size, size), width)
    return confidence, angles, widths


def test_a_single_peak_gives_exactly_the_expected_oar():
    confidence, angles, widths = _maps(20, 33, 30, 0.25)
    candidates = oar_candidates(confidence, angles, widths, width_scale=200.0, d1_px=8, d2_px=20, threshold=0.1,
                                mode="peaks")
    assert len(candidates) == 1
    oar = candidates[0]
    assert (oar.x, oar.y) == (33.0, 20.0)
    assert oar.theta == pytest.approx(math.pi / 2)  # bin 30 of 120
    assert oar.w == pytest.approx(50.0) and (oar.d1, oar.d2) == (8, 20)


def test_every_pixel_above_the_threshold_is_a_candidate_best_first():
    confidence = np.zeros((12, 12))
    confidence[3, 4], confidence[3, 5], confidence[8, 8], confidence[0, 0] = 0.9, 0.7, 0.8, 0.4
    angles = np.zeros((120, 12, 12))
    angles[60, 3, 5] = 1.0
    widths = np.full((12, 12), 0.1)
    widths[8, 8] = 0.3
    candidates = oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=0, width_sigma=0)
    assert [(c.x, c.y) for c in candidates] == [(4.0, 3.0), (8.0, 8.0), (5.0, 3.0)]
    assert [c.confidence for c in candidates] == [0.9, 0.8, 0.7]
    assert candidates[1].w == pytest.approx(60.0) and candidates[2].theta == pytest.approx(math.pi)
    peaks = oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=0, width_sigma=0, mode="peaks")
    assert [(c.x, c.y) for c in peaks] == [(4.0, 3.0), (8.0, 8.0)]
    assert len(oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=0, width_sigma=0, limit=2)) == 2
    with pytest.raises(PolicyError, match="mode"):
        oar_candidates(confidence, angles, widths, 200.0, 8, 20, mode="best")


def test_a_wider_blur_ranks_a_confident_regions_interior_before_its_sharpest_edge_pixel():
    confidence = np.zeros((40, 40))
    confidence[10:25, 10:25] = 0.8
    confidence[10, 17] = 0.95  # the network's single most confident pixel, on the region's edge
    angles, widths = np.zeros((120, 40, 40)), np.full((40, 40), 0.1)
    widths[17, 17] = 0.4
    sharp = oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=0)
    assert (sharp[0].x, sharp[0].y) == (17.0, 10.0)
    assert oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=1.0)[0].y < 14  # still near the edge
    wide = oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=4.0, width_sigma=0)
    assert (wide[0].x, wide[0].y) == (17.0, 17.0) and wide[0].w == pytest.approx(80.0)
    assert all(10 <= c.x < 25 and 10 <= c.y < 25 for c in wide)  # the blur moves no candidate outside


def test_every_pixel_above_the_threshold_means_all_of_them_not_the_first_thousand():
    # Eq. 11 maximises Q over every pixel with Q > 0.5: the least confident object's pixels count too.
    confidence = np.full((64, 64), 0.9)
    confidence[60:, 60:] = 0.6
    angles, widths = np.zeros((120, 64, 64)), np.full((64, 64), 0.1)
    candidates = oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=0, width_sigma=0)
    assert len(candidates) == 64 * 64
    assert (candidates[-1].x, candidates[-1].y) == (63.0, 63.0)


def test_angle_logits_choose_the_same_bins_as_their_sigmoids():
    # The policies pass the angle head's logits: the sigmoid of a 120 x H x W map cost more than the network.
    rng = np.random.default_rng(3)
    confidence, widths = rng.uniform(0, 1, (32, 32)), rng.uniform(0, 1, (32, 32))
    logits = rng.normal(0, 4, (120, 32, 32)).astype(np.float32)
    from_logits = oar_candidates(confidence, logits, widths, 200.0, 8, 20)
    from_sigmoids = oar_candidates(confidence, 1 / (1 + np.exp(-logits)), widths, 200.0, 8, 20)
    assert len(from_logits) > 100 and from_logits == from_sigmoids


def test_a_second_angle_is_read_at_least_the_separation_from_the_first_and_ranked_by_its_probability():
    confidence, widths = np.zeros((8, 8)), np.full((8, 8), 0.1)
    confidence[2, 3], confidence[5, 5] = 0.9, 0.8
    logits = np.full((120, 8, 8), -8.0)
    logits[[10, 11, 70], 2, 3] = [3.0, 2.9, 2.0]  # bin 11 is the best one turned 3 degrees; bin 70 is 180 away
    logits[[40, 45], 5, 5] = [2.0, -3.0]  # a clear best angle: its second reads under the threshold
    one = oar_candidates(confidence, logits, widths, 200.0, 8, 20, sigma=0, width_sigma=0)
    two = oar_candidates(confidence, logits, widths, 200.0, 8, 20, sigma=0, width_sigma=0, angle_modes=2)
    assert [(c.x, c.y, c.theta) for c in two[::2]] == [(c.x, c.y, c.theta) for c in one]
    second = two[1]
    assert (second.x, second.y) == (3.0, 2.0) and second.theta == pytest.approx(bin_to_angle(70, 120))
    sigmoid = 1 / (1 + np.exp(-np.array([3.0, 2.0])))
    assert second.confidence == pytest.approx(0.9 * sigmoid[1] / sigmoid[0])
    assert len(two) == 3 and all(c.confidence > 0.5 for c in two)
    assert [c.confidence for c in two] == sorted((c.confidence for c in two), reverse=True)
    from_probabilities = oar_candidates(confidence, 1 / (1 + np.exp(-logits)), widths, 200.0, 8, 20, sigma=0,
                                        width_sigma=0, angle_modes=2, angle_logits=False)
    assert from_probabilities == pytest.approx(two)
    with pytest.raises(PolicyError, match="angle_modes must be at least 1"):
        oar_candidates(confidence, logits, widths, 200.0, 8, 20, angle_modes=0)


def test_a_centred_read_out_starts_at_each_regions_centre_and_takes_the_regions_by_their_peaks():
    confidence = np.zeros((40, 60))
    confidence[10:15, 5:46] = 0.8  # a band along a part, its sharpest pixel near one end
    confidence[12, 42] = 0.95
    confidence[30:33, 50:53] = 0.7
    angles, widths = np.zeros((120, 40, 60)), np.full((40, 60), 0.1)
    plain = oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=0, width_sigma=0)
    centred = oar_candidates(confidence, angles, widths, 200.0, 8, 20, sigma=0, width_sigma=0, centred=True)
    assert (plain[0].x, plain[0].y) == (42.0, 12.0)
    weights = confidence[10:15, 5:46]
    centre_row = float((weights * np.arange(10, 15)[:, None]).sum() / weights.sum())
    centre_col = float((weights * np.arange(5, 46)[None]).sum() / weights.sum())
    assert (centred[0].x, centred[0].y) == (round(centre_col), round(centre_row)) == (25, 12)
    assert centred[0].confidence == pytest.approx(0.95)  # its region's peak
    band = 5 * 41
    assert all(10 <= c.y < 15 for c in centred[:band]) and all(c.y >= 30 for c in centred[band:])
    assert [c.confidence for c in centred] == sorted((c.confidence for c in centred), reverse=True)
    distances = [math.hypot(c.x - centre_col, c.y - centre_row) for c in centred[:band]]
    assert distances == sorted(distances)
    assert sorted((c.x, c.y) for c in centred) == sorted((c.x, c.y) for c in plain)  # the same pixels
    assert all(c.confidence > 0.5 for c in centred)


def test_angle_modes_pick_bins_apart_around_the_circle():
    values = np.zeros((120, 1))
    values[[0, 119, 5, 60, 100], 0] = [5.0, 4.9, 4.0, 3.0, 3.5]
    assert angle_mode_bins(values, 3, 10)[:, 0].tolist() == [0, 100, 60]  # 119 and 5 lie within 10 bins of 0


def test_angle_bins_wrap_at_0_and_2pi():
    assert bin_to_angle(0, 120) == 0.0
    assert bin_to_angle(119, 120) == pytest.approx(2 * math.pi * 119 / 120)
    assert bin_to_angle(120, 120) == 0.0
    confidence, angles, widths = _maps(10, 10, 119, 0.2)
    assert oar_candidates(confidence, angles, widths, 200.0, 8, 20, threshold=0.1)[0].theta < 2 * math.pi


def test_a_single_peak_gives_the_expected_triangle():
    confidence, angles, widths = _maps(30, 30, 0, 0.2)  # arrow to image right, 40 px
    triangle = triangle_candidates(confidence, angles, widths, 200.0, base_px=25, threshold=0.1)[0]
    assert (triangle.x, triangle.y) == pytest.approx((10.0, 30.0))
    np.testing.assert_allclose(triangle.apex, [50.0, 30.0])


def test_a_single_peak_gives_the_expected_rectangle():
    quality = np.zeros((100, 100))
    quality[40, 60] = 20.0
    angle = 0.3
    cos2, sin2 = np.full_like(quality, math.cos(2 * angle)), np.full_like(quality, math.sin(2 * angle))
    rectangle = rectangle_candidates(quality, cos2, sin2, np.full_like(quality, 0.2))[0]
    assert (rectangle.x, rectangle.y) == (60.0, 40.0)
    assert rectangle.theta == pytest.approx(angle) and rectangle.w == pytest.approx(30.0)


def test_gg_cnn_maps_read_at_peaks_as_released_or_at_every_pixel_above_one_half():
    quality = np.zeros((60, 60))
    quality[10, 10], quality[10, 12], quality[40, 40], quality[50, 5] = 0.9, 0.7, 0.8, 0.3
    cos2, sin2, width = np.ones_like(quality), np.zeros_like(quality), np.full_like(quality, 0.2)
    peaks = rectangle_candidates(quality, cos2, sin2, width, sigma=0)
    assert [(r.x, r.y) for r in peaks] == [(10.0, 10.0), (40.0, 40.0), (5.0, 50.0)]  # 20 px apart, above 0.2
    every = rectangle_candidates(quality, cos2, sin2, width, sigma=0, mode="all")
    assert [(r.x, r.y) for r in every] == [(10.0, 10.0), (40.0, 40.0), (12.0, 10.0)]
    assert [r.confidence for r in every] == [0.9, 0.8, 0.7]


@pytest.mark.parametrize("options", [{}, {"angle_modes": 3, "centred": True}, {"mode": "peaks", "sigma": 0}])
def test_a_read_as_arrays_is_the_representations_image_grasps_exactly(options):
    # The policies read candidates as arrays; the representations' own geometry must give the same grasps,
    # bit for bit (the triangle's centre goes through its base and back).
    rng = np.random.default_rng(3)
    confidence = _smooth(rng.random((48, 48)))
    angles, widths = rng.normal(size=(120, 48, 48)).astype(np.float32), rng.random((48, 48)).astype(np.float32)
    oars = oar_read(confidence, angles, widths, 200.0, 8.5, 20.5, **options)
    assert len(oars) > 10
    assert oars.grasps() == [o.to_image_grasp() for o in oar_candidates(confidence, angles, widths, 200.0, 8.5,
                                                                        20.5, **options)]
    triangles = triangle_read(confidence, angles, widths, 200.0, 25.0, 7.5, **options)
    assert triangles.grasps() == [t.to_image_grasp(d1=7.5) for t in triangle_candidates(
        confidence, angles, widths, 200.0, 25.0, **options)]
    gg_options = {k: v for k, v in options.items() if k != "angle_modes"}
    cos2, sin2 = rng.normal(size=(2, 48, 48)).astype(np.float32)
    rectangles = rectangle_read(confidence, cos2, sin2, widths, **gg_options)
    assert len(rectangles) and rectangles.grasps() == [r.to_image_grasp() for r in rectangle_candidates(
        confidence, cos2, sin2, widths, **gg_options)]


def _smooth(noise: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    smooth = ndimage.gaussian_filter(noise, 3).astype(np.float32)
    return (smooth - smooth.min()) / (smooth.max() - smooth.min())


def test_candidates_as_arrays_keep_the_grasps_they_were_made_of():
    grasps = [ImageGrasp(1.0, 2.0, 0.5, 30.0, (8.0, 20.0), 0.9), ImageGrasp(3.0, 4.0, 1.5, 12.0, (8.0, 20.0), 0.7)]
    candidates = Candidates.of(grasps)
    assert len(candidates) == 2 and candidates.grasps() == grasps
    assert candidates.take(np.array([1])).grasps() == grasps[1:]
    assert candidates.then(candidates).grasps() == grasps + grasps
    assert Candidates.of([]).grasps() == [] and len(Candidates.empty()) == 0
    with pytest.raises(PolicyError, match="share their jaw sizes"):
        Candidates.of([grasps[0], ImageGrasp(1.0, 2.0, 0.5, 30.0, None, 0.9)])


def test_below_threshold_gives_nothing():
    confidence, angles, widths = _maps(20, 20, 5, 0.2)
    assert oar_candidates(confidence * 0.4, angles, widths, 200.0, 8, 20, sigma=0, width_sigma=0) == []


def test_sub_pixel_convolution_equals_the_transposed_convolution():
    from policies.networks import SubPixelTransposedConv

    torch.manual_seed(0)
    fast = SubPixelTransposedConv(4, 6, 3)
    slow = torch.nn.ConvTranspose2d(4, 6, 9, 3, 3, 1)
    with torch.no_grad():
        slow.weight.copy_(fast.weight)
        slow.bias.copy_(fast.bias)
        x = torch.randn(2, 4, 11, 13)
        expected = slow(x)[:, :, :33, :39]
        torch.testing.assert_close(fast(x), expected, atol=1e-5, rtol=1e-5)
    assert parameter_count(fast) == parameter_count(slow)

