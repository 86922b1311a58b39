"""Deep GP of the paper: shared CNN, deep mean head, deep kernel head into an RBF kernel.

Everything here works in normalised units (see ``features.InputScaling``); the GP algebra
runs in float64 with a Cholesky factor that adds jitter when needed and raises
``NumericalError`` (a ``ModelError``) rather than gpytorch's NotPSDError.
"""

from __future__ import annotations

import math

import gpytorch
import torch
from linear_operator.utils.cholesky import psd_safe_cholesky
from linear_operator.utils.errors import NanError, NotPSDError
from torch import nn

from scoop_model.errors import NumericalError
from scoop_model.features import Architecture, FeatureExtractor, Head, InputScaling

JITTER = 1e-6
MAX_JITTER_TRIES = 6


def safe_cholesky(matrix: torch.Tensor) -> torch.Tensor:
    """Lower Cholesky factor of a (S, S) float64 covariance, adding jitter when needed."""
    try:
        return psd_safe_cholesky(matrix, jitter=JITTER, max_tries=MAX_JITTER_TRIES)
    except NanError as exc:
        raise NumericalError(
            f"GP covariance of size {matrix.shape[-1]} contains NaN (not positive definite); "
            "the support set or the features hold NaN"
        ) from exc
    except NotPSDError as exc:
        raise NumericalError(
            f"GP covariance of size {matrix.shape[-1]} is not positive definite even with jitter up to "
            f"{JITTER * 10 ** (MAX_JITTER_TRIES - 1):.0e}; check the support set for NaN or duplicated "
            "inputs with contradictory volumes"
        ) from exc


