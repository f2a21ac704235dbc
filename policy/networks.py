"""Actor, critic and optimizing-function networks of the paper's Table 3 (128-64 ReLU MLPs).

Actor output. The paper's actor ends in a "Softmax function" over the action-space dimension.
For three independent continuous process parameters (F, Rs, Ms) a softmax would tie them to a
simplex (the three outputs would sum to one), so the default output is an element-wise
``tanh`` that bounds each mean in the normalised action box; the literal reading is one flag
away: ``output="softmax"`` maps the softmax probabilities p to means ``2 p - 1``. The means
reach a little beyond the box (``mean_reach`` = 1.1, the env clips), since a tanh reaches its
bound only at infinity and the approach passes of a thick zone want the full force, speed and
slowest feed (a policy held at 0.97 of each lost 5-10 % of every such pass's depth).
The critic ends in one linear unit, as in Table 3.

Policy head (``head``). ``"gaussian"`` is a diagonal Gaussian about the actor's mean.
``"mixture"`` (the default) is a discrete choice between ``components`` (2) Gaussians, each
with its own mean, and state-dependent weights: the action is the pair (k, a), log pi(k, a |
s) = log w_k(s) + log N(a; mu_k(s), sigma_k). A zone's next pass is either one that finishes
it or one that stages it for a precise last pass, and which one is right flips at an
allowance that depends on the zone; a unimodal Gaussian trained under its own noise blurs
that edge and hedges between the two, a discrete head can hold both and pick one. Acting
deterministically takes the most probable component's mean. The standard deviation
(``std``) is a learned parameter per component (``"param"``) or an output of the actor
(``"state"``, the default), so that the policy can explore wide where a pass is cheap and
narrow on the finishing pass, where a few per cent of depth decide over-grinding.

Input features (``features="allowance"``, the default). The pass that finishes a zone has to
remove the measured allowance R = Ha - H less a margin, so the action is set by the ratio
R / Ma, which a ReLU MLP of the normalised observation can only approximate piecewise over a
decade of allowances (0.05-2 mm) and rates. The networks therefore also see log(R / 0.1 mm)
and log(Ma/M0), and on the gauge's state log((R + low) / 0.1 mm), the lowest point's
allowance, and the log of the filtered rate, all computed from the observation alone (the
env's public normalisers), so that the needed removal power is nearly linear in the inputs. ``features="raw"`` feeds the
observation only (Table 3 literally).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import nn

from models.errors import ConfigError
from policy.env import ZoneEnvConfig
from policy.zone_state import GAUGE_FEATURES, OFFSET0_MM

RATE_COLUMN = GAUGE_FEATURES.index("rate/M0")
"""Column of the filtered removal rate in a gauge observation."""

OUTPUTS = ("tanh", "softmax")
"""Allowed actor output activations (see the module docstring)."""
FEATURES = ("allowance", "raw")
"""Allowed network input features (see the module docstring)."""
HEADS = ("mixture", "gaussian")
"""Allowed policy heads (see the module docstring)."""
STDS = ("state", "param")
"""Allowed standard-deviation parametrisations (see the module docstring)."""
H0_MM = ZoneEnvConfig.h0_mm
"""Normaliser of the target in the observation [mm] (the zone MDP's default)."""
HA0_MM = ZoneEnvConfig.ha0_mm
"""Normaliser of the measured thickness in the observation [mm] (the zone MDP's default)."""
LOG_STD_RANGE = (-7.0, 1.0)
"""Bounds of a state-dependent log standard deviation [log normalised action]."""


def feature_dim(obs_dim: int, features: str) -> int:
    """Network input width for ``features`` (see ``obs_features``)."""
    if features not in FEATURES:
        raise ConfigError(f"features {features!r} is unknown; known: {', '.join(FEATURES)}")
    if features == "raw":
        return obs_dim
    return obs_dim + (4 if obs_dim > RATE_COLUMN else 2)


def obs_features(obs: torch.Tensor, features: str) -> torch.Tensor:
    """Network inputs from observations (policy.zone_state), shape (B, feature_dim).

    ``allowance`` appends log(R / 0.1 mm), R = Ha - H the measured allowance [mm] (floored at
    1 um), log(Ma/M0) (floored at 1e-3) and, for a gauge observation, log((R + low) / 0.1 mm)
    with low the lowest point's offset (floored at 1 um) and log(rate/M0) of the filtered rate;
    ``raw`` returns ``obs`` unchanged.
    """
    if features == "raw":
        return obs
    allowance = obs[..., 1:2] * HA0_MM - obs[..., 0:1] * H0_MM
    cols = [obs, torch.log(torch.clamp(allowance, min=1e-3) / 0.1), torch.log(torch.clamp(obs[..., 2:3], min=1e-3))]
    if obs.shape[-1] > RATE_COLUMN:
        lowest = allowance + obs[..., 3:4] * OFFSET0_MM
        rate = obs[..., RATE_COLUMN : RATE_COLUMN + 1]
        cols += [torch.log(torch.clamp(lowest, min=1e-3) / 0.1), torch.log(torch.clamp(rate, min=1e-3))]
    return torch.cat(cols, dim=-1)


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


def squash(z: torch.Tensor, output: str, reach: float = 1.0) -> torch.Tensor:
    """Map raw network outputs to normalised actions in [-reach, reach] by the chosen output layer."""
    if output == "tanh":
        return reach * torch.tanh(z)
    return reach * (2.0 * torch.softmax(z, dim=-1) - 1.0)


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


class Heads(NamedTuple):
    """The networks' outputs at a batch of states."""

    means: torch.Tensor
    """Component means in [-1, 1], shape (B, K, A)."""
    log_w: torch.Tensor
    """Log component weights, shape (B, K)."""
    log_std: torch.Tensor
    """Component log standard deviations, shape (B, K, A)."""
    value: torch.Tensor
    """Critic value V(s), shape (B,)."""


def draw(heads: Heads, generator: torch.Generator, guide: torch.Tensor | None = None, beta: float = 0.0):
    """Stored actions (B, A [+1]): a component k from the weights, then a Gaussian draw about its mean.

    With a ``guide`` action (B, A), each draw is centred on it instead with probability
    ``beta`` (PPO-BE's guided sampling). The component's index is appended as a last column
    when there is more than one.
    """
    means, log_w, log_std = heads.means, heads.log_w, heads.log_std
    rows = torch.arange(means.shape[0])
    k_count = means.shape[1]
    if k_count > 1:
        k = torch.multinomial(torch.exp(log_w), 1, generator=generator).squeeze(-1)
    else:
        k = torch.zeros(means.shape[0], dtype=torch.long)
    mu = means[rows, k]
    if guide is not None:
        pick = torch.rand(means.shape[0], 1, generator=generator) < beta
        mu = torch.where(pick, guide, mu)
    a = mu + torch.exp(log_std[rows, k]) * torch.randn(mu.shape, generator=generator)
    return torch.cat([a, k[:, None].to(a.dtype)], dim=-1) if k_count > 1 else a


class PolicyEval(NamedTuple):
    """What the policy says of a batch of (state, action) pairs."""

    log_prob: torch.Tensor
    """log pi(k, a | s), shape (B,)."""
    entropy: torch.Tensor
    """Entropy of the policy at s (component choice plus the Gaussians'), shape (B,)."""
    value: torch.Tensor
    """Critic value V(s), shape (B,)."""
    mean: torch.Tensor
    """Mean of the component that acted, shape (B, A)."""
    log_std: torch.Tensor
    """Its log standard deviation, shape (B, A)."""
    log_pk: torch.Tensor
    """log w_k(s) of the component that acted, shape (B,) (zero for one component)."""


def judge(h: Heads, actions: torch.Tensor) -> PolicyEval:
    """The ``PolicyEval`` of stored actions (B, A [+1]) under the policy whose outputs are ``h``."""
    act_dim, k_count = h.means.shape[2], h.means.shape[1]
    rows = torch.arange(h.means.shape[0])
    k = actions[:, act_dim].long() if k_count > 1 else torch.zeros(h.means.shape[0], dtype=torch.long)
    mean, ls, log_pk = h.means[rows, k], h.log_std[rows, k], h.log_w[rows, k]
    log_prob = log_pk + gaussian_log_prob(actions[:, :act_dim], mean, ls)
    h_gauss = (0.5 + 0.5 * math.log(2.0 * math.pi) + h.log_std).sum(-1)  # (B, K)
    w = torch.exp(h.log_w)
    entropy = -(w * h.log_w).sum(-1) + (w * h_gauss).sum(-1)
    return PolicyEval(log_prob, entropy, h.value, mean, ls, log_pk)


class ActorCritic(nn.Module):
    """Separate actor and critic networks (Table 3) with a Gaussian or mixture policy head.

    An action as the learners store it is (a, k): the normalised process parameters a (A
    columns) and, for a mixture, the index k of the component that drew it (one more column);
    the env receives a only.

    Args:
        obs_dim: State-space dimension (policy.zone_state).
        act_dim: Action-space dimension (3: F, Rs, Ms normalised).
        hidden: Hidden widths of both networks.
        output: Actor output activation, one of ``OUTPUTS``.
        log_std_init: Initial log standard deviation of the policy [normalised action].
        features: Input features, one of ``FEATURES``.
        head: Policy head, one of ``HEADS``.
        components: Gaussians of a mixture head.
        std: Standard-deviation parametrisation, one of ``STDS``.
        mean_reach: Largest |mean| of a component [normalised action] (module docstring).
        init_means: Initial means of the components (K, A) [normalised action]; spread
            evenly about 0 when None.
    """

    def __init__(
        self,
        obs_dim: int = 3,
        act_dim: int = 3,
        hidden: Sequence[int] = (128, 64),
        output: str = "tanh",
        log_std_init: float = -1.0,
        features: str = "allowance",
        head: str = "gaussian",
        components: int = 2,
        std: str = "param",
        mean_reach: float = 1.0,
        init_means=None,
    ) -> None:
        super().__init__()
        for kind, value, allowed in (("actor output", output, OUTPUTS), ("head", head, HEADS), ("std", std, STDS)):
            if value not in allowed:
                raise ConfigError(f"{kind} {value!r} is unknown; known: {', '.join(allowed)}")
        self.output, self.features, self.std_mode = output, features, std
        self.act_dim = int(act_dim)
        self.k = int(components) if head == "mixture" else 1
        if self.k < 1:
            raise ConfigError(f"components = {components!r} must be >= 1")
        self.action_width = self.act_dim + (1 if self.k > 1 else 0)
        self.log_std_init = float(log_std_init)
        self.mean_reach = float(mean_reach)
        in_dim = feature_dim(obs_dim, features)
        n_std = self.k * self.act_dim if std == "state" else 0
        self.n_out = self.k * self.act_dim + (self.k if self.k > 1 else 0) + n_std
        self.actor = mlp(in_dim, self.n_out, hidden, out_gain=0.01)
        if init_means is not None:  # components that start where they are meant to act
            mu = torch.as_tensor(init_means, dtype=torch.float32).reshape(self.k, self.act_dim)
            unit = torch.clamp(mu / self.mean_reach, -0.999, 0.999)
            raw = torch.atanh(unit) if output == "tanh" else unit  # softmax outputs: only a nudge
            with torch.no_grad():
                self.actor[-1].bias[: self.k * self.act_dim] = raw.reshape(-1)
        elif self.k > 1:  # spread the components' initial means so that they start apart
            with torch.no_grad():
                spread = torch.linspace(-0.3, 0.3, self.k).repeat_interleave(self.act_dim)
                self.actor[-1].bias[: self.k * self.act_dim] = spread
        shape = (self.k, self.act_dim)
        self.log_std = nn.Parameter(torch.full(shape, self.log_std_init)) if std == "param" else None
        self.critic = mlp(in_dim, 1, hidden, out_gain=1.0)

    def heads(self, obs: torch.Tensor) -> Heads:
        """Component means, log weights, log stds and the critic's value at ``obs``."""
        x = obs_features(obs, self.features)
        out = self.actor(x)
        lead = out.shape[:-1]
        ka = self.k * self.act_dim
        means = squash(out[..., :ka].reshape(*lead, self.k, self.act_dim), self.output, self.mean_reach)
        log_w = torch.log_softmax(out[..., ka : ka + self.k], dim=-1) if self.k > 1 else out.new_zeros(*lead, 1)
        if self.std_mode == "state":
            raw = out[..., ka + (self.k if self.k > 1 else 0) :].reshape(*lead, self.k, self.act_dim)
            log_std = torch.clamp(self.log_std_init + raw, *LOG_STD_RANGE)
        else:
            log_std = self.log_std.expand(*lead, self.k, self.act_dim)
        return Heads(means, log_w, log_std, self.critic(x).squeeze(-1))

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic action (B, A): the mean of the most probable component."""
        h = self.heads(obs)
        return h.means[torch.arange(h.means.shape[0]), torch.argmax(h.log_w, dim=-1)]

    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Stored actions (B, action_width) drawn from the policy (see ``draw``)."""
        return draw(self.heads(obs), generator)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """State value, shape (B,)."""
        return self.critic(obs_features(obs, self.features)).squeeze(-1)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor | None = None):
        """``Heads`` at ``obs``, or, given stored actions (B, action_width), their ``PolicyEval``.

        This is the form ``torch.func.functional_call`` uses, so both can be had with
        substituted (adapted) parameters.
        """
        h = self.heads(obs)
        return h if actions is None else judge(h, actions)

    def actor_parameters(self) -> list[nn.Parameter]:
        """Parameters updated by the actor optimiser (network and, if a parameter, the log std)."""
        return [*self.actor.parameters(), *([self.log_std] if self.log_std is not None else [])]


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
        self.act_dim = int(act_dim)
        self.reach = 1.0
        self.body = mlp(feature_dim(obs_dim, features), act_dim, hidden, out_gain=0.01)

    def start_from(self, model: ActorCritic) -> GuideNet:
        """Copy the actor's hidden layers, its first component's mean layer and its reach (O(phi) starts at it)."""
        self.reach = model.mean_reach
        with torch.no_grad():
            for mine, theirs in zip(self.body[:-1], model.actor[:-1]):
                mine.load_state_dict(theirs.state_dict())
            self.body[-1].weight.copy_(model.actor[-1].weight[: self.act_dim])
            self.body[-1].bias.copy_(model.actor[-1].bias[: self.act_dim])
        return self

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Guiding action O(phi)(s) in [-reach, reach], shape (B, A)."""
        return squash(self.body(obs_features(obs, self.features)), self.output, self.reach)
