"""PPO-BE's guided ratio (Eq. 5) and its reduction to PPO at beta = 0."""

import dataclasses

import pytest
import torch

from models.errors import ConfigError
from policy.buffers import Batch
from policy.ppo import PPOConfig, make_ppo
from policy.ppo_be import PPOBEConfig, make_ppo_be


def make_batch(learner, n: int = 32) -> Batch:
    g = torch.Generator().manual_seed(3)
    obs = torch.rand(n, learner.obs_dim, generator=g) + 0.2
    actions = learner.model.sample(obs, g).detach()
    return Batch(
        obs,
        actions,
        torch.randn(n, generator=g) - 2.0,
        torch.randn(n, generator=g),
        torch.randn(n, generator=g),
        torch.randn(n, generator=g),
    )


def shared_config(cls, **kw):
    base = dataclasses.asdict(PPOConfig(vf_clip_reduce="min"))
    return cls(**base, **kw) if cls is PPOBEConfig else cls(**base)


@pytest.mark.parametrize("mode", ["mixture", "mean_shift", "behaviour"])
def test_ppo_be_loss_with_beta_zero_equals_ppo_loss(mode):
    ppo = make_ppo(shared_config(PPOConfig), seed=7)
    be = make_ppo_be(shared_config(PPOBEConfig, beta=0.0, guide_mode=mode), seed=7)
    be.model.load_state_dict(ppo.model.state_dict())
    batch = make_batch(ppo)
    loss_ppo, _ = ppo.loss(batch)
    loss_be, _ = be.loss(batch)
    assert torch.equal(loss_ppo, loss_be)
    grads_ppo = torch.autograd.grad(loss_ppo, list(ppo.model.parameters()))
    grads_be = torch.autograd.grad(loss_be, list(be.model.parameters()))
    assert all(torch.equal(a, b) for a, b in zip(grads_ppo, grads_be))


@pytest.mark.parametrize("mode", ["mixture", "mean_shift"])
def test_ppo_be_loss_with_beta_positive_differs_from_ppo_loss(mode):
    ppo = make_ppo(shared_config(PPOConfig), seed=7)
    be = make_ppo_be(shared_config(PPOBEConfig, beta=0.2, guide_mode=mode), seed=7)
    be.model.load_state_dict(ppo.model.state_dict())
    with torch.no_grad():
        for p in be.loss_fn.guide.parameters():
            p.add_(0.5)
    batch = make_batch(ppo)
    assert not torch.allclose(ppo.loss(batch)[0], be.loss(batch)[0])


@pytest.mark.parametrize("head", ["gaussian", "mixture"])
def test_mixture_ratio_matches_eq5_by_hand(head):
    be = make_ppo_be(PPOBEConfig(beta=0.2, head=head), seed=1)
    batch = make_batch(be, 4)
    ev = be.model(batch.obs, batch.actions)
    pi = torch.exp(ev.log_prob - ev.log_pk)  # the process parameters' density under the acting component
    std = torch.exp(ev.log_std)
    o_phi = be.loss_fn.guide(batch.obs).detach()
    p_o = torch.exp(torch.distributions.Normal(o_phi, std).log_prob(batch.actions[:, :3]).sum(-1))
    expected = torch.exp(ev.log_pk) * (pi + 0.2 * (p_o - pi)) / torch.exp(batch.log_probs)
    got = torch.exp(be.loss_fn.ratio_log_prob(ev, batch) - batch.log_probs)
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=0)


def test_ppo_be_refuses_beta_of_one():
    with pytest.raises(ConfigError, match=r"beta = 1.0 is out of range; allowed \[0, 1\)"):
        make_ppo_be(PPOBEConfig(beta=1.0))


def test_behaviour_mode_samples_the_guided_mixture_and_its_ratio_starts_at_one():
    be = make_ppo_be(PPOBEConfig(beta=0.2, guide_mode="behaviour", head="gaussian", std="param"), seed=2)
    with torch.no_grad():
        be.loss_fn.guide.body[-1].bias.fill_(0.8)  # guide far from the policy mean (about 0)
    obs = torch.rand(2000, be.obs_dim) + 0.2
    actions, log_probs, values = be.policy_step(obs)
    with torch.no_grad():
        expected = 0.8 * be.model.mean(obs).mean(0) + 0.2 * be.loss_fn.guide(obs).mean(0)
    torch.testing.assert_close(actions.mean(0), expected, atol=0.03, rtol=0)
    batch = Batch(obs, actions, log_probs, values, torch.zeros(2000), torch.zeros(2000))
    ev = be.model(batch.obs, batch.actions)
    ratio = torch.exp(be.loss_fn.ratio_log_prob(ev, batch) - batch.log_probs)
    torch.testing.assert_close(ratio, torch.ones(2000), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("obs_dim", [3, 6, 11])
def test_guide_takes_the_learners_observation_and_action_widths(obs_dim):
    """O(phi) starts as a copy of the actor's mean for any observation width, not only the zone MDP's."""
    learner = make_ppo_be(PPOBEConfig(head="gaussian"), seed=0, obs_dim=obs_dim, act_dim=3)
    obs = torch.rand(4, obs_dim) + 0.5
    assert torch.allclose(learner.loss_fn.guide(obs), learner.model.mean(obs))
