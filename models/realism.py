"""The realism floor (DESIGN.md): the process variation every decision maker is trained and tested against.

The zone MDP (policy.env), the task sets (policy.tasks), the episode config (cell.episode_config)
and the controllers' filters (models.rate_filter, models.point_filter, policy.model_based) read
these defaults from here, so that a decision maker trained on the MDP meets the same variation
in the cell. Each can still be set per episode or per MDP config.
"""

from __future__ import annotations

PASS_CV = 0.08
"""Coefficient of variation of one pass's removal about its expectation [-]: the spread of
the removal factor from pass to pass (force ripple, paper lot, temperature) that no gauge
reading before the pass can predict."""
K_FACTOR_RANGE = (0.7, 1.3)
"""Range of a task's hidden removal factor on the catalogue's Preston coefficient [-]: the
coat's and the paper lot's departure from the catalogue, drawn once per task or episode."""
WEAR_FACTOR_RANGE = (0.8, 1.25)
"""Range of a task's hidden factor on the paper's wear and loading rates [-]: how much faster or
slower than the catalogue's paper model its paper lot dulls, drawn once per task."""
GAUGE_SIGMA_MM = 0.005
"""Standard deviation of one thickness reading of the gauge [mm]."""
POINT_SPREAD_MM = 0.004
"""Standard deviation of the as-sprayed thickness between one zone's gauge points in the zone
MDP [mm] (the cell's coats have their own, from models.spray)."""
POINT_CV = 0.01
"""Extra removal variation of one gauge point within a pass, beyond the pass's own [-]."""
REFERENCE_COATING = "TR-48"
"""Coating of the MDP's removal-rate normaliser M0 (a fresh paper at the reference point)."""
REFERENCE_GRIT = 320
"""Grit of the MDP's removal-rate normaliser M0."""

__all__ = [
    "GAUGE_SIGMA_MM",
    "K_FACTOR_RANGE",
    "PASS_CV",
    "POINT_CV",
    "POINT_SPREAD_MM",
    "REFERENCE_COATING",
    "REFERENCE_GRIT",
    "WEAR_FACTOR_RANGE",
]
