"""As-sprayed coats: the smooth spray field and the patch model."""

import numpy as np
import pytest

from models.errors import ConfigError
from models.spray import SprayModel, patch_field, spray_field


def _grid(nx=81, ny=61, step=2.0):
    u, v = np.meshgrid(np.arange(nx) * step, np.arange(ny) * step, indexing="ij")
    return np.column_stack([u.ravel(), v.ravel()])


def test_spray_field_spans_the_regions_range_and_is_reproducible():
    uv = _grid()
    a = spray_field(uv, (2.12, 3.37), np.random.default_rng(4))
    b = spray_field(uv, (2.12, 3.37), np.random.default_rng(4))
    assert a.min() == pytest.approx(2.12) and a.max() == pytest.approx(3.37)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, spray_field(uv, (2.12, 3.37), np.random.default_rng(5)))


def test_spray_field_is_mostly_long_wavelength_build():
    """Build differences carry the range; striping and roughness add only a few um."""
    uv = _grid()
    t = spray_field(uv, (2.0, 3.0), np.random.default_rng(0))
    smooth = spray_field(uv, (2.0, 3.0), np.random.default_rng(0), SprayModel(stripe_mm=0.0, roughness_mm=0.0))
    fine = t - smooth
    assert np.ptp(smooth) == pytest.approx(1.0)
    assert 0.5e-3 < fine.std() < 5e-3


def test_striping_has_the_spray_pitch():
    """With one coat and no build or roughness left, the field is a ripple at the spray pitch."""
    uv = _grid(201, 3, 1.0)
    m = SprayModel(build_length_mm=5000.0, pitch_mm=25.0, stripe_mm=0.01, roughness_mm=0.0, coats=1)
    t = spray_field(uv, (1.0, 1.02), np.random.default_rng(1), m)
    row = t[uv[:, 1] == 0.0] - t.mean()
    spectrum = np.abs(np.fft.rfft(row * np.hanning(len(row))))
    freq = np.fft.rfftfreq(len(row), 1.0)
    peak = freq[np.argmax(spectrum[1:]) + 1]
    # the stripes run at a random angle: along u their period is pitch / |cos|, never shorter
    assert 1.0 / peak >= 25.0 * 0.9


def test_patch_model_blends_over_the_given_width():
    uv = _grid()
    hard = patch_field(uv, (2.0, 3.0), np.random.default_rng(2), patches=3, blend_mm=0.0, ripple_mm=0.0)
    soft = patch_field(uv, (2.0, 3.0), np.random.default_rng(2), patches=3, blend_mm=40.0, ripple_mm=0.0)
    assert len(np.unique(np.round(hard, 9))) <= 3  # hard steps: one level per patch
    steps_hard = np.abs(np.diff(hard.reshape(81, 61), axis=0)).max()
    steps_soft = np.abs(np.diff(soft.reshape(81, 61), axis=0)).max()
    assert steps_soft < 0.25 * steps_hard


def test_bad_inputs_are_refused():
    with pytest.raises(ConfigError, match="thickness range"):
        spray_field(_grid(), (3.0, 2.0), np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"spray\.pitch_mm"):
        SprayModel(pitch_mm=0.0)
