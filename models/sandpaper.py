"""Sandpaper state across passes: break-in and grain wear with usage, and loading (clogging).

Capability (fraction of a fresh paper's cutting rate) = wear(t, W) * (1 - loading(V)):
    wear(t, W)  = (1 - b (1 - exp(-t / tau_b))) * exp(-c W / W_0)
        b: break-in loss (30-40 % for new paper, Ockajova et al., BioResources 11, 2016),
        tau_b: break-in time constant [s], t: usage time [s],
        W: abrasion work F * v_slide * t summed over contact [kJ], W_0: wear work of the grit,
        c: abrasiveness of the coating (TR-48 = 1).
    loading(V)  = L_max (1 - exp(-V / (V_0 s_g)))
        L_max: coating's loading tendency (15-70 % of the cutting rate, De Pellegrin et al.,
        Wear 266, 2009), V: removed volume since the paper was fitted [mm^3], V_0: coating's
        loading volume, s_g: grit's loading scale (finer paper clogs sooner).
Both are nonlinear and monotone: capability never rises with more usage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.catalogue import Coating, Sandpaper
from models.errors import check_range
from models.process import USAGE_RANGE_S


def wear_factor(paper: Sandpaper, coating: Coating, usage_s, work_kj):
    """Remaining cutting fraction from break-in and grain wear [-]; array-friendly."""
    t = np.asarray(usage_s, dtype=float)
    w = np.asarray(work_kj, dtype=float)
    breakin = 1.0 - paper.break_in_loss * (1.0 - np.exp(-t / paper.break_in_time_s))
    return breakin * np.exp(-coating.abrasiveness * w / paper.wear_work_kj)


def loading_fraction(paper: Sandpaper, coating: Coating, loaded_mm3):
    """Fraction of the cutting rate lost to clogging [-]; array-friendly."""
    v = np.asarray(loaded_mm3, dtype=float)
    return coating.loading_max * (1.0 - np.exp(-v / (coating.loading_volume_mm3 * paper.loading_scale)))


def capability(paper: Sandpaper, coating: Coating, usage_s, work_kj, loaded_mm3):
    """Cutting rate relative to a fresh paper [-]: wear * (1 - loading)."""
    return wear_factor(paper, coating, usage_s, work_kj) * (1.0 - loading_fraction(paper, coating, loaded_mm3))


TYPICAL_RATE_MM3_S = 1.5
"""Removal rate assumed for a paper's earlier use when only its usage time is known [mm^3/s]."""


def work_for_usage_kj(usage_s, force_n: float = 40.0, slide_mm_s: float = 800.0, friction: float = 0.6):
    """Abrasion work of a paper used ``usage_s`` at a typical load [kJ] (for task initial states)."""
    return np.asarray(usage_s, dtype=float) * friction * force_n * slide_mm_s * 1e-6


@dataclass(frozen=True)
class SandpaperState:
    """State of the fitted sandpaper, carried across passes and zones until it is changed.

    Attributes:
        grit: FEPA P grit of the fitted paper.
        usage_s: Contact time since it was fitted [s].
        work_kj: Abrasion work since it was fitted [kJ].
        loaded_mm3: Coating volume removed since it was fitted [mm^3].
    """

    grit: int
    usage_s: float = 0.0
    work_kj: float = 0.0
    loaded_mm3: float = 0.0

    def __post_init__(self) -> None:
        check_range("sandpaper.usage_s", self.usage_s, *USAGE_RANGE_S, "s")
        check_range("sandpaper.work_kj", self.work_kj, 0.0, 1e5, "kJ")
        check_range("sandpaper.loaded_mm3", self.loaded_mm3, 0.0, 1e8, "mm^3")

    @classmethod
    def used(cls, grit: int, usage_s: float) -> SandpaperState:
        """A paper of ``grit`` that has already run ``usage_s`` at a typical load and rate."""
        return cls(grit, usage_s, float(work_for_usage_kj(usage_s)), float(usage_s) * TYPICAL_RATE_MM3_S)

    def capability(self, paper: Sandpaper, coating: Coating) -> float:
        """Cutting rate relative to fresh paper on ``coating`` [-]."""
        return float(capability(paper, coating, self.usage_s, self.work_kj, self.loaded_mm3))

    def advance(self, contact_s: float, work_kj: float, removed_mm3: float) -> SandpaperState:
        """State after ``contact_s`` [s] more contact, ``work_kj`` [kJ] and ``removed_mm3`` [mm^3]."""
        return SandpaperState(
            self.grit,
            self.usage_s + float(contact_s),
            self.work_kj + float(work_kj),
            self.loaded_mm3 + float(removed_mm3),
        )


def capability_along(
    paper: Sandpaper,
    coating: Coating,
    state: SandpaperState,
    dt_s: np.ndarray,
    work_kj: np.ndarray,
    volume_mm3: np.ndarray,
) -> np.ndarray:
    """Capability the paper is predicted to have at each sample of a planned pass [-].

    Args:
        paper: Catalogue entry of the fitted paper.
        coating: Catalogue entry of the coating.
        state: The paper's state at the pass start.
        dt_s: Contact time of each sample (0 off contact) [s], (N,).
        work_kj: Abrasion work of each sample [kJ], (N,).
        volume_mm3: Coating volume removed in each sample [mm^3], (N,).

    Returns:
        Capability at the start of every sample, (N,).
    """
    before = [np.concatenate([[0.0], np.cumsum(x)[:-1]]) for x in (dt_s, work_kj, volume_mm3)]
    return capability(
        paper, coating, state.usage_s + before[0], state.work_kj + before[1], state.loaded_mm3 + before[2]
    )
