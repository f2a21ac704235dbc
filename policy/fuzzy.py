"""Mamdani fuzzy logic controller (FLC) of the paper's comparison, built with scikit-fuzzy.

Inputs: the remaining allowance R = Ha - H as the gauge measures it [mm] and the removal rate
Ma the cell has observed [mm per pass at the reference parameters]. Outputs: contact force F
[N], spindle speed Rs [rpm] and feed Ms [mm/s]. Inference is Mamdani's: min for AND, clipping
implication and centroid defuzzification, evaluated on arrays of zones at once; rules that
fire the same output term accumulate by bounded sum min(1, a + b) instead of scikit-fuzzy's
default max, because with max two neighbouring rules of one consequent dip to half strength
between their terms and the output then falls where the allowance grows. Input terms form
Ruspini partitions (neighbouring memberships sum to one); output terms are whole symmetric
triangles (their universe extends one term beyond the range, the crisp value is clipped to
it), so a clipped term keeps its centroid at its peak. Each rule fires one intensity level
0..4 for all three outputs: level i is the i-th of five evenly spaced terms of F and Rs (15 ->
65 N, 100 -> 600 rpm) and of Ms from fast to slow (10 -> 2 mm/s), so the per-pass removal
grows with the level (about 0.07x, 0.4x, 1x, 2.5x and 8x the removal at the reference
parameters). The rule base is an engineer's: remove roughly half of what is left, less when
the paper cuts well, a fine pass near the band, and full intensity whenever a worn or loaded
paper hardly cuts. The allowance terms peak at <= 0.06, 0.12, 0.25, 0.5 and >= 1.0 mm, the
rate terms at <= 0.005, 0.015, 0.035 and >= 0.07 mm per pass (``ALLOWANCE_TERMS``,
``RATE_TERMS``); the levels fired (``RULE_TABLE``):

    allowance \\ rate   very low   low   med   high
    very small             3        2     1     1
    small                  4        3     2     1
    medium                 4        4     3     2
    large                  4        4     4     3
    very large             4        4     4     4

The controller has no aim inside the band and no memory; its only adaptation is through the
observed rate Ma (which the env updates after each pass), as the paper's static FLC.
"""

from __future__ import annotations

import warnings

import numpy as np
import skfuzzy as fuzz
from skfuzzy import control as ctrl

from models.errors import ConfigError
from models.zone_pass import ZonePassModel
from policy.zone_dynamics import HIGH, LOW, REFERENCE_ACTION, process_to_action

ALLOWANCE_TERMS = {
    "very small": ("trap", (0.0, 0.0, 0.06, 0.12)),
    "small": ("tri", (0.06, 0.12, 0.25)),
    "medium": ("tri", (0.12, 0.25, 0.5)),
    "large": ("tri", (0.25, 0.5, 1.0)),
    "very large": ("trap", (0.5, 1.0, 2.5, 2.5)),
}
"""Membership functions of the remaining allowance [mm]."""
RATE_TERMS = {
    "very low": ("trap", (0.0, 0.0, 0.005, 0.015)),
    "low": ("tri", (0.005, 0.015, 0.035)),
    "med": ("tri", (0.015, 0.035, 0.07)),
    "high": ("trap", (0.035, 0.07, 0.12, 0.12)),
}
"""Membership functions of the observed removal rate [mm per pass at the reference point]."""
RULE_TABLE = {
    "very small": (3, 2, 1, 1),
    "small": (4, 3, 2, 1),
    "medium": (4, 4, 3, 2),
    "large": (4, 4, 4, 3),
    "very large": (4, 4, 4, 4),
}
"""Intensity level 0..4 fired by (allowance term, rate term very low / low / med / high)."""
ALLOWANCE_MAX_MM = 2.5
RATE_MAX_MM = 0.12


def rules_text() -> str:
    """The rule base as one ``IF ... THEN ...`` line per rule (for the report)."""
    names = ("F", "Rs", "Ms")
    lines = []
    for a_term, levels in RULE_TABLE.items():
        for r_term, level in zip(RATE_TERMS, levels):
            outs = [
                f"{n} is {_level_value(k, level):g} {u}" for k, (n, u) in enumerate(zip(names, ("N", "rpm", "mm/s")))
            ]
            lines.append(f"IF allowance is {a_term} AND rate is {r_term} THEN level {level}: {', '.join(outs)}")
    return "\n".join(lines)


def _level_value(k: int, level: int) -> float:
    """Peak of output k's level term: F and Rs rise with the level, Ms falls."""
    frac = level / 4.0 if k < 2 else 1.0 - level / 4.0
    return float(LOW[k] + frac * (HIGH[k] - LOW[k]))


def _membership(universe: np.ndarray, kind: str, params: tuple) -> np.ndarray:
    return fuzz.trapmf(universe, list(params)) if kind == "trap" else fuzz.trimf(universe, list(params))


