"""The loss against a hand computation in numpy (K = 2, H = 2), and the KL schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tridentnet.model.loss import LossConfig, gaussian_log_prob, tridentnet_loss


def np_log_normal(y, mu, sx, sy, rho):
    cov = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
    d = np.asarray(y) - np.asarray(mu)
    return -math.log(2 * math.pi) - 0.5 * math.log(np.linalg.det(cov)) - 0.5 * d @ np.linalg.solve(cov, d)


def test_gaussian_log_prob_matches_matrix_formula():
    got = gaussian_log_prob(
        torch.tensor([1.0, -2.0]), torch.tensor([0.5, -1.0]), torch.tensor([0.7, 1.3]), torch.tensor(-0.6)
    )
    assert got.item() == pytest.approx(np_log_normal([1, -2], [0.5, -1], 0.7, 1.3, -0.6), rel=1e-6)


def test_loss_equals_hand_computation():
    y = np.array([[[1.0, 0.0], [2.0, 0.5]]])  # (B=1, H=2, 2)
    mu = np.array([[[[0.8, 0.1], [1.9, 0.2]], [[1.0, -0.5], [2.5, -1.0]]]])  # (1, K=2, H, 2)
    sig = np.array([[[[0.5, 0.4], [0.6, 0.7]], [[1.0, 1.0], [1.2, 0.9]]]])
    rho = np.array([[[0.3, -0.2], [0.0, 0.5]]])
    prior = np.array([[0.4, -0.4]])
    post = np.array([[1.0, -1.0]])
    # by hand
    q = np.exp(post[0]) / np.exp(post[0]).sum()
    p = np.exp(prior[0]) / np.exp(prior[0]).sum()
    ll = np.array(
        [[np_log_normal(y[0, t], mu[0, k, t], *sig[0, k, t], rho[0, k, t]) for t in range(2)] for k in range(2)]
    )
    nll = -(q * ll.mean(1)).sum()
    kl = (q * np.log(q / p)).sum()
    mi = 0.0  # one sample: the batch-mean posterior is q itself, H(q̄) − H(q) = 0
    best = int(np.argmax(prior[0]))  # mode 0
    mse = ((mu[0, best] - y[0]) ** 2).sum(-1).mean()
    beta, w_mse = 0.7, 2.0
    expected = nll + beta * kl + w_mse * mse - 0.5 * mi
    out = {
        "modes_xy": torch.tensor(mu),
        "modes_sigma": torch.tensor(sig),
        "modes_rho": torch.tensor(rho),
        "prior_logits": torch.tensor(prior),
        "posterior_logits": torch.tensor(post),
    }
    cfg = LossConfig(free_bits=0.0, mi_weight=0.5, mse_weight=w_mse, kl_weight=beta)
    total, terms = tridentnet_loss(out, torch.tensor(y), cfg, kl_weight=beta)
    assert total.item() == pytest.approx(expected, rel=1e-9)
    assert terms["nll"].item() == pytest.approx(nll, rel=1e-9)
    assert terms["kl"].item() == pytest.approx(kl, rel=1e-9)
    assert terms["mse"].item() == pytest.approx(mse, rel=1e-9)
    # posterior mode picker: mode 0 also here (post favours 0); force mode 1 by flipping the posterior
    out["posterior_logits"] = torch.tensor([[-1.0, 1.0]])
    _, terms = tridentnet_loss(out, torch.tensor(y), LossConfig(mse_mode="posterior"), 1.0)
    assert terms["mse"].item() == pytest.approx(((mu[0, 1] - y[0]) ** 2).sum(-1).mean(), rel=1e-9)


def test_mutual_information_two_samples_by_hand():
    q_logits = torch.tensor([[2.0, 0.0], [0.0, 2.0]])
    q = torch.softmax(q_logits, -1).numpy()
    qbar = q.mean(0)
    mi = -(qbar * np.log(qbar)).sum() + (q * np.log(q)).sum(-1).mean()
    out = {
        "modes_xy": torch.zeros(2, 2, 1, 2),
        "modes_sigma": torch.ones(2, 2, 1, 2),
        "modes_rho": torch.zeros(2, 2, 1),
        "prior_logits": torch.zeros(2, 2),
        "posterior_logits": q_logits,
    }
    _, terms = tridentnet_loss(out, torch.zeros(2, 1, 2), LossConfig(), 1.0)
    assert terms["mi"].item() == pytest.approx(mi, rel=1e-6)
    assert terms["modes_used"].item() == pytest.approx(2.0, rel=1e-6)  # q̄ uniform over 2 modes


def test_free_bits_floor_and_kl_annealing():
    cfg = LossConfig(kl_weight=2.0, kl_anneal_steps=100, free_bits=0.5)
    assert cfg.kl_weight_at(0) == 0.0 and cfg.kl_weight_at(50) == 1.0 and cfg.kl_weight_at(1000) == 2.0
    out = {
        "modes_xy": torch.zeros(1, 2, 1, 2),
        "modes_sigma": torch.ones(1, 2, 1, 2),
        "modes_rho": torch.zeros(1, 2, 1),
        "prior_logits": torch.zeros(1, 2),
        "posterior_logits": torch.tensor([[0.1, -0.1]]),
    }
    total_fb, terms = tridentnet_loss(out, torch.zeros(1, 1, 2), LossConfig(free_bits=0.5, mi_weight=0), 1.0)
    total_0, _ = tridentnet_loss(out, torch.zeros(1, 1, 2), LossConfig(free_bits=0.0, mi_weight=0), 1.0)
    assert terms["kl"].item() < 0.5
    assert total_fb.item() - total_0.item() == pytest.approx(0.5 - terms["kl"].item(), rel=1e-6)
