"""The decision maker's view of a cell zone: the same state as the zone MDP, built by the same code.

A decision maker is written against the batched zone env (policy.env). In the cell it is bound,
per coated region, to a context with the env's public fields, one env per zone of the region (its task list with
catalogue facts only, config, Ma normaliser), and fed observations built exactly as the MDP
builds them: by ``policy.zone_state.ZoneState`` from the zone's gauge readings after every
pass (the per-point filter of each point's offset from the zone mean, models.point_filter,
and the rate filter, models.rate_filter), the removal rate Ma (starting at the catalogue
nominal of the fitted paper, updated from the measured removal of each pass by
policy.zone_dynamics.update_rate) and the paper's usage.
``ZoneView`` carries one zone's state through its passes; a pass whose feed is shaped along the
lines (position-resolved dwell) hands its planned per-point removal, relative to the pass's
mean depth, to ``ZoneView.after_pass``; a uniform pass hands nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cell.episode_config import RegionSpec
from models.catalogue import Catalogue, default_catalogue
from models.sandpaper import SandpaperState
from models.zone_pass import ZonePassModel
from policy.decision import load_decision_maker
from policy.env import default_config, rate_normaliser
from policy.shield import ShieldedPolicy
from policy.tasks import Task
from policy.zone_dynamics import REFERENCE_ACTION, update_rate
from policy.zone_state import ZoneState, fold_offsets

LEARNED_OFFSET_BOUND = 2.5
"""Largest point offset a learned decision maker is shown, in O0 (policy.zone_state: 25 um).

The zone MDP it was trained on holds its zones' lowest and highest offsets within 2.5 O0 at
the 99.9th percentile (model-based passes on the 24 training tasks, 64 zones each: -3.1 to 3.2
at the extremes). The cell's zones hold up to 2:1 in excess, offsets of 100 um and more on
their first passes, which the position-resolved feed takes off in proportion. A policy that
has never met such offsets extrapolates: the shipped MAML-PPO-BE chose its weakest passes and
ran out of passes. ``LearnedView`` folds what lies beyond the bound into the zone mean
(``policy.zone_state.fold_offsets``), which keeps the lowest point's margin to target; the
model-based controller reads the offsets as they are."""


@dataclass
class ZoneContext:
    """What a decision maker may read about a zone, shaped like a one-zone BatchedZoneEnv."""

    tasks: list
    config: object
    m0: float
    num_envs: int = 1
    catalogue: Catalogue | None = None
    """The catalogue the tasks' coatings and grits come from (the shipped one when None)."""


def region_task(r: RegionSpec) -> Task:
    """The decision maker's view of a region: catalogue facts only (hidden factors at 1)."""
    return Task(r.name, r.coating, r.target_mm, r.grit, 0.0, r.thickness_mm)


class ZoneView:
    """The state of one zone as its passes go by: the decision maker's observations, Ma included.

    Args:
        bridge: The bridge (catalogue, zone model, normalisers).
        region: The zone's region.
        readings: The zone's first gauge readings [mm], (P,).
        state: A one-zone ``ZoneState`` of P points.
        ma: The removal rate Ma the zone starts from [mm/pass at the reference process].
    """

    def __init__(self, bridge: DecisionBridge, region: RegionSpec, readings, state: ZoneState, ma: float) -> None:
        self.bridge, self.region, self.state = bridge, region, state
        self.ma = float(ma)
        """The paper's observed removal rate Ma [mm/pass at the reference process]."""
        state.start(np.asarray(readings, dtype=float)[None], [self.ma])

    def observe(self, usage_s: float) -> np.ndarray:
        """The observation (1, obs_dim) float32 with the fitted paper used ``usage_s`` [s]."""
        return self.state.observe([self.region.target_mm], [self.ma], [usage_s])

    def after_pass(self, readings, process, paper_before, paper_after, planned=None, share: float = 1.0) -> float:
        """Take the readings after a pass (P,) [mm]; update Ma; returns the measured removal [mm].

        Args:
            readings: Gauge readings after the pass [mm].
            process: The pass's (F [N], Rs [rpm], Ms [mm/s]).
            paper_before: The paper as the pass began.
            paper_after: The paper as it ended.
            planned: The pass's planned removal at each gauge point relative to its mean depth
                (P,) [-]; None for a uniform feed.
            share: The removal planned at the zone's points relative to the uniform pass of
                ``process`` [-]: a shaped feed and the neighbours' passes over its edges give
                the zone more or less than its own uniform pass would; the rate is read per
                uniform pass.
        """
        b, r = self.bridge, self.region
        share = max(float(share), 1e-6)
        ratio = b.predicted_depth(r, 1.0, process) * share
        delta = np.log(b.nominal_rate(r, paper_after) / b.nominal_rate(r, paper_before))
        p = None if planned is None else np.asarray(planned, dtype=float)[None]
        removed = float(self.state.after_pass(np.asarray(readings, dtype=float)[None], [ratio], [delta], p)[0])
        self.ma = b.updated_rate(r, self.ma, removed / share, process)
        return removed

    def new_paper(self, paper) -> None:
        """A new paper is fitted: Ma and the rate filter start again at its nominal rate."""
        self.ma = self.bridge.nominal_rate(self.region, paper)
        self.state.restart_rate([self.ma])


