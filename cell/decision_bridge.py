"""The decision maker's view of a cell zone: the same (H, Ha, Ma) observation as the zone MDP.

A decision maker is written against the batched zone env (policy.env). In the cell it is bound,
per coated region, to a one-zone context with the env's public fields (its task list with
catalogue facts only, config, Ma normaliser), and fed observations built exactly as the MDP
builds them: Ma starts at the catalogue nominal of the fitted paper and is updated from the
measured removal of each pass (policy.zone_dynamics.update_rate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cell.episode_config import RegionSpec
from models.catalogue import default_catalogue
from models.sandpaper import SandpaperState
from models.zone_pass import ZonePassModel
from policy.decision import load_decision_maker
from policy.env import default_config, rate_normaliser
from policy.tasks import Task
from policy.zone_dynamics import REFERENCE_ACTION, update_rate


@dataclass
class ZoneContext:
    """What a decision maker may read about a zone, shaped like a one-zone BatchedZoneEnv."""

    tasks: list
    config: object
    m0: float
    num_envs: int = 1


def region_task(r: RegionSpec) -> Task:
    """The decision maker's view of a region: catalogue facts only (hidden factors at 1)."""
    return Task(r.name, r.coating, r.target_mm, r.grit, 0.0, r.thickness_mm)


class DecisionBridge:
    """Decision makers per region, and the observation and rate bookkeeping of the cell."""

    def __init__(self, spec: str, zone_model: ZonePassModel, gauge_sigma_mm: float):
        """Set up.

        Args:
            spec: ``"model-based"`` or a checkpoint path (policy.decision.load_decision_maker).
            zone_model: Zone pass model on the cell's raster spacing.
            gauge_sigma_mm: Gauge noise the cell has [mm].
        """
        self.spec = spec
        self.zone_model = zone_model
        self.env_cfg = default_config(line_spacing_mm=zone_model.line_spacing_mm, gauge_sigma_mm=gauge_sigma_mm)
        self.m0 = rate_normaliser(zone_model)
        self.catalogue = default_catalogue()
        self._makers: dict[str, object] = {}

    def maker(self, region: RegionSpec, zones: int = 1):
        """The region's decision maker, loaded and bound on first use to a batch of ``zones`` zones.

        The zones of a region are ground in rounds, one pass each, so one decision maker acts
        on all of them at once (env i is zone i of the region): a controller's memory of the
        task (same coating, grit and paper) is shared by the region's zones.
        """
        key = (region.name, int(zones))
        if key not in self._makers:
            dm = load_decision_maker(self.spec)
            dm.bind(ZoneContext([region_task(region)], self.env_cfg, self.m0, num_envs=int(zones)))
            self._makers[key] = dm
        return self._makers[key]

    def _unit_depth(self, region: RegionSpec, process) -> float:
        a = self.catalogue.pressure_exponent(region.coating, region.grit)
        return float(np.asarray(self.zone_model.depth_mm(1.0, *np.asarray(process, dtype=float), a)).ravel()[0])

    def nominal_rate(self, region: RegionSpec, paper: SandpaperState) -> float:
        """Ma the cell expects of the fitted paper from the catalogue [mm/pass at the reference point]."""
        cat = self.catalogue
        cap = paper.capability(cat.sandpaper(region.grit), cat.coating(region.coating))
        return cat.preston_k(region.coating, region.grit) * cap * self._unit_depth(region, REFERENCE_ACTION)

    def predicted_depth(self, region: RegionSpec, ma: float, process) -> float:
        """Zone depth of a pass with ``process`` = (F, Rs, Ms) at the running rate estimate ``ma`` [mm]."""
        return ma * self._unit_depth(region, process) / self._unit_depth(region, REFERENCE_ACTION)

    def expected_depth(self, region: RegionSpec, paper: SandpaperState, process) -> float:
        """Nominal zone depth of a pass with ``process`` = (F, Rs, Ms) on the fitted paper [mm]."""
        ma = self.nominal_rate(region, paper)
        return ma * self._unit_depth(region, process) / self._unit_depth(region, REFERENCE_ACTION)

    def updated_rate(self, region: RegionSpec, ma: float, removed_mm: float, process) -> float:
        """Ma after a pass that removed ``removed_mm`` (measured) with ``process``."""
        d_ref = self._unit_depth(region, REFERENCE_ACTION)
        return float(update_rate(ma, removed_mm, self._unit_depth(region, process), d_ref, self.env_cfg.ma_smoothing))

    def observation(self, region: RegionSpec, measured_mm, ma) -> np.ndarray:
        """(H/H0, Ha/Ha0, Ma/M0) of a region's zones, (N, 3) float32 (N = 1 for scalars)."""
        c = self.env_cfg
        ha = np.atleast_1d(np.asarray(measured_mm, dtype=float))
        m = np.broadcast_to(np.asarray(ma, dtype=float), ha.shape)
        h = np.full(ha.shape, region.target_mm / c.h0_mm)
        return np.column_stack([h, ha / c.ha0_mm, m / self.m0]).astype(np.float32)
