"""As-sprayed coating thickness over a region: overlapping spray passes, or patches of different build.

A thermal-protection coat is sprayed in passes: the gun moves along parallel lines ``pitch``
apart and lays a bead whose flow and speed drift slowly, and several coats are sprayed in
different directions. What a gauge finds on such a coat (the paper's Table 8: 2.12-3.37 mm
inside one region) is the sum of
  * build differences: the flow and gun-speed drift of the passes, a smooth field whose
    correlation length is tens of mm; it carries most of the region's thickness range;
  * striping: the beads of one coat overlap unevenly, a ripple with the spray pitch as period
    across that coat's passes (a few um);
  * roughness: small-scale texture of the sprayed surface (1-2 um, a few mm).
``spray_field`` draws such a field (Gaussian random fields by random Fourier features) and
scales it affinely so that it spans the region's thickness range exactly.

``patch_field`` is the older model: a few patches of different build (Voronoi cells of random
seeds, levels drawn from the range) plus a gentle ripple. Real patches of different build
blend over about a spray fan's width; ``blend_mm`` sets that transition (0 gives hard steps,
which no 30 mm wide footprint can follow: the transition stays out of band).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from models.errors import ConfigError, check_range

_FEATURES = 256
"""Random Fourier features per Gaussian random field [-]."""
PATCH_BLEND_MM = 60.0
"""10-90 % width of the transition between two patches of different build [mm]: the edge of a
spray pass's deposit, about 2.5 sigma of a fan of 25 mm sigma. Steeper steps need a gauge grid
finer than 20 mm to be seen (episode.gauge_grid_mm) and a footprint narrower than 30 mm to be
followed."""


@dataclass(frozen=True)
class SprayModel:
    """Settings of the smooth as-sprayed field.

    Attributes:
        build_length_mm: Correlation length of the build differences [mm].
        pitch_mm: Spray-pass pitch, the period of the striping [mm].
        stripe_mm: Amplitude of the striping of one coat [mm].
        roughness_mm: Rms of the surface roughness [mm].
        roughness_length_mm: Correlation length of the roughness [mm].
        coats: Coats sprayed one over the other, each in its own pass direction.
    """

    build_length_mm: float = 50.0
    pitch_mm: float = 25.0
    stripe_mm: float = 0.003
    roughness_mm: float = 0.0015
    roughness_length_mm: float = 2.0
    coats: int = 3

    def __post_init__(self) -> None:
        check_range("spray.build_length_mm", self.build_length_mm, 5.0, 5000.0, "mm")
        check_range("spray.pitch_mm", self.pitch_mm, 2.0, 500.0, "mm")
        check_range("spray.stripe_mm", self.stripe_mm, 0.0, 0.1, "mm")
        check_range("spray.roughness_mm", self.roughness_mm, 0.0, 0.05, "mm")
        check_range("spray.roughness_length_mm", self.roughness_length_mm, 0.2, 50.0, "mm")
        check_range("spray.coats", self.coats, 1, 20)


def gaussian_field(uv_mm: np.ndarray, length_mm: float, rng: np.random.Generator) -> np.ndarray:
    """A unit-variance Gaussian random field with squared-exponential covariance, at points [-].

    Random Fourier features (Rahimi and Recht, 2007): ``sqrt(2/K) sum_k cos(w_k . x + b_k)``
    with ``w_k ~ N(0, I / length^2)``, ``b_k ~ U(0, 2 pi)``.

    Args:
        uv_mm: Points [mm], (M, d).
        length_mm: Correlation length [mm].
        rng: Random generator.

    Returns:
        Field values, (M,).
    """
    x = np.asarray(uv_mm, dtype=float)
    w = rng.normal(0.0, 1.0 / length_mm, size=(_FEATURES, x.shape[1]))
    b = rng.uniform(0.0, 2.0 * np.pi, _FEATURES)
    return np.sqrt(2.0 / _FEATURES) * np.cos(x @ w.T + b).sum(axis=1)


def _span(values: np.ndarray, thickness_mm: tuple[float, float]) -> np.ndarray:
    """Affine map of ``values`` onto exactly [low, high]."""
    lo, hi = thickness_mm
    ptp = float(np.ptp(values))
    if ptp <= 0.0:
        return np.full(values.shape, 0.5 * (lo + hi))
    return lo + (hi - lo) * (values - values.min()) / ptp


def _check_inputs(uv_mm, thickness_mm) -> np.ndarray:
    uv = np.asarray(uv_mm, dtype=float)
    if uv.ndim != 2 or uv.shape[0] == 0 or not np.all(np.isfinite(uv)):
        raise ConfigError(f"region points must be a finite (M, d) array with M >= 1, got shape {uv.shape}")
    lo, hi = thickness_mm
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= hi):
        raise ConfigError(f"thickness range {thickness_mm!r} must be finite with 0 < low <= high [mm]")
    return uv


def spray_field(
    uv_mm: np.ndarray,
    thickness_mm: tuple[float, float],
    rng: np.random.Generator,
    model: SprayModel | None = None,
) -> np.ndarray:
    """As-sprayed thickness at region points: build differences, striping and roughness.

    Args:
        uv_mm: Region points in surface coordinates [mm], (M, 2) (unrolled for a cabin section).
        thickness_mm: (low, high) the field spans [mm].
        rng: Random generator (the part's seed).
        model: Field settings; the defaults when None.

    Returns:
        Thickness per point [mm], (M,), min = low and max = high.
    """
    m = model or SprayModel()
    uv = _check_inputs(uv_mm, thickness_mm)
    build = _span(gaussian_field(uv, m.build_length_mm, rng), thickness_mm)
    stripes = np.zeros(len(uv))
    base = rng.uniform(0.0, np.pi)
    for c in range(m.coats):
        angle = base + np.pi * c / m.coats + rng.normal(0.0, 0.05)
        across = uv[:, :2] @ np.array([-np.sin(angle), np.cos(angle)])
        stripes += np.cos(2.0 * np.pi * across / m.pitch_mm + rng.uniform(0.0, 2.0 * np.pi))
    stripes *= m.stripe_mm / np.sqrt(m.coats)
    rough = m.roughness_mm * gaussian_field(uv, m.roughness_length_mm, rng)
    return _span(build + stripes + rough, thickness_mm)


def patch_field(
    uv_mm: np.ndarray,
    thickness_mm: tuple[float, float],
    rng: np.random.Generator,
    patches: int = 3,
    blend_mm: float = PATCH_BLEND_MM,
    ripple_mm: float = 0.006,
    ripple_length_mm: float = 60.0,
) -> np.ndarray:
    """As-sprayed thickness at region points: patches of different build, blended, gently rippled.

    The patches are the Voronoi cells of ``patches`` random points, at levels drawn uniformly
    from the range. Cell i's weight is a softmax of ``-|x - s_i|^2 / (2 h)``; between two seeds
    d apart that is a logistic step across their bisector of scale h / d, so h is set from the
    mean seed spacing for a 10-90 % transition of about ``blend_mm``.

    Args:
        uv_mm: Region points [mm], (M, d).
        thickness_mm: (low, high) range the levels are drawn from [mm].
        rng: Random generator.
        patches: Number of patches.
        blend_mm: 10-90 % width of the transition between patches [mm]; 0 for hard steps.
        ripple_mm: Amplitude of the smooth variation inside a patch [mm].
        ripple_length_mm: Wavelength of that variation [mm].

    Returns:
        Thickness per point [mm], (M,).
    """
    uv = _check_inputs(uv_mm, thickness_mm)
    n = int(check_range("patches", patches, 1, 50))
    check_range("patch_blend_mm", blend_mm, 0.0, 500.0, "mm")
    seeds = uv[rng.choice(len(uv), size=min(n, len(uv)), replace=False)]
    levels = rng.uniform(*thickness_mm, size=len(seeds))
    if blend_mm > 0.0 and len(seeds) > 1:
        spacing = float(np.mean(cKDTree(seeds).query(seeds, k=2)[0][:, 1]))
        h = blend_mm / 4.394 * spacing  # logistic 10-90 % width is 4.394 scales
        logits = -((uv[:, None, :] - seeds[None]) ** 2).sum(axis=2) / (2.0 * h)
        w = np.exp(logits - logits.max(axis=1, keepdims=True))
        level = (w @ levels) / w.sum(axis=1)
    else:
        level = levels[cKDTree(seeds).query(uv)[1]]
    phase = rng.uniform(0, 2 * np.pi, uv.shape[1])
    k = 2 * np.pi / ripple_length_mm
    ripple = ripple_mm * np.prod(np.sin(k * uv + phase), axis=1)
    return level + ripple


__all__ = ["PATCH_BLEND_MM", "SprayModel", "gaussian_field", "patch_field", "spray_field"]
