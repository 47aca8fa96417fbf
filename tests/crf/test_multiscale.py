import numpy as np
import pytest

from autoseg.crf.dense import CRFParams, dense_crf, load_preset, params_from_dict
from autoseg.crf.dense.multiscale import block_mean, coarse_params, upsample_bilinear


def test_block_mean_pads_odd_edges_by_replication():
    a = np.arange(15, dtype=np.float32).reshape(3, 5)
    m = block_mean(a, 2)
    assert m.shape == (2, 3)
    assert m[0, 0] == pytest.approx((0 + 1 + 5 + 6) / 4)
    assert m[1, 2] == pytest.approx(14.0)  # the corner block is the corner pixel replicated
    assert m[0, 2] == pytest.approx((4 + 9) / 2)


def test_bilinear_upsampling_keeps_constants_and_ramps():
    hc, wc, f = 6, 8, 2
    ramp = np.add.outer(np.arange(hc) * 3.0, np.arange(wc) * 2.0).astype(np.float32)[None]
    up = upsample_bilinear(np.concatenate([ramp, np.full_like(ramp, 0.25)]), f, (11, 16))
    assert up.shape == (2, 11, 16)
    np.testing.assert_allclose(up[1], 0.25)
    # pixel centres aligned: fine pixel i sits at coarse coordinate (i + 0.5) / f - 0.5
    yy, xx = np.mgrid[0:11, 0:16]
    exact = 3.0 * ((yy + 0.5) / f - 0.5) + 2.0 * ((xx + 0.5) / f - 0.5)
    inner = (slice(1, 10), slice(1, 15))  # the outermost half pixel is clamped
    np.testing.assert_allclose(up[0][inner], exact[inner], atol=1e-4)


def test_coarse_params_divide_the_position_bandwidths_only():
    p = load_preset("thermal-frame").with_values(downsample=2)
    c = coarse_params(p)
    assert c.theta_alpha == pytest.approx(p.theta_alpha / 2)
    assert c.theta_gamma == pytest.approx(p.theta_gamma / 2)
    assert (c.theta_beta, c.w1, c.w2, c.iterations, c.downsample) == (
        p.theta_beta,
        p.w1,
        p.w2,
        p.iterations,
        1,
    )


def test_coarse_marginals_are_probabilities_at_full_resolution():
    rng = np.random.default_rng(0)
    probs = rng.dirichlet(np.ones(3), size=(37, 50)).transpose(2, 0, 1).astype(np.float32)
    image = rng.uniform(0, 255, (1, 37, 50)).astype(np.float32)
    for mode in ("unary", "bilinear"):
        p = load_preset("thermal-frame").with_values(downsample=3, upsample=mode)
        q = dense_crf(probs, image, p)
        assert q.shape == (3, 37, 50) and q.dtype == np.float32
        np.testing.assert_allclose(q.sum(axis=0), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="multiple of downsample=3"):
        dense_crf(probs, image, p, origin=(0, 4))


@pytest.mark.parametrize(
    "values, match",
    [
        ({"downsample": 0}, "whole number from 1"),
        ({"downsample": 9}, "whole number from 1"),
        ({"downsample": 2.0}, "whole number from 1"),
        ({"downsample": True}, "whole number from 1"),
        ({"upsample": "nearest"}, "upsample must be one of"),
    ],
)
def test_resolution_settings_are_validated(values, match):
    with pytest.raises(ValueError, match=match):
        load_preset("thermal-frame").with_values(**values)


def test_preset_file_resolution_keys(tmp_path):
    base = load_preset("thermal-frame").to_dict()
    assert params_from_dict({**base, "downsample": 3.0}, origin="x.yaml").downsample == 3
    with pytest.raises(ValueError, match="x.yaml: CRF downsample must be a whole number"):
        params_from_dict({**base, "downsample": 1.5}, origin="x.yaml")
    with pytest.raises(ValueError, match="x.yaml: CRF downsample must be a whole number"):
        params_from_dict({**base, "downsample": "two"}, origin="x.yaml")
    with pytest.raises(ValueError, match="x.yaml: CRF upsample must be one of"):
        params_from_dict({**base, "upsample": "cubic"}, origin="x.yaml")
    assert CRFParams(1, 1, 10, 3, (5,)).downsample == 1  # full resolution unless asked