class LearnedView:
    """A learned decision maker as the cell uses it: its observations held within its training's offsets.

    Acts and observes through ``fold_offsets`` at ``LEARNED_OFFSET_BOUND``; everything else is
    the decision maker's own. A ``paper`` observation has no offsets and passes unchanged.
    """

    def __init__(self, dm, ha0_mm: float):
        self.dm, self.ha0_mm = dm, float(ha0_mm)

    def _fold(self, obs):
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[1] == 3:
            return obs
        return fold_offsets(obs, LEARNED_OFFSET_BOUND, self.ha0_mm)

    def act(self, obs, info=None):
        """The decision maker's actions for the folded observations."""
        return self.dm.act(self._fold(obs), info)

    def observe(self, actions, next_obs, terminated, truncated, info) -> None:
        """Hand the step on, its next and final observations folded alike."""
        info = dict(info or {})
        if "final_obs" in info:
            info["final_obs"] = self._fold(info["final_obs"])
        self.dm.observe(actions, self._fold(next_obs), terminated, truncated, info)

    def __getattr__(self, name):
        if name == "dm":  # not set yet (a copy or unpickling): no recursion through self.dm
            raise AttributeError(name)
        return getattr(self.dm, name)


class DecisionBridge:
    """Decision makers per region, and the observation and rate bookkeeping of the cell."""

    def __init__(
        self,
        spec: str,
        zone_model: ZonePassModel,
        gauge_sigma_mm: float,
        obs: str | None = None,
        catalogue: Catalogue | None = None,
    ):
        """Set up.

        Args:
            spec: ``"model-based"``, ``"maml-ppo-be"`` (the shipped checkpoint) or a checkpoint
                path, either with ``+shield`` (policy.decision.load_decision_maker).
            zone_model: Zone pass model on the cell's raster spacing.
            gauge_sigma_mm: Gauge noise the cell has [mm].
            obs: Observation mode; the decision maker's own (a learner's ``obs``) when None.
            catalogue: The episode's catalogue (EpisodeConfig.loaded_catalogue); the shipped
                one when None. Ma's normaliser stays on the shipped reference (policy.env).
        """
        self.spec = spec
        self.zone_model = zone_model
        self._obs = obs
        self.env_cfg = default_config(line_spacing_mm=zone_model.line_spacing_mm, gauge_sigma_mm=gauge_sigma_mm)
        self.m0 = rate_normaliser(zone_model)
        self.catalogue = catalogue or default_catalogue()
        self._makers: dict[str, object] = {}
        self._config: dict[str, object] = {}

    def maker(self, region: RegionSpec, zones: int = 1, n_points: int | None = None):
        """The region's decision maker, loaded and bound on first use to a batch of ``zones`` zones.

        The zones of a region are ground in rounds, one pass each, so one decision maker acts
        on all of them at once (env i is zone i of the region): a controller's memory of the
        task (same coating, grit and paper) is shared by the region's zones. ``n_points`` is
        the fewest gauge points of those zones (the controller's noise of a zone's mean).
        """
        key = (region.name, int(zones))
        if key not in self._makers:
            dm = load_decision_maker(self.spec)
            obs = self._obs or getattr(getattr(dm, "cfg", None), "obs", None) or self.env_cfg.obs
            cfg = replace(self.env_cfg, obs=obs, n_points=int(n_points or self.env_cfg.n_points))
            dm.bind(ZoneContext([region_task(region)], cfg, self.m0, int(zones), self.catalogue))
            if isinstance(dm, ShieldedPolicy):  # the shield's controller reads the offsets as they are
                dm.learned = LearnedView(dm.learned, cfg.ha0_mm)
            elif self.spec != "model-based":
                dm = LearnedView(dm, cfg.ha0_mm)
            self._makers[key], self._config[key] = dm, cfg
        return self._makers[key]

    def bound(self) -> list:
        """The decision makers bound so far, one per region batch, in the order they were bound."""
        return list(self._makers.values())

    def start_zone(
        self, region: RegionSpec, readings, paper: SandpaperState | None = None, ma=None, zones: int = 1
    ) -> ZoneView:
        """Begin a zone from its first gauge readings (P,) [mm]; binds the region's decision maker.

        Args:
            region: The zone's region.
            readings: Its first gauge readings [mm].
            paper: The fitted paper; Ma starts at its catalogue nominal.
            ma: Or the rate Ma to start from [mm/pass at the reference process].
            zones: The zones of the region's batch that the zone belongs to (``maker``).
        """
        readings = np.asarray(readings, dtype=float).ravel()
        self.maker(region, zones, readings.size)
        cfg = self._config[(region.name, int(zones))]
        ma = self.nominal_rate(region, paper) if ma is None else ma
        return ZoneView(self, region, readings, ZoneState(1, readings.size, cfg.state_config(), self.m0), ma)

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

    def observation(self, region: RegionSpec, readings, ma: float, usage_s: float = 0.0) -> np.ndarray:
        """The observation (1, obs_dim) of a zone seen once, before its first pass.

        Args:
            region: The zone's region.
            readings: Its gauge readings (P,) [mm], or only their mean (a scalar; the gauge's
                columns then read as a zone whose points all lie at the mean).
            ma: Removal rate Ma [mm/pass at the reference process] (the fitted paper's nominal).
            usage_s: The fitted paper's usage [s].
        """
        r = np.asarray(readings, dtype=float).ravel()
        return self.start_zone(region, np.repeat(r, 2) if r.size == 1 else r, ma=ma).observe(usage_s)
