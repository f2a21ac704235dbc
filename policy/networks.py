"""Actor, critic and optimizing-function networks of the paper's Table 3 (128-64 ReLU MLPs).

The paper's actor ends in a "Softmax function" over the action-space dimension. For three
independent continuous process parameters (F, Rs, Ms) a softmax would tie them to a simplex
(the three outputs would sum to one), so the default output is an element-wise ``tanh`` that
bounds each mean in the normalised action box [-1, 1]; a Gaussian with a state-independent,
learned standard deviation around that mean is the stochastic policy PPO needs. The literal
reading is one flag away: ``output="softmax"`` maps the softmax probabilities p to means
``2 p - 1``. The critic ends in one linear unit, as in Table 3.

Input features (``features="allowance"``, the default). The pass that finishes a zone has to
remove the measured allowance R = Ha - H less a small aim, so the action is set by the ratio
R / Ma, which a ReLU MLP of (H/H0, Ha/Ha0, Ma/M0) can only approximate piecewise over a
decade of allowances (0.05-2 mm) and rates. The networks therefore also see log(R / 0.1 mm)
and log(Ma/M0), computed from the observation alone (H0, Ha0: the env's public normalisers),
so that the needed removal power is nearly linear in the inputs. ``features="raw"`` feeds the
three observations only (Table 3 literally).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from models.errors import ConfigError
from policy.env import ZoneEnvConfig

OUTPUTS = ("tanh", "softmax")
"""Allowed actor output activations (see the module docstring)."""
FEATURES = ("allowance", "raw")
"""Allowed network input features (see the module docstring)."""
H0_MM = ZoneEnvConfig.h0_mm
"""Normaliser of the target in the observation [mm] (the zone MDP's default)."""
HA0_MM = ZoneEnvConfig.ha0_mm
"""Normaliser of the measured thickness in the observation [mm] (the zone MDP's default)."""


def feature_dim(obs_dim: int, features: str) -> int:
    """Network input width for ``features`` (see ``obs_features``)."""
    if features not in FEATURES:
        raise ConfigError(f"features {features!r} is unknown; known: {', '.join(FEATURES)}")
    return obs_dim + 2 if features == "allowance" else obs_dim


def obs_features(obs: torch.Tensor, features: str) -> torch.Tensor:
    """Network inputs from observations (H/H0, Ha/Ha0, Ma/M0), shape (B, feature_dim).

    ``allowance`` appends log(R / 0.1 mm), R = Ha - H the measured allowance [mm] (floored at
    1 um), and log(Ma/M0) (floored at 1e-3); ``raw`` returns ``obs`` unchanged.
    """
    if features == "raw":
        return obs
    allowance = obs[..., 1:2] * HA0_MM - obs[..., 0:1] * H0_MM
    log_r = torch.log(torch.clamp(allowance, min=1e-3) / 0.1)
    log_m = torch.log(torch.clamp(obs[..., 2:3], min=1e-3))
    return torch.cat([obs, log_r, log_m], dim=-1)


def mlp(in_dim: int, out_dim: int, hidden: Sequence[int], out_gain: float = 1.0) -> nn.Sequential:
    """Build a ReLU multilayer perceptron with orthogonal initialisation (as SB3 does).

    Args:
        in_dim: Input width.
        out_dim: Output width.
        hidden: Hidden layer widths, e.g. ``(128, 64)`` of Table 3.
        out_gain: Orthogonal gain of the last layer (small for policy heads).

    Returns:
        The network; the last layer is linear.
    """
    layers: list[nn.Module] = []
    width = in_dim
    for h in hidden:
        lin = nn.Linear(width, int(h))
        nn.init.orthogonal_(lin.weight, math.sqrt(2.0))
        nn.init.zeros_(lin.bias)
        layers += [lin, nn.ReLU()]
        width = int(h)
    last = nn.Linear(width, out_dim)
    nn.init.orthogonal_(last.weight, out_gain)
    nn.init.zeros_(last.bias)
    layers.append(last)
    return nn.Sequential(*layers)


def squash(z: torch.Tensor, output: str) -> torch.Tensor:
    """Map raw network outputs to normalised actions in [-1, 1] by the chosen output layer."""
    if output == "tanh":
        return torch.tanh(z)
    return 2.0 * torch.softmax(z, dim=-1) - 1.0


def gaussian_log_prob(actions: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor):
    """Log density of a diagonal Gaussian, summed over the action dimensions.

    Args:
        actions: Actions, shape (B, A).
        mean: Means, shape (B, A).
        log_std: Log standard deviations, shape (A,) or (B, A).

    Returns:
        Log densities, shape (B,).
    """
    z = (actions - mean) * torch.exp(-log_std)
    return (-0.5 * z.pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)


class ActorCritic(nn.Module):
    """Separate actor and critic networks (Table 3) with a Gaussian policy head.

    Args:
        obs_dim: State-space dimension (3: H/H0, Ha/Ha0, Ma/M0).
        act_dim: Action-space dimension (3: F, Rs, Ms normalised).
        hidden: Hidden widths of both networks.
        output: Actor output activation, one of ``OUTPUTS``.
        log_std_init: Initial log standard deviation of the policy [normalised action].
        features: Input features, one of ``FEATURES``.
    """

    def __init__(
        self,
        obs_dim: int = 3,
        act_dim: int = 3,
        hidden: Sequence[int] = (128, 64),
        output: str = "tanh",
        log_std_init: float = -1.0,
        features: str = "allowance",
    ) -> None:
        super().__init__()
        if output not in OUTPUTS:
            raise ConfigError(f"actor output {output!r} is unknown; known: {', '.join(OUTPUTS)}")
        self.output = output
        self.features = features
        in_dim = feature_dim(obs_dim, features)
        self.actor = mlp(in_dim, act_dim, hidden, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))
        self.critic = mlp(in_dim, 1, hidden, out_gain=1.0)

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        """Policy mean in [-1, 1], shape (B, A)."""
        return squash(self.actor(obs_features(obs, self.features)), self.output)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """State value, shape (B,)."""
        return self.critic(obs_features(obs, self.features)).squeeze(-1)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor):
        """Evaluate actions under the policy (the form ``torch.func.functional_call`` uses).

        Args:
            obs: Observations, shape (B, obs_dim).
            actions: Unclipped sampled actions, shape (B, act_dim).

        Returns:
            ``(log_prob (B,), entropy (B,), value (B,), mean (B, A), log_std (A,))``.
        """
        mean = self.mean(obs)
        log_prob = gaussian_log_prob(actions, mean, self.log_std)
        entropy = (0.5 + 0.5 * math.log(2.0 * math.pi) + self.log_std).sum().expand(obs.shape[0])
        return log_prob, entropy, self.value(obs), mean, self.log_std

    def actor_parameters(self) -> list[nn.Parameter]:
        """Parameters updated by the actor optimiser (network and log std)."""
        return [*self.actor.parameters(), self.log_std]


class GuideNet(nn.Module):
    """The optimizing function O(phi) of Eq. 4: a deterministic state-to-action regressor.

    It has the actor's shape (Table 3) and its bounded output, and is fitted by mean squared
    error to the actions of the better-experience pool.

    Args:
        obs_dim: State-space dimension.
        act_dim: Action-space dimension.
        hidden: Hidden widths.
        output: Output activation, one of ``OUTPUTS``.
        features: Input features, one of ``FEATURES`` (the actor's).
    """

    def __init__(
        self,
        obs_dim: int = 3,
        act_dim: int = 3,
        hidden: Sequence[int] = (128, 64),
        output: str = "tanh",
        features: str = "allowance",
    ) -> None:
        super().__init__()
        self.output = output
        self.features = features
        self.body = mlp(feature_dim(obs_dim, features), act_dim, hidden, out_gain=0.01)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Guiding action O(phi)(s) in [-1, 1], shape (B, A)."""
        return squash(self.body(obs_features(obs, self.features)), self.output)
