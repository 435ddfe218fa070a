"""Benchmark: fit + correction of a 5-hour SID suspend at the IRU rate (8 Hz, 144k samples).

The limit is one vectorized numpy pass over the same samples, in the same run: Burk's
forward model with *known* parameters (eq. 4–8: body increments ε∘Δφ rotated into J2000,
accumulated with the drift, rotated back) applied as the correction (eq. 3). The full
reconstruction adds the MAP fit over the default state (9 gyro parameters, drift, both
random walks, bias-estimate and start error), the posterior band and input checks.
Goal ≤ 3×.
"""

from __future__ import annotations

import os

# Single-threaded BLAS: the machines have 2 shared cores, and a multi-threaded BLAS
# spinning against other processes makes the small (N x 6) @ (6 x 6) products of the
# band swing by 30x; one thread gives stable, comparable figures.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq
from timing import interleaved, report_ratio, wall

DT = 0.125
N = int(5 * 3600 / DT)  # intervals; N + 1 samples


def make_suspend() -> tuple[rq.SuspendHistory, rq.ReacqMeasurement]:
    """Three-axis slews then a multi-revolution X spin, with Burk-like gyro errors."""
    rng = np.random.default_rng(0)
    t = np.arange(N) * DT
    rates = np.zeros((N, 3))
    rates[:, 0] = np.where(t > 3600, 4.5e-3, 1.0e-3 * np.sin(t / 900.0))
    rates[:, 1] = np.where(t <= 3600, 1.5e-3 * np.cos(t / 700.0), 0.0)
    rates[:, 2] = np.where(t <= 600, 2.0e-3, 0.0)
    q0 = frames.normalize([0.2, -0.3, 0.1, 0.9])
    dphi = rates * DT
    q_true = frames.integrate(q0, dphi)
    eps = np.array([-7.6e-5, 2.6e-4, -2.9e-4])
    meas = dphi * (1 + eps) + rng.normal(0, 2.4e-7 * np.sqrt(DT), dphi.shape)
    meas += frames.rotate_to_body(q_true[:-1], np.array([-6e-8, 0.0, -4e-8])) * DT
    q_gyro = frames.integrate(q0, meas)
    stamp = 1_500_000_000 * 10**9 + np.arange(N + 1, dtype=np.int64) * 125_000_000
    theta = frames.attitude_error(q_true[-1], q_gyro[-1])
    cov = np.diag([72e-6, 18e-6, 18e-6]) ** 2
    return rq.SuspendHistory("bench", stamp, q_gyro), rq.ReacqMeasurement(
        int(stamp[-1]), theta, cov
    )


def one_pass(q: np.ndarray, stamp: np.ndarray, eps: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Burk eq. 3–8 with given ε and drift: one vectorized pass, no fit, no band."""
    r = frames.to_matrix(q)
    dphi = -frames.to_rotvec(frames.multiply(q[1:], frames.conjugate(q[:-1])))
    dt = np.diff(stamp).astype(np.float64) * 1e-9
    inc = np.einsum("nji,nj->ni", r[:-1], eps * dphi) + w * dt[:, None]
    acc = np.vstack((np.zeros(3), np.cumsum(inc, axis=0)))
    theta = np.einsum("nij,nj->ni", r, acc)
    return frames.multiply(frames.from_rotvec(theta), q)


def main() -> None:
    hist, meas = make_suspend()
    cfg = rq.ReacqConfig()
    eps, w = cfg.scale_factor_mean, np.zeros(3)
    fit, cor = rq.reconstruct(hist, meas, cfg)  # warm-up
    one_pass(hist.attitude, hist.stamp_ns, eps, w)
    times = interleaved(
        {
            "reconstruct": lambda: wall(lambda: rq.reconstruct(hist, meas, cfg)),
            "one_pass": lambda: wall(lambda: one_pass(hist.attitude, hist.stamp_ns, eps, w)),
            "build_model": lambda: wall(lambda: rq.build_model(hist, cfg.n_gyro, eps)),
        },
        repeats=7,
    )
    n = len(hist)
    print(f"suspend: {hist.duration / 3600:.1f} h at 8 Hz, {n} samples, method {fit.method.name}")
    print(
        f"  reconstruct (model + MAP fit + correction + 1-sigma): {times['reconstruct']:.4f} s"
        f"  ({1e6 * times['reconstruct'] / n:.2f} us/sample)"
    )
    print(f"    of which build_model (eq. 4-8 sensitivities):       {times['build_model']:.4f} s")
    print(f"  one vectorized numpy pass (Burk eq. 3-8, known params): {times['one_pass']:.4f} s")
    report_ratio("fit+correction vs one pass", times["reconstruct"], times["one_pass"], "<= 3x")
    print(
        f"  fit residual {fit.fit_residual * 1e6:.1f} urad, max 1-sigma "
        f"{np.max(np.linalg.norm(cor.sigma, axis=1)) * 1e6:.1f} urad"
    )


if __name__ == "__main__":
    main()
