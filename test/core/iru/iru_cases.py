"""A small synthetic linear-Gaussian problem on the IRU state: y = H x(t) + v at a few
epochs of a random-walk path, and its batch solution (one dense system over every epoch)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core.iru import Evidence, IruConfig

Array = NDArray[np.float64]
DAY_NS = 86_400 * 1_000_000_000


def config() -> IruConfig:
    """Walk rates raised so that months between items matter in the tests."""
    return IruConfig(scale_factor_walk=2e-8, scale_factor_walk_xy=2e-8, misalignment_walk=2e-9)


def problem(seed: int = 7, n: int = 6) -> list[Evidence]:
    """``n`` items at epochs spread over a year around the prior's, each y = H x + v."""
    rng = np.random.default_rng(seed)
    cfg = config()
    epochs = sorted(
        int(cfg.prior_epoch_ns + d * DAY_NS) for d in rng.uniform(-120, 240, size=n).round()
    )
    truth = cfg.prior_mean + rng.normal(size=9) * np.sqrt(np.diag(cfg.prior_covariance))
    items = []
    for k, t in enumerate(epochs):
        m = int(rng.integers(2, 12))  # some items see only part of the state
        h = rng.normal(size=(m, 9))
        r = np.diag(rng.uniform(0.5, 2.0, size=m) * 1e-12)
        y = h @ truth + rng.multivariate_normal(np.zeros(m), r)
        ri = np.linalg.inv(r)
        items.append(Evidence(f"s{k}", t, h.T @ ri @ h, h.T @ ri @ y))
    return items


def batch(cfg: IruConfig, items: list[Evidence], epoch_ns: int) -> tuple[Array, Array]:
    """Mean and covariance of x(epoch) from the joint information of x at every epoch."""
    prior_info = np.linalg.inv(cfg.prior_covariance)
    terms = [(cfg.prior_epoch_ns, prior_info, prior_info @ cfg.prior_mean)]
    terms += [(i.epoch_ns, i.matrix, i.vector) for i in items]
    nodes = sorted({t for t, _, _ in terms} | {epoch_ns})
    at = {t: k for k, t in enumerate(nodes)}
    n = 9 * len(nodes)
    lam = np.zeros((n, n))
    eta = np.zeros(n)
    for t, m, v in terms:
        s = slice(9 * at[t], 9 * at[t] + 9)
        lam[s, s] += m
        eta[s] += v
    q = cfg.walk_variance
    for k in range(len(nodes) - 1):
        w = np.diag(1.0 / (q * (nodes[k + 1] - nodes[k]) / 1e9))
        a, b = slice(9 * k, 9 * k + 9), slice(9 * k + 9, 9 * k + 18)
        lam[a, a] += w
        lam[b, b] += w
        lam[a, b] -= w
        lam[b, a] -= w
    cov = np.linalg.inv(lam)
    mean = cov @ eta
    s = slice(9 * at[epoch_ns], 9 * at[epoch_ns] + 9)
    return mean[s], cov[s, s]


def evidence(items: list[Evidence]) -> list[Evidence]:
    return list(items)
