"""Gaussian mixture models (full covariances, EM, k-means++ initialisation) and GMR.

What MCCB needs, written with numpy / scipy so the package has no scikit-learn dependency.
It follows Calinon's GMM-GMR toolbox, which the MCCB authors' MATLAB code calls:

* initialisation by k-means (here k-means++ seeding with a fixed seed, then Lloyd iterations
  until the labels stop changing): priors are the cluster fractions, means the cluster
  centres, covariances the clusters' (biased) sample covariances plus the regularisation;
* EM until the relative change of the mean log-likelihood is below ``tol`` (the toolbox:
  1e-10), with the regularisation added to every covariance at every M-step;
* GMR (:func:`gmr`): the conditional mean is the responsibility-weighted sum of the
  components' conditional means, and the conditional covariance is the sum of the
  components' conditional covariances weighted by the *squared* responsibilities, as in the
  toolbox's ``GMR.m`` (not the law-of-total-variance form).

Regularisation: the toolbox adds 1e-5 * I, which depends on the units of each variable. Here
``reg_covar * diag(v)`` is added, with ``v`` the variance of each variable over all the data
(a variable with zero variance, or none beyond its rounding error, takes the largest variance
of the others, or 1 if all are constant), so the regularisation is 1e-6 of each variable's own
spread by default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from mcelmap.errors import ConfigurationError

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class GaussianMixture:
    """A fitted mixture of K Gaussians in D dimensions.

    Attributes
    ----------
    priors : (K,) mixing weights, summing to 1.
    means : (K, D) component means.
    covariances : (K, D, D) full component covariances (symmetric positive definite).
    n_iter : EM iterations run; converged : whether the tolerance was met.
    log_likelihood : mean log-likelihood per sample at the returned parameters.
    """

    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    n_iter: int
    converged: bool
    log_likelihood: float


def regularisation(
    data: np.ndarray, reg_covar: float, noise: float | np.ndarray = 0.0
) -> np.ndarray:
    """(D, D) the diagonal matrix added to every covariance (see the module docstring).

    A variable whose standard deviation is at most its ``noise`` (scalar or (D,): the
    rounding error it carries) counts as having zero variance: a straight demonstration's
    gradient varies by 1e-16 of its coordinates, and 1e-6 of that variance left its
    covariance singular.
    """
    var = data.var(axis=0)
    varies = var > np.square(noise)
    top = var[varies].max(initial=0.0)
    scale = np.where(varies, var, top if top > 0 else 1.0)
    return np.diag(reg_covar * scale)


def kmeans(
    data: np.ndarray, n_clusters: int, rng: np.random.Generator, max_iter: int = 300
) -> tuple[np.ndarray, np.ndarray]:
    """k-means++ seeding then Lloyd iterations on ``data`` (N, D).

    Returns ``(labels (N,), centres (K, D))``. An empty cluster keeps its previous centre.
    """
    n = data.shape[0]
    centres = np.empty((n_clusters, data.shape[1]))
    centres[0] = data[rng.integers(n)]
    closest = ((data - centres[0]) ** 2).sum(axis=1)
    for k in range(1, n_clusters):
        total = closest.sum()
        if total > 0:
            pick = int(np.searchsorted(np.cumsum(closest), rng.random() * total, side="right"))
            pick = min(pick, n - 1)
        else:  # fewer distinct points than clusters
            pick = int(rng.integers(n))
        centres[k] = data[pick]
        closest = np.minimum(closest, ((data - centres[k]) ** 2).sum(axis=1))
    labels = np.full(n, -1)
    for _ in range(max_iter):
        dist = ((data[:, None, :] - centres[None]) ** 2).sum(axis=2)
        new = np.argmin(dist, axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        counts = np.bincount(labels, minlength=n_clusters)
        sums = np.zeros_like(centres)
        np.add.at(sums, labels, data)
        filled = counts > 0
        centres[filled] = sums[filled] / counts[filled, None]
    return labels, centres


def _log_gaussians(data: np.ndarray, means: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """(N, K) log N(x_n | mu_k, Sigma_k)."""
    chol = np.linalg.cholesky(covariances)  # (K, D, D) lower
    inv_chol = np.linalg.inv(chol)
    diff = data[None, :, :] - means[:, None, :]  # (K, N, D)
    z = diff @ inv_chol.transpose(0, 2, 1)  # (K, N, D): row n is inv_chol_k @ diff_kn
    maha = (z * z).sum(axis=2)  # (K, N)
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    return (-0.5 * (data.shape[1] * _LOG_2PI + log_det[:, None] + maha)).T


def fit_gmm(
    data: np.ndarray,
    n_components: int,
    *,
    reg_covar: float = 1e-6,
    tol: float = 1e-10,
    max_iter: int = 500,
    seed: int = 0,
    noise: float | np.ndarray = 0.0,
) -> GaussianMixture:
    """Fit a K-component full-covariance GMM to ``data`` (N, D) by EM from k-means++.

    Deterministic for a given ``seed``. ``noise`` is the rounding error of each variable
    (:func:`regularisation`). Raises :class:`ConfigurationError` when there are fewer
    samples than components.
    """
    n, _ = data.shape
    if n < n_components:
        raise ConfigurationError(
            f"a GMM of {n_components} components needs at least as many samples, got {n}"
        )
    reg = regularisation(data, reg_covar, noise)
    labels, _ = kmeans(data, n_components, np.random.default_rng(seed))
    resp = np.zeros((n, n_components))
    resp[np.arange(n), labels] = 1.0
    priors, means, covariances = _maximisation(data, resp, reg)
    previous = -np.inf
    converged = False
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        log_joint = _log_gaussians(data, means, covariances) + np.log(priors)
        log_norm = logsumexp(log_joint, axis=1)
        log_likelihood = float(log_norm.mean())
        resp = np.exp(log_joint - log_norm[:, None])
        priors, means, covariances = _maximisation(data, resp, reg)
        if np.isfinite(previous) and abs(log_likelihood - previous) <= tol * abs(previous):
            converged = True
            break
        previous = log_likelihood
    log_joint = _log_gaussians(data, means, covariances) + np.log(priors)
    return GaussianMixture(
        priors=priors,
        means=means,
        covariances=covariances,
        n_iter=n_iter,
        converged=converged,
        log_likelihood=float(logsumexp(log_joint, axis=1).mean()),
    )


def _maximisation(
    data: np.ndarray, resp: np.ndarray, reg: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    counts = resp.sum(axis=0) + 10.0 * np.finfo(np.float64).eps  # (K,)
    priors = counts / counts.sum()
    means = (resp.T @ data) / counts[:, None]
    diff = data[None, :, :] - means[:, None, :]  # (K, N, D)
    weighted = diff * resp.T[:, :, None]
    covariances = (weighted.transpose(0, 2, 1) @ diff) / counts[:, None, None]
    return priors, means, covariances + reg


def gmr(
    model: GaussianMixture, inputs: np.ndarray, input_dim: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian mixture regression of the other variables on variable ``input_dim``.

    Parameters
    ----------
    model:
        A mixture over D variables.
    inputs:
        (T,) values of the input variable.

    Returns
    -------
    means : (T, D - 1) the conditional means.
    covariances : (T, D - 1, D - 1) the conditional covariances
        ``sum_k h_k(t)^2 (Sigma_oo,k - Sigma_oi,k Sigma_io,k / Sigma_ii,k)`` (toolbox form).
    """
    out = np.array([i for i in range(model.means.shape[1]) if i != input_dim])
    mu_in = model.means[:, input_dim]  # (K,)
    mu_out = model.means[:, out]  # (K, O)
    var_in = model.covariances[:, input_dim, input_dim]  # (K,)
    cov_oi = model.covariances[:, out, input_dim]  # (K, O)
    cov_oo = model.covariances[:, out[:, None], out[None, :]]  # (K, O, O)
    x = np.asarray(inputs, dtype=np.float64)
    diff = x[:, None] - mu_in[None, :]  # (T, K)
    log_h = np.log(model.priors) - 0.5 * (_LOG_2PI + np.log(var_in) + diff**2 / var_in)
    h = np.exp(log_h - logsumexp(log_h, axis=1, keepdims=True))  # (T, K)
    cond_means = mu_out[None] + (diff / var_in)[:, :, None] * cov_oi[None]  # (T, K, O)
    cond_covs = cov_oo - np.einsum("ki,kj->kij", cov_oi, cov_oi) / var_in[:, None, None]
    means = np.einsum("tk,tko->to", h, cond_means)
    covariances = np.einsum("tk,kij->tij", h * h, cond_covs)
    return means, covariances
