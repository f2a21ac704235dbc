"""Sandpaper wear and loading."""

import numpy as np
import pytest

from models.catalogue import default_catalogue
from models.errors import ConfigError
from models.sandpaper import SandpaperState, capability, loading_fraction, wear_factor


@pytest.mark.parametrize("coating", ["TR-52", "TR-48", "TR-42A", "TR-42D"])
@pytest.mark.parametrize("grit", [180, 320, 800])
def test_wear_and_loading_are_monotone_in_usage(coating, grit):
    cat = default_catalogue()
    c, p = cat.coating(coating), cat.sandpaper(grit)
    t = np.linspace(0, 600, 200)
    w = wear_factor(p, c, t, t * 0.02)
    load = loading_fraction(p, c, t * 3.0)
    cap = capability(p, c, t, t * 0.02, t * 3.0)
    assert np.all(np.diff(w) < 0) and np.all(np.diff(load) > 0) and np.all(np.diff(cap) < 0)
    assert 0.0 < cap[-1] < cap[0] == 1.0


def test_break_in_costs_thirty_to_forty_percent_of_initial_cutting():
    cat = default_catalogue()
    for grit, p in cat.sandpapers.items():
        after = wear_factor(p, cat.coating("TR-48"), 10 * p.break_in_time_s, 0.0)
        assert 0.6 <= after <= 0.7 + 1e-3, grit


def test_tr52_loads_the_paper_most():
    cat = default_catalogue()
    p = cat.sandpaper(320)
    lost = {n: float(loading_fraction(p, c, 3000.0)) for n, c in cat.coatings.items()}
    assert max(lost, key=lost.get) == "TR-52"


def test_state_advances_and_refuses_negative_usage():
    s = SandpaperState(320).advance(10.0, 0.5, 100.0)
    assert (s.usage_s, s.work_kj, s.loaded_mm3) == (10.0, 0.5, 100.0)
    with pytest.raises(ConfigError, match=r"sandpaper.usage_s = -1.0 s is out of range; allowed \[0, 3600\] s"):
        SandpaperState(320, usage_s=-1.0)
