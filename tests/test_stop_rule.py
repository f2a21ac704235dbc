"""The cell's stop rule on a zone's gauge readings, one function for the cell and the zone MDP."""

import numpy as np
import pytest

import cell.episode
import policy.env
from models.errors import ConfigError
from models.stop_rule import zone_end

BAND, GUARD = 0.05, 0.01


def ends(*readings_um: list[float], rule: str = "all_points", guard: float = GUARD) -> list[str]:
    """How each zone of ``readings_um`` (reading - target per point [um]) ends: its kind or 'on'."""
    end = zone_end(np.array(readings_um) / 1000, BAND, guard, rule)
    assert np.all(end.in_band.astype(int) + end.over + end.held <= 1)  # at most one kind per zone
    return ["in band" if b else "over" if o else "held" if h else "on" for b, o, h in zip(*end)]


def test_every_reading_in_band_clear_of_the_guard_or_the_lowest_within_it_ends_in_band():
    assert ends([12, 25, 40], [3, 20, 48], [11, 30, 41]) == ["in band", "in band", "on"]
    assert ends([11, 30, 41], guard=0.0) == ["in band"]  # no guard: the band itself


def test_a_reading_below_the_target_is_over_ground_whatever_the_others():
    assert ends([-0.1, 20, 30], [-5, 60, 80]) == ["over", "over"]


def test_the_lowest_near_the_target_with_another_above_the_band_is_held():
    assert ends([9, 30, 55], [10, 30, 55], [2, 51, 70]) == ["held", "on", "held"]
    assert ends([9, 30, 55], guard=0.0) == ["on"]  # no guard: no hold, grind until a reading is below


def test_the_paper_rule_judges_the_mean_and_never_holds():
    assert ends([-20, 30, 50], [-20, 0, 10], [40, 60, 80], rule="mean") == ["in band", "over", "on"]
    with pytest.raises(ConfigError, match="stop_rule = 'points'; allowed: all_points, mean"):
        zone_end(np.zeros(3), BAND, GUARD, "points")


def test_one_zone_gives_scalars_and_the_cell_and_the_mdp_share_the_rule():
    end = zone_end(np.array([0.005, 0.03, 0.06]), BAND, GUARD)
    assert end.held.shape == () and bool(end.done) and bool(end.held)
    assert cell.episode.zone_end is policy.env.zone_end is zone_end