class RBFGP(nn.Module):
    """Zero-mean GP on latent kernel inputs: outputscale * RBF(lengthscale) + Gaussian noise.

    Hyperparameters are gpytorch modules kept in float64.
    """

    def __init__(self) -> None:
        super().__init__()
        self.covar = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel())
        self.likelihood = gpytorch.likelihoods.GaussianLikelihood()
        self.covar.outputscale = 0.5
        self.covar.base_kernel.lengthscale = 1.0
        self.likelihood.noise = 0.1
        self.double()

    @property
    def noise(self) -> torch.Tensor:
        return self.likelihood.noise.reshape(())

    @property
    def outputscale(self) -> torch.Tensor:
        return self.covar.outputscale.reshape(())

    def kernel(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """Latent inputs (A, L) and (B, L), or (G, A, L) and (G, B, L) -> (A, B) float64.

        outputscale * exp(-|a - b|^2 / (2 lengthscale^2)), averaged over the G groups of latent
        inputs when there are several (the fold-average kernel: one RBF per fold extractor; each
        has unit diagonal, so the prior variance stays ``outputscale``). The RBF of
        ``self.covar`` (same hyper-parameters) written out, so that a large query set costs one
        matrix product per group.
        """
        ls = self.covar.base_kernel.lengthscale.reshape(())
        a = (a if a.dim() == 3 else a.unsqueeze(0)).to(torch.float64) / ls
        b = (b if b.dim() == 3 else b.unsqueeze(0)).to(torch.float64) / ls
        d2 = (a * a).sum(-1, keepdim=True) - 2.0 * a @ b.transpose(-1, -2) + (b * b).sum(-1).unsqueeze(-2)
        return self.outputscale * torch.exp(-0.5 * d2.clamp_min(0.0)).mean(0)

    def train_covariance(self, z: torch.Tensor) -> torch.Tensor:
        """(S, L) or (G, S, L) latent inputs -> (S, S) float64 covariance of noisy observations."""
        k = self.kernel(z, z)
        return k + self.noise * torch.eye(k.shape[0], dtype=torch.float64, device=k.device)

    def neg_log_marginal_likelihood(self, z: torch.Tensor, residual: torch.Tensor) -> torch.Tensor:
        """Negative log marginal likelihood per point of one task.

        z: (n, L) or (G, n, L) latent inputs; residual: (n,) observations minus prior mean.
        Returns a scalar.
        """
        residual = residual.to(torch.float64)
        n = residual.shape[0]
        chol = safe_cholesky(self.train_covariance(z))
        alpha = torch.cholesky_solve(residual.unsqueeze(-1), chol).squeeze(-1)
        nll = 0.5 * residual @ alpha + torch.log(torch.diagonal(chol)).sum() + 0.5 * n * math.log(2 * math.pi)
        return nll / n

    def posterior(
        self, z_query: torch.Tensor, z_support: torch.Tensor, residual_support: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior of the latent residual at the queries given noisy support residuals.

        z_query: (N, L) or (G, N, L); z_support: (S, L) or (G, S, L), S may be 0;
        residual_support: (S,).
        Returns mean (N,) and variance of the latent function (N,), float64. Add ``noise``
        for the variance of a new observation.
        """
        zq = z_query.to(torch.float64)
        prior_var = self.outputscale.expand(zq.shape[-2]).clone()
        if z_support.shape[-2] == 0:
            return torch.zeros_like(prior_var), prior_var
        zs = z_support.to(torch.float64)
        chol = safe_cholesky(self.train_covariance(zs))
        k_qs = self.kernel(zq, zs)
        alpha = torch.cholesky_solve(residual_support.to(torch.float64).unsqueeze(-1), chol).squeeze(-1)
        mean = k_qs @ alpha
        v = torch.linalg.solve_triangular(chol, k_qs.T, upper=False)
        var = (prior_var - (v * v).sum(dim=0)).clamp_min(1e-12)
        return mean, var


class DeepGP(nn.Module):
    """Shared CNN + deep mean head + deep kernel head + RBF GP.

    Used by CoDeGa, DKMT and (mean only) the non-adaptive baseline. With
    ``arch.kernel_folds`` = K > 0 the model also keeps K frozen fold extractors (CoDeGa's
    ``fold-average`` kernel design): ``encode`` returns the mean extractor's F features followed
    by each fold extractor's F features, (B, (K + 1) F); the mean reads the first block and the
    kernel is the average of the K fold kernels, fold k's head input being fold extractor k's
    block. With K = 0 the kernel reads the mean extractor's features.
    """

    method = "deep_gp"

    def __init__(self, arch: Architecture, scaling: InputScaling) -> None:
        super().__init__()
        self.arch = arch
        self.scaling = scaling
        in_dim = arch.feature_dim + arch.action_dim
        self.extractor = FeatureExtractor(arch, scaling)
        self.kernel_extractors = nn.ModuleList(
            FeatureExtractor(arch, scaling) for _ in range(arch.kernel_folds)
        )
        self.mean_head = Head(in_dim, arch.head_hidden, 1)
        self.kernel_head = Head(in_dim, arch.head_hidden, arch.kernel_dim)
        self.gp = RBFGP()

    @property
    def feature_width(self) -> int:
        """Columns of ``encode``'s output: (K + 1) F."""
        return self.arch.feature_dim * (1 + len(self.kernel_extractors))

    def encode(self, patches: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) patches -> (B, (K + 1) F) CNN features (see the class docstring)."""
        feats = self.extractor(patches)
        if not len(self.kernel_extractors):
            return feats
        return torch.cat([feats, *(e(patches) for e in self.kernel_extractors)], dim=-1)

    def kernel_features(self, features: torch.Tensor) -> list[torch.Tensor]:
        """``encode`` output (B, (K + 1) F) -> the G kernel inputs' feature blocks, each (B, F):
        the K fold extractors' blocks, or (K = 0) the mean extractor's features."""
        f = self.arch.feature_dim
        if not len(self.kernel_extractors):
            return [features[..., :f]]
        return [features[..., f * (k + 1) : f * (k + 2)] for k in range(len(self.kernel_extractors))]

    def mean(
        self, features: torch.Tensor, actions: torch.Tensor, index: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(B, (K + 1) F), (B, 2) -> (B,) prior mean (normalised volume).

        With ``index`` (N,): features are (P, .) distinct rows and row i uses features[index[i]].
        """
        features = features[..., : self.arch.feature_dim]
        if index is None:
            return self.mean_head(features, actions).squeeze(-1)
        return self.mean_head.forward_indexed(features, index, actions).squeeze(-1)

    def latent(
        self, features: torch.Tensor, actions: torch.Tensor, index: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(B, (K + 1) F), (B, 2) -> (G, B, L) kernel inputs, one group per fold kernel (G = K,
        or 1 when K = 0); ``index`` as in ``mean``."""
        if index is None:
            return torch.stack([self.kernel_head(f, actions) for f in self.kernel_features(features)])
        return torch.stack(
            [self.kernel_head.forward_indexed(f, index, actions) for f in self.kernel_features(features)]
        )

    def predict(
        self,
        features_q: torch.Tensor,
        actions_q: torch.Tensor,
        features_s: torch.Tensor,
        actions_s: torch.Tensor,
        y_s: torch.Tensor,
        index_q: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Predictive mean and variance of a new observation (normalised units, float64).

        features_q (N, W), actions_q (N, 2); support features_s (S, W), actions_s (S, 2),
        y_s (S,) normalised volumes, S >= 0; W = ``feature_width`` (``encode``'s output).
        With ``index_q`` (N,), features_q holds (P, W) distinct rows and query i uses row
        index_q[i]. No hyperparameter is refitted.
        """
        m_q = self.mean(features_q, actions_q, index_q).to(torch.float64)
        z_q = self.latent(features_q, actions_q, index_q)
        if features_s.shape[0] == 0:
            z_s = z_q[:, :0]
            r_s = m_q[:0]
        else:
            z_s = self.latent(features_s, actions_s)
            r_s = y_s.to(torch.float64) - self.mean(features_s, actions_s).to(torch.float64)
        mu, var = self.gp.posterior(z_q, z_s, r_s)
        return m_q + mu, var + self.gp.noise


class MeanOnly(nn.Module):
    """Non-adaptive baseline: the deep mean alone; its variance is the validation MSE."""

    method = "mean"

    def __init__(self, arch: Architecture, scaling: InputScaling) -> None:
        super().__init__()
        self.arch = arch
        self.scaling = scaling
        in_dim = arch.feature_dim + arch.action_dim
        self.extractor = FeatureExtractor(arch, scaling)
        self.mean_head = Head(in_dim, arch.head_hidden, 1)
        self.register_buffer("residual_var", torch.tensor(1.0, dtype=torch.float64))

    @property
    def feature_width(self) -> int:
        return self.arch.feature_dim

    def encode(self, patches: torch.Tensor) -> torch.Tensor:
        return self.extractor(patches)

    def mean(
        self, features: torch.Tensor, actions: torch.Tensor, index: torch.Tensor | None = None
    ) -> torch.Tensor:
        if index is None:
            return self.mean_head(features, actions).squeeze(-1)
        return self.mean_head.forward_indexed(features, index, actions).squeeze(-1)

    def predict(
        self,
        features_q: torch.Tensor,
        actions_q: torch.Tensor,
        features_s: torch.Tensor,
        actions_s: torch.Tensor,
        y_s: torch.Tensor,
        index_q: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Same signature as ``DeepGP.predict``; the support set is ignored (non-adaptive)."""
        m_q = self.mean(features_q, actions_q, index_q).to(torch.float64)
        return m_q, self.residual_var.expand_as(m_q).clone()
