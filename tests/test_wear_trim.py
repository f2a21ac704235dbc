"""Paper-wear trim of the spindle along a pass, and the raster phases that cancel the ripple."""

import numpy as np
import pytest

from cell.episode_plan import raster_phases
from cell.wear_trim import spindle_trim
from controllers.raster import RasterConfig, plan_zone
from controllers.timing import TimedPath
from models.cabin import cabin_mesh
from models.catalogue import default_catalogue
from models.sandpaper import SandpaperState, capability_along
from models.zone_pass import ZonePassModel


def _pass(duration_s=400.0, dt=0.01):
    """A timed pass: 20 lines with 2 s off contact between them."""
    t = np.arange(0.0, duration_s, dt)
    contact = (t % 20.0) < 18.0
    n = len(t)
    return TimedPath(
        t,
        np.zeros((n, 6)),
        np.zeros((n, 6)),
        contact,
        np.zeros(n, int),
        np.where(contact, 2.0, 0.0),
        np.zeros(n),
        contact.astype(float),
    )


@pytest.fixture(scope="module")
def tr48():
    cat = default_catalogue()
    return cat.sandpaper(240), cat.coating("TR-48"), cat.preston_k("TR-48", 240), cat.pressure_exponent("TR-48", 240)


@pytest.mark.parametrize("rpm", [300.0, 600.0])
def test_trim_holds_the_removal_rate_the_paper_model_predicts(tr48, rpm):
    paper, coating, k, a = tr48
    tp = _pass()
    state = SandpaperState(240, 60.0, 2.0, 0.0)
    zm = ZonePassModel(12.0)
    # k = 0: no removed volume, so no loading; the test's capability below is then the trim's
    scale = spindle_trim(tp, (65.0, rpm, 2.0), state, paper, coating, 0.0, a, zm, 25.0)
    loaded = spindle_trim(tp, (65.0, rpm, 2.0), state, paper, coating, k, a, zm, 25.0)
    on = tp.force_scale > 0.5
    assert np.all(scale[~on] == 1.0)
    assert rpm * scale.max() <= 600.0 + 1e-9
    # predicted capability along the trimmed pass, with the work the trimmed speed does
    dt = np.where(on, 0.01, 0.0)
    omega = rpm * scale * 2 * np.pi / 60
    work = 0.5 * 65.0 * omega * 25.0 * dt * 1e-6
    cap = capability_along(paper, coating, state, dt, work, np.zeros_like(dt))
    assert cap[on][-1] < 0.95 * cap[on][0]  # the paper dulls markedly over the pass
    rate = (cap * scale)[on]  # removal rate is linear in the spindle speed
    assert rate.std() / rate.mean() < 0.01
    on_first = np.flatnonzero(on)[0]
    assert loaded[on_first] < scale[on_first]  # clogging by the predicted removal dulls it further
    if rpm == 600.0:  # no headroom above: trimmed down to what the last line can do at the top speed
        assert scale[on][-1] == pytest.approx(1.0, abs=0.01) and scale[on][0] < 0.97
    else:  # the pass mean is kept
        assert np.mean(scale[on]) == pytest.approx(1.0, abs=0.02)


def test_raster_phases_stay_within_half_a_spacing_and_shift_the_lines():
    assert raster_phases(1) == [0.0]
    assert raster_phases(2) == [-0.25, 0.25]
    assert np.allclose(np.diff(raster_phases(4)), 0.25) and max(map(abs, raster_phases(4))) < 0.5
    mesh = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=20_000)
    v = mesh.vertices
    zv = np.flatnonzero((v[:, 0] >= -90) & (v[:, 0] <= -20) & (v[:, 1] >= -80) & (v[:, 1] <= 40))
    a, b = (plan_zone(mesh, 0, zv, RasterConfig(phase=p)) for p in (-0.25, 0.25))
    oa, ob = (np.array([ln.offset_mm for ln in p.lines]) for p in (a, b))
    assert len(oa) == len(ob)
    assert np.allclose(ob - oa, 0.5 * a.spacing_mm)
