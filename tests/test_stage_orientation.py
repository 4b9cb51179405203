"""Stage 0 orientation maps: closed-form stripes, and the FFT path against the OpenCV reference."""

import numpy as np
import pytest
import torch

from strandcap.stages.orientation import OrientationConfig, orientation_map, orientation_map_reference
from strandcap.stages.orientation.gabor import gabor_responses_reference


def stripes(phi_deg, h=72, w=88, noise=0.05, seed=0):
    """Dark strands running at ``phi_deg`` (image x right, y down), period ~4.3 px."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    phi = np.radians(phi_deg)
    across = -x * np.sin(phi) + y * np.cos(phi)
    rng = np.random.default_rng(seed)
    return 0.5 + 0.4 * np.cos(2 * np.pi * 0.23 * across) + noise * rng.normal(size=(h, w))


def undirected_deg(a, b):
    d = np.abs(np.asarray(a) - np.asarray(b)) % np.pi
    return np.degrees(np.minimum(d, np.pi - d))


@pytest.mark.parametrize("phi", [0.0, 17.0, 45.0, 90.0, 133.0, 179.0])
def test_stripes_give_their_direction_with_high_confidence(phi):
    angle, conf, strength = orientation_map(stripes(phi))
    inner = (slice(10, -10), slice(10, -10))
    assert np.median(undirected_deg(angle[inner], np.radians(phi))) <= 1.0
    noise = np.random.default_rng(1).random((72, 88))
    _, conf_noise, _ = orientation_map(noise)
    assert np.median(conf[inner]) > 5 * np.median(conf_noise[inner])
    assert (
        angle.dtype == np.float32 and angle.shape == (72, 88) and (angle >= 0).all() and (angle < np.pi).all()
    )


def test_fast_path_matches_the_opencv_reference():
    rng = np.random.default_rng(2)
    img = 0.6 * stripes(30.0, seed=3) + 0.4 * rng.random((72, 88))
    rgb = np.repeat(img[..., None], 3, axis=2)
    cfg = OrientationConfig(n_orientations=36)
    fast = orientation_map(rgb, cfg)
    ref = orientation_map_reference(rgb, cfg)
    np.testing.assert_allclose(fast[2], ref[2], rtol=1e-4, atol=1e-5 * float(ref[2].max()))
    same = fast[0] == ref[0]
    assert same.mean() > 0.97
    # where the argmax differs, the two kernels' responses tie (float32 FFT vs float64 filtering)
    resp = gabor_responses_reference(rgb, cfg)
    k_fast = np.rint(fast[0] / (np.pi / 36)).astype(int) % 36
    picked = np.take_along_axis(resp, k_fast[None], 0)[0]
    np.testing.assert_allclose(picked[~same], resp.max(0)[~same], rtol=1e-3)
    np.testing.assert_allclose(fast[1][same], ref[1][same], rtol=2e-2)


def test_torch_input_stays_torch_on_its_device():
    img = torch.as_tensor(stripes(60.0), dtype=torch.float32)
    angle, conf, _ = orientation_map(img)
    assert isinstance(angle, torch.Tensor) and angle.device == img.device
    assert float(np.median(undirected_deg(angle.numpy()[10:-10, 10:-10], np.radians(60)))) <= 1.0


def test_too_small_an_image_is_refused():
    with pytest.raises(ValueError, match="too small"):
        orientation_map(np.zeros((20, 20)))
