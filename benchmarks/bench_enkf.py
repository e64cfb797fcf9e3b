"""Validation of the ensemble baselines (``enkf``, ``enks``): the published scores and the
choice of RK4 sub-steps. Their speed per trajectory is a benchmark of the performance
suite (``benchmarks/test_bench_ensemble.py``, benchmarks/README.md).

Plain script, two jobs:

    python benchmarks/bench_enkf.py validate [--cycles 4000] [--seeds 8]
        the published twin-experiment scores at full length (the test suite runs a
        shorter version): Sakov et al. 2012 Lorenz-63 and the smoother check of
        shared/reference/enkf_reference_scores.md.
    python benchmarks/bench_enkf.py sweep --system rabinovich_fabrikant [--substeps 1 2 4 8]
        member resets, lost ensembles and RMSE against RK4 sub-steps on the VALIDATION
        split (climatology from the training split): how the per-system sub-steps of
        methods/enkf.py are chosen. Needs the system's training data.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pidm_bench.core.interface import ObservationBatch
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol
from pidm_bench.methods.enkf import EnKF, EnKS
from pidm_bench.methods.ensemble import Climatology
from pidm_bench.methods.ensemble.twin import lorenz63_smoother_check, run_twin, sakov2012_lorenz63
from pidm_bench.systems import System, get_system

DT = 0.05


def observe(
    system: System, states: np.ndarray, params: np.ndarray, normalisation: Normalisation, seed: int = 0
) -> ObservationBatch:
    """An oracle batch of ``states`` (B, L, D) under the default protocol."""
    protocol = get_protocol(DEFAULT_PROTOCOL)
    drawn = [protocol.observe(x, normalisation, seed + i) for i, x in enumerate(states)]
    return ObservationBatch(
        system=system,
        times=np.arange(states.shape[1]) * DT,
        mask=np.stack([d[0] for d in drawn]),
        y=np.stack([d[2] for d in drawn]),
        y_norm=np.stack([d[1] for d in drawn]),
        noise_std=protocol.physical_noise_std(normalisation),
        noise_std_norm=protocol.noise_std,
        normalisation=normalisation,
        seeds=np.arange(len(states)) + seed,
        true_params=params,
    )


def validate(cycles: int, seeds: int) -> None:
    ids = list(range(seeds))
    for members, inflation, published in ((100, 1.01, 0.56), (10, 1.04, 0.65)):
        t0 = time.perf_counter()
        s = run_twin(sakov2012_lorenz63(cycles), members, inflation, ids)
        print(
            f"Sakov 2012 L63 stochastic EnKF N={members} infl={inflation}: rmse.a {s.analysis:.3f} "
            f"(published {published}; per seed {np.round(s.per_seed_analysis, 3).tolist()}, "
            f"lost {s.lost}) {cycles} cycles x {seeds} seeds, {time.perf_counter() - t0:.0f} s",
            flush=True,
        )
    for damping in (1.0, 0.99):
        s = run_twin(lorenz63_smoother_check(cycles // 2), 20, 1.02, ids, smoother=True, damping=damping)
        print(
            f"L63 dko=10 N=20 infl=1.02, RTS damping {damping}: filter {s.filter_all:.3f}, smoother "
            f"{s.smoother_all:.3f} over every step (reference, square-root filter: 0.35 and 0.17), "
            f"lost {s.lost}, {cycles // 2} cycles",
            flush=True,
        )


def sweep(name: str, substeps: list[int], n_val: int) -> None:
    from pidm_bench.data.api import load_training_set

    system = get_system(name)
    train = load_training_set(name, "train", EnKF.profiles["cpu"]["climatology_trajectories"], progress=False)
    val = load_training_set(name, "val", n_val, progress=False)
    batch = observe(system, val.states, val.params, val.normalisation, seed=1000)
    print(
        f"{name}: RK4 stability margin on the training split, max h|lambda| = "
        f"{DT * _spectral_radius(system, train.states, train.params).max():.3f} (RK4 stable to ~2.8)"
    )
    for k in substeps:
        for cls in (EnKF, EnKS):
            config = {**cls.default_config("cpu", system), "substeps": k}
            method = cls(system, config)
            method.climatology = Climatology.from_trajectories(train.states, config["climatology_stride"])
            t0 = time.perf_counter()
            out = method.reconstruct(batch)
            elapsed = time.perf_counter() - t0
            err = np.sqrt(np.mean((out.states - val.states) ** 2, axis=(1, 2)))
            print(
                f"{name} {cls.name} substeps {k}: val RMSE {np.nanmean(err):.4f} "
                f"+- {np.nanstd(err, ddof=1):.4f}, "
                f"member resets {sum(d['member_resets'] for d in out.diagnostics)}, lost "
                f"{sum(d['diverged'] for d in out.diagnostics)} of {len(err)}, "
                f"{elapsed / len(err):.3f} s per trajectory",
                flush=True,
            )


def _spectral_radius(system: System, states: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Largest |eigenvalue| of the Jacobian of the vector field at every state (N, L, D),
    by central differences."""
    x = states.reshape(-1, states.shape[-1])
    p = np.repeat(params, states.shape[1], axis=0)
    eps, eye = 1e-6, np.eye(x.shape[-1])
    jac = np.stack(
        [
            (system.vector_field(x + eps * e, p) - system.vector_field(x - eps * e, p)) / (2 * eps)
            for e in eye
        ],
        axis=-1,
    )
    return np.abs(np.linalg.eigvals(jac)).max(axis=-1)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    jobs = parser.add_subparsers(dest="job", required=True)
    v = jobs.add_parser("validate")
    v.add_argument("--cycles", type=int, default=4000)
    v.add_argument("--seeds", type=int, default=8)
    s = jobs.add_parser("sweep")
    s.add_argument("--system", default="rabinovich_fabrikant")
    s.add_argument("--substeps", type=int, nargs="+", default=[1, 2, 4, 8])
    s.add_argument("--val", type=int, default=30)
    args = parser.parse_args()
    if args.job == "validate":
        validate(args.cycles, args.seeds)
    else:
        sweep(args.system, args.substeps, args.val)


if __name__ == "__main__":
    main()
