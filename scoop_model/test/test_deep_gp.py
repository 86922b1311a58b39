"""The GP algebra of the deep GP: closed form, variance reduction, numerical robustness."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from scoop_model.deep_gp import RBFGP, DeepGP
from scoop_model.errors import ModelError, NumericalError
from scoop_model.features import Architecture, InputScaling


def rbf(a: np.ndarray, b: np.ndarray, outputscale: float, lengthscale: float) -> np.ndarray:
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return outputscale * np.exp(-0.5 * d2 / lengthscale**2)


def test_posterior_matches_closed_form_on_fixed_features():
    rng = np.random.default_rng(0)
    gp = RBFGP()
    gp.covar.outputscale = 0.8
    gp.covar.base_kernel.lengthscale = 1.3
    gp.likelihood.noise = 0.05
    zs, zq, r = rng.normal(size=(7, 3)), rng.normal(size=(5, 3)), rng.normal(size=7)
    with torch.no_grad():
        mean, var = gp.posterior(torch.as_tensor(zq), torch.as_tensor(zs), torch.as_tensor(r))
    K = rbf(zs, zs, 0.8, 1.3) + 0.05 * np.eye(7)
    k = rbf(zq, zs, 0.8, 1.3)
    expected_mean = k @ np.linalg.solve(K, r)
    expected_var = 0.8 - np.einsum("ij,ji->i", k, np.linalg.solve(K, k.T))
    np.testing.assert_allclose(mean.numpy(), expected_mean, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(var.numpy(), expected_var, rtol=1e-6, atol=1e-8)
    with torch.no_grad():
        nll = float(gp.neg_log_marginal_likelihood(torch.as_tensor(zs), torch.as_tensor(r)))
    _, logdet = np.linalg.slogdet(K)
    expected_nll = 0.5 * r @ np.linalg.solve(K, r) + 0.5 * logdet + 3.5 * np.log(2 * np.pi)
    assert nll == pytest.approx(expected_nll / 7, rel=1e-6)


def test_zero_shot_is_the_prior():
    gp = RBFGP()
    zq = torch.randn(4, 3, dtype=torch.float64)
    with torch.no_grad():
        mean, var = gp.posterior(zq, zq[:0], torch.zeros(0, dtype=torch.float64))
    assert torch.all(mean == 0)
    np.testing.assert_allclose(var.numpy(), float(gp.outputscale))


def test_support_reduces_variance_at_its_inputs():
    torch.manual_seed(0)
    model = DeepGP(Architecture(), InputScaling()).eval()
    patches = torch.rand(6, 4, 32, 32)
    patches[:, 3] = 0.01 * torch.randn(6, 32, 32)
    actions = torch.randn(6, 2)
    y = torch.randn(6, dtype=torch.float64)
    with torch.no_grad():
        f = model.encode(patches)
        _, var0 = model.predict(f, actions, f[:0], actions[:0], y[:0])
        _, var3 = model.predict(f, actions, f[:3], actions[:3], y[:3])
    assert torch.all(var3[:3] < var0[:3] - 1e-3)
    assert torch.all(var3 <= var0 + 1e-12)
    # At the support inputs the variance of a new observation is near the noise floor.
    assert torch.all(var3[:3] < float(model.gp.noise) + 0.5 * float(model.gp.outputscale))


def test_duplicated_support_is_handled_and_nan_gives_a_model_error():
    gp = RBFGP()
    gp.likelihood.noise = 1e-4
    z = torch.zeros(5, 3, dtype=torch.float64)  # identical inputs: K is rank one + noise
    with torch.no_grad():
        mean, var = gp.posterior(z[:1], z, torch.ones(5, dtype=torch.float64))
    assert torch.isfinite(mean).all() and torch.isfinite(var).all()
    z_nan = z.clone()
    z_nan[0, 0] = float("nan")
    with pytest.raises(NumericalError, match="not positive definite"):
        gp.posterior(z[:1], z_nan, torch.ones(5, dtype=torch.float64))
    assert issubclass(NumericalError, ModelError)
