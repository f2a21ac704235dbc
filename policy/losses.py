"""Loss pieces shared by the on-policy learners: functional evaluation, PPO terms, SGD steps."""

from __future__ import annotations

import torch
from torch.func import functional_call

from policy.networks import ActorCritic, Heads, PolicyEval


def sgd_steps(loss_fn, params: dict, steps: int, lr: float, create_graph: bool, max_norm=None):
    """Plain SGD ``theta <- theta - lr grad L(theta)`` for ``steps`` steps (Eqs. 10-11).

    Args:
        loss_fn: Maps a parameter dict to a scalar loss tensor.
        params: Parameter tensors by name (requiring grad).
        steps: Number of steps.
        lr: Step size alpha.
        create_graph: Keep the graph so the result is differentiable w.r.t. ``params``
            (second-order MAML); otherwise the result is detached leaves.
        max_norm: If given, each step's gradient is scaled to at most this norm, separately
            for the critic (names starting ``critic``) and the rest, as the outer optimiser does.

    Returns:
        ``(params after the steps, last loss value)``.
    """
    last = float("nan")
    names = list(params)
    for _ in range(steps):
        loss = loss_fn(params)
        grads = torch.autograd.grad(loss, [params[k] for k in names], create_graph=create_graph, allow_unused=True)
        if max_norm is not None:
            grads = _clip_groups(names, list(grads), max_norm)
        params = {k: params[k] - lr * g if g is not None else params[k] for k, g in zip(names, grads)}
        if not create_graph:
            params = {k: v.detach().requires_grad_(True) for k, v in params.items()}
        last = loss.item()
    return params, last


def _clip_groups(names: list[str], grads: list, max_norm: float) -> list:
    """Scale critic and non-critic gradients each to at most ``max_norm`` (differentiably)."""
    out = list(grads)
    for critic in (True, False):
        idx = [i for i, k in enumerate(names) if k.startswith("critic") == critic and grads[i] is not None]
        if not idx:
            continue
        norm = torch.sqrt(sum((grads[i] ** 2).sum() for i in idx))
        scale = torch.clamp(max_norm / (norm + 1e-12), max=1.0)
        for i in idx:
            out[i] = grads[i] * scale
    return out


def evaluate(model: ActorCritic, obs, actions=None, params: dict | None = None) -> PolicyEval | Heads:
    """``model(obs, actions)``, or with ``params`` substituted via ``functional_call``.

    Returns the ``PolicyEval`` of ``actions``, or the ``Heads`` at ``obs`` when they are None.
    """
    if params is None:
        return model(obs, actions)
    return functional_call(model, params, (obs, actions))


def normalised(adv: torch.Tensor, on: bool) -> torch.Tensor:
    """Advantages scaled to zero mean and unit std over the batch when ``on`` (as SB3 and CleanRL)."""
    if on and adv.numel() > 1:
        return (adv - adv.mean()) / (adv.std() + 1e-8)
    return adv


def clipped_surrogate(log_ratio: torch.Tensor, adv: torch.Tensor, eps: float) -> torch.Tensor:
    """Negative mean of Eq. 1 / Eq. 6: ``-min(r A, clip(r, 1-eps, 1+eps) A)``."""
    ratio = torch.exp(log_ratio)
    return -torch.min(ratio * adv, torch.clamp(ratio, 1.0 - eps, 1.0 + eps) * adv).mean()


def value_loss(values, old_values, returns, eps: float, clip: bool, reduce: str) -> torch.Tensor:
    """Mean squared critic error, clipped per Eq. 8 and combined per Eq. 9 / PPO2."""
    err = (values - returns) ** 2
    if not clip:
        return err.mean()
    v_clip = old_values + torch.clamp(values - old_values, -eps, eps)
    err_clip = (v_clip - returns) ** 2
    both = torch.max(err, err_clip) if reduce == "max" else torch.min(err, err_clip)
    return both.mean()


def approx_kl(log_ratio: torch.Tensor) -> float:
    """The k3 estimate of KL(old || new) from log ratios (Schulman's), for logging."""
    with torch.no_grad():
        return float(((torch.exp(log_ratio) - 1) - log_ratio).mean())
