"""MAML meta-gradients on a toy quadratic task family against the analytic update."""

import torch

from policy.maml_ppo_be import meta_gradient

ALPHA, DELTA = 0.1, 0.5
CENTRES = [torch.tensor([1.0, -2.0]), torch.tensor([3.0, 0.5]), torch.tensor([-1.0, 4.0])]


def quadratic_tasks():
    # L_i(theta) = 0.5 |theta - c_i|^2, the same for D_train and D_test.
    def loss(c):
        return lambda p: 0.5 * torch.sum((p["w"] - c) ** 2)

    return [(loss(c), loss(c)) for c in CENTRES]


def test_first_order_maml_step_matches_the_analytic_update():
    phi = {"w": torch.tensor([0.5, 1.0], requires_grad=True)}
    grads, _ = meta_gradient(phi, quadratic_tasks(), ALPHA, inner_steps=1, second_order=False)
    new_phi = phi["w"].detach() - DELTA * grads["w"]
    # theta_i = phi - alpha (phi - c_i); first-order gradient: mean_i (theta_i - c_i)
    c_bar = torch.stack(CENTRES).mean(0)
    expected = phi["w"].detach() - DELTA * (1 - ALPHA) * (phi["w"].detach() - c_bar)
    torch.testing.assert_close(new_phi, expected)


def test_second_order_maml_gradient_carries_the_inner_jacobian():
    phi = {"w": torch.tensor([0.5, 1.0], requires_grad=True)}
    c_bar = torch.stack(CENTRES).mean(0)
    for steps in (1, 3):
        grads, _ = meta_gradient(phi, quadratic_tasks(), ALPHA, inner_steps=steps, second_order=True)
        # theta_N - c = (1 - alpha)^N (phi - c); d theta_N / d phi = (1 - alpha)^N
        expected = (1 - ALPHA) ** (2 * steps) * (phi["w"].detach() - c_bar)
        torch.testing.assert_close(grads["w"], expected)
    fo, _ = meta_gradient(phi, quadratic_tasks(), ALPHA, inner_steps=3, second_order=False)
    torch.testing.assert_close(fo["w"], (1 - ALPHA) ** 3 * (phi["w"].detach() - c_bar))


def test_meta_gradient_leaves_phi_unchanged():
    phi = {"w": torch.tensor([0.5, 1.0], requires_grad=True)}
    meta_gradient(phi, quadratic_tasks(), ALPHA, inner_steps=2, second_order=False)
    torch.testing.assert_close(phi["w"].detach(), torch.tensor([0.5, 1.0]))