def build_system() -> ctrl.ControlSystem:
    """The Mamdani control system of the module docstring."""
    allowance = ctrl.Antecedent(np.linspace(0.0, ALLOWANCE_MAX_MM, 251), "allowance")
    rate = ctrl.Antecedent(np.linspace(0.0, RATE_MAX_MM, 121), "rate")
    for var, terms in ((allowance, ALLOWANCE_TERMS), (rate, RATE_TERMS)):
        for name, (kind, params) in terms.items():
            var[name] = _membership(var.universe, kind, params)
    outs = []
    for k, label in enumerate(("force", "spindle", "feed")):
        width = (HIGH[k] - LOW[k]) / 4.0
        var = ctrl.Consequent(np.linspace(LOW[k] - width, HIGH[k] + width, 241), label)
        for level in sorted({lv for row in RULE_TABLE.values() for lv in row}):  # fired terms only
            c = _level_value(k, level)
            var[f"l{level}"] = fuzz.trimf(var.universe, [c - width, c, c + width])
        outs.append(var)
    rules = []
    for a_term, levels in RULE_TABLE.items():
        for r_term, level in zip(RATE_TERMS, levels):
            rules.append(ctrl.Rule(allowance[a_term] & rate[r_term], tuple(v[f"l{level}"] for v in outs)))
    for var in outs:
        var.accumulation_method = _bounded_sum
    return ctrl.ControlSystem(rules)


def _bounded_sum(*cuts):
    """Accumulation of the cuts of one output term by several rules: min(1, sum)."""
    total = cuts[0]
    for cut in cuts[1:]:
        total = np.minimum(total + cut, 1.0)
    return total


class FuzzyController:
    """The FLC as a DecisionMaker (policy.decision): static rules, no learning."""

    name = "flc"
    aim_mm: float | None = None

    def __init__(self) -> None:
        self._sim = None
        self.h0, self.ha0, self.m0 = 1.0, 2.0, None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_sim"] = None  # rebuilt on demand; copies and pickles stay small
        return state

    def bind(self, env) -> None:
        """Read the observation normalisers of a batched zone env."""
        self.h0, self.ha0 = float(env.config.h0_mm), float(env.config.ha0_mm)
        self.m0 = float(env.m0)

    def process(self, allowance_mm, rate_mm) -> np.ndarray:
        """Crisp (F [N], Rs [rpm], Ms [mm/s]) for arrays of allowance [mm] and rate [mm/pass], shape (N, 3)."""
        if self._sim is None:
            self._sim = ctrl.ControlSystemSimulation(build_system(), cache=False)
        a = np.clip(np.atleast_1d(np.asarray(allowance_mm, dtype=float)), 0.0, ALLOWANCE_MAX_MM)
        r = np.clip(np.atleast_1d(np.asarray(rate_mm, dtype=float)), 0.0, RATE_MAX_MM)
        a, r = np.broadcast_arrays(a, r)
        self._sim.input["allowance"] = a.copy()
        self._sim.input["rate"] = r.copy()
        with warnings.catch_warnings():  # np.maximum(a, b, out) inside scikit-fuzzy 0.5; and every
            warnings.simplefilter("ignore", DeprecationWarning)  # input is replaced, so a new shape is fine
            warnings.filterwarnings("ignore", "Input array is shape", UserWarning)
            self._sim.compute()
        out = [
            np.broadcast_to(np.asarray(self._sim.output[k], dtype=float), a.shape) for k in ("force", "spindle", "feed")
        ]
        return np.clip(np.stack(out, axis=-1), LOW, HIGH)

    def act(self, obs, info=None) -> np.ndarray:
        """Normalised actions (N, 3) for observations (N, 3) of (H/H0, Ha/Ha0, Ma/M0)."""
        if self.m0 is None:
            raise ConfigError("fuzzy controller is not bound to an env; call bind(env) first")
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        allowance = obs[:, 1] * self.ha0 - obs[:, 0] * self.h0
        return np.clip(process_to_action(self.process(allowance, obs[:, 2] * self.m0)), -1.0, 1.0).astype(np.float32)

    def observe(self, actions, next_obs, terminated, truncated, info) -> None:
        """Static rules: nothing to update."""

    def adapt(self, env, max_samples: int | None = 50, steps: int | None = None) -> dict:
        """Static rules: no adaptation beyond the observed rate; binds to ``env``."""
        self.bind(env)
        return {"samples": 0}


def planned_removal(
    controller: FuzzyController, allowance_mm, rate_mm, exponent: float = 0.8, line_spacing_mm: float = 12.0
) -> np.ndarray:
    """Removal per pass the FLC plans [mm]: rate * D(F, Rs, Ms) / D(reference) (models.zone_pass).

    Args:
        controller: The controller.
        allowance_mm: Remaining allowances [mm], shape (N,).
        rate_mm: Observed removal rates [mm per pass at the reference point], shape (N,) or scalar.
        exponent: Pressure exponent of the coating and grit [-].
        line_spacing_mm: Raster line spacing [mm] (the zone MDP's default).

    Returns:
        Planned removal per pass [mm], shape (N,).
    """
    proc = controller.process(allowance_mm, rate_mm)
    model = ZonePassModel(line_spacing_mm)
    d = model.depth_mm(1.0, proc[:, 0], proc[:, 1], proc[:, 2], exponent)
    ref = model.depth_mm(1.0, *REFERENCE_ACTION, exponent)
    return np.broadcast_to(np.asarray(rate_mm, dtype=float), d.shape) * d / ref
