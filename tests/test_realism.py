"""The realism floor is defined once (models.realism) and every layer reads it from there."""

import dataclasses

from cell.episode_config import load_episode_config
from models import realism
from models.catalogue import default_catalogue
from models.point_filter import PointFilterConfig
from models.rate_filter import RateFilterConfig
from models.zone_pass import ZonePassModel
from policy.env import default_config, rate_normaliser
from policy.model_based import ModelBasedConfig
from policy.tasks import training_tasks


def test_the_mdp_the_episode_and_the_controllers_default_to_the_one_realism_floor():
    env = default_config()
    assert (env.pass_cv, env.gauge_sigma_mm, env.point_spread_mm, env.point_cv) == (
        realism.PASS_CV,
        realism.GAUGE_SIGMA_MM,
        realism.POINT_SPREAD_MM,
        realism.POINT_CV,
    )
    ep = load_episode_config(None)
    assert (ep.pass_cv, ep.gauge_sigma_mm, tuple(ep.k_factor_range)) == (
        realism.PASS_CV,
        realism.GAUGE_SIGMA_MM,
        realism.K_FACTOR_RANGE,
    )
    assert RateFilterConfig().pass_cv == realism.PASS_CV
    assert (PointFilterConfig().gauge_sigma_mm, PointFilterConfig().point_cv) == (
        realism.GAUGE_SIGMA_MM,
        realism.POINT_CV,
    )
    mb = {f.name: f.default for f in dataclasses.fields(ModelBasedConfig)}
    assert (mb["pass_cv"], mb["point_cv"]) == (realism.PASS_CV, realism.POINT_CV)
    lo, hi = realism.K_FACTOR_RANGE
    assert all(lo <= t.k_factor <= hi for t in training_tasks(0))
    wlo, whi = realism.WEAR_FACTOR_RANGE
    assert all(wlo <= t.wear_factor <= whi for t in training_tasks(0))


def test_the_rate_normaliser_reads_the_reference_coating_and_grit_from_the_catalogue():
    model = ZonePassModel(12.0)
    cat = default_catalogue()
    k = cat.preston_k(realism.REFERENCE_COATING, realism.REFERENCE_GRIT)
    assert rate_normaliser(model) > 0.0
    doubled = type("Doubled", (), {"preston_k": lambda self, c, g: 2 * k, "pressure_exponent": cat.pressure_exponent})()
    assert rate_normaliser(model, doubled) == 2 * rate_normaliser(model)
