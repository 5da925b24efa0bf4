"""The GMM / GMR of MCCB (mcelmap.baselines.gmm)."""

from __future__ import annotations

import numpy as np

from mcelmap.baselines.gmm import fit_gmm, gmr


def test_gmm_and_gmr_recover_a_linear_gaussian():
    rng = np.random.default_rng(5)
    t = rng.uniform(0, 10, 4000)
    y = 2.0 * t + 1.0 + rng.normal(0, 0.5, t.size)
    model = fit_gmm(np.stack([t, y], axis=1), 1, seed=0)
    means, covs = gmr(model, np.array([2.0, 5.0]))
    np.testing.assert_allclose(means[:, 0], [5.0, 11.0], atol=0.05)
    np.testing.assert_allclose(covs[:, 0, 0], 0.25, rtol=0.1)
    again = fit_gmm(np.stack([t, y], axis=1), 1, seed=0)
    assert np.array_equal(again.means, model.means)
