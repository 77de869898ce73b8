"""Command line: ``jaxpd simulate ...`` (more verbs join as the studies land)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["main"]


def _settings_args(p):
    p.add_argument("--rings", type=int, default=5, help="hexagonal rings of the lattice (default 5: 91 cells)")
    p.add_argument("--g-inc", type=float, default=-0.02, help="shrink increment of Eq. (6) (default -0.02)")
    p.add_argument("--tol", type=float, default=1e-6, help="relaxation tolerance (default 1e-6)")
    p.add_argument("--max-iterations", type=int, default=20_000, help="iteration cap per relaxation")
    p.add_argument("--capacity", type=int, default=None, help="neighbour slots per cell (default: automatic)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64")


def _settings(args):
    from .params import Settings

    return Settings(
        g_inc=args.g_inc, tol=args.tol, max_iterations=args.max_iterations,
        capacity=args.capacity, rings=args.rings, dtype=args.dtype,
    ).validate()


def _parser():
    parser = argparse.ArgumentParser(prog="jaxpd", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="one simulation: prints g and writes result.json, population.png")
    p.add_argument("--delta", type=float, default=1.08, help="horizon factor δ > 1 (Eq. 1)")
    p.add_argument("--alpha", type=float, default=0.5, help="shrinkage α in (0, 1] (Eq. 7)")
    p.add_argument("--beta", type=float, default=0.5, help="initial size spread β >= 0 (Eq. 8)")
    p.add_argument("--d", type=float, default=0.5, help="fraction of dying cells in [0, 1]")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise ω(r)")
    p.add_argument("--scene", type=Path, default=None, help=".npz with positions, omega, dying (replaces lattice and seed)")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (default ./out)")
    _settings_args(p)

    p = sub.add_parser("sobol", help="the paper's stochastic Sobol study (Method 2 and Method 1)")
    p.add_argument("--N", type=int, default=64, help="Saltelli base samples, a power of two (C = 6 N)")
    p.add_argument("--R", type=int, default=8, help="seeds (repeated stochastic runs)")
    p.add_argument("--d", type=float, default=0.5, help="fraction of dying cells (paper: 0.5)")
    p.add_argument("--sample-seed", type=int, default=0, help="seed of the Sobol sequence scrambling")
    p.add_argument("--chunk-size", type=int, default=1024, help="simulations per checkpoint chunk")
    p.add_argument("--lanes", type=int, default=None, help="worker lanes per device (default 128)")
    p.add_argument("--out", type=Path, default=Path("out/sobol"), help="output folder (resumes if rerun)")
    _settings_args(p)
    return parser


def cmd_simulate(args) -> int:
    import numpy as np

    from .io import write_json
    from .params import Params, validate_params
    from .scene import draw_noise, load_scene, n_cells_for_rings
    from .simulate import simulate
    from .status import Status

    settings = _settings(args)
    params = validate_params(Params(args.delta, args.alpha, args.beta))
    if args.scene is not None:
        positions, noise = load_scene(args.scene)
        d = float(np.mean(noise.dying))
    else:
        positions, d = None, args.d
        noise = draw_noise(args.seed, n_cells_for_rings(settings.rings), d)
    n_cells = len(noise.omega)
    t0 = time.perf_counter()
    result = simulate(params, noise, settings, positions)
    g = float(result.g)
    seconds = time.perf_counter() - t0
    status = Status.of(result.status)
    out = args.out
    record = {
        "g": g,
        "status": status.name.lower(),
        "message": status.message,
        "params": {"delta": args.delta, "alpha": args.alpha, "beta": args.beta, "d": d},
        "seed": None if args.scene else args.seed,
        "scene": str(args.scene) if args.scene else f"hexagonal lattice, rings={settings.rings}",
        "n_cells": n_cells,
        "n_dying": int(np.sum(noise.dying)),
        "n_survivors": int(np.sum(result.alive)),
        "load_steps": int(result.load_steps),
        "relaxations": int(result.relaxations),
        "dr_iterations": int(result.dr_iterations),
        "residual": float(result.residual),
        "F": np.asarray(result.F),
        "J": float(result.J),
        "max_neighbours": int(result.max_neighbours),
        "settings": {"g_inc": settings.g_inc, "tol": settings.tol, "max_iterations": settings.max_iterations,
                     "dtype": settings.dtype, "capacity": settings.capacity},
        "seconds": seconds,
    }
    write_json(out / "result.json", record)
    from .plots import plot_population

    plot_population(result, noise.dying, out / "population.png",
                    title=f"δ={args.delta}, α={args.alpha}, β={args.beta}, d={d:.2f}")
    g_text = f"{g:.6f}" if np.isfinite(g) else "undefined (NaN)"
    print(f"g = {g_text}   status: {status.name.lower()} ({status.message})")
    print(f"{n_cells} cells, {record['n_survivors']} survivors, {record['load_steps']} load steps, "
          f"{record['dr_iterations']} relaxation iterations, {seconds:.2f} s")
    print(f"wrote {out / 'result.json'} and {out / 'population.png'}")
    return 0 if status.ok else 3


def cmd_sobol(args) -> int:
    import numpy as np

    from . import sobol
    from .io import write_json, write_npz
    from .scene import n_cells_for_rings
    from .study import run_study

    settings = _settings(args)
    if isinstance(args.R, bool) or args.R < 1:
        from .params import ParameterError

        raise ParameterError(f"R (seeds) must be an integer >= 1, got {args.R}")
    samples = sobol.sample(args.N, seed=args.sample_seed)
    seeds = np.arange(args.R)
    print(f"Sobol study: N = {args.N} (C = {len(samples)} samples) × R = {args.R} seeds = "
          f"{len(samples) * args.R} simulations of {settings.rings} rings; checkpoints in {args.out}")
    study = run_study(samples, seeds, args.d, settings, args.out / "study", chunk_size=args.chunk_size,
                      lanes=args.lanes)
    g = np.asarray(study.data["g"])
    status = np.asarray(study.data["status"])
    n_failed = int(np.sum(status != 0))
    m2 = sobol.analyze_method2(g)
    m1 = sobol.analyze_method1(g)
    keep = ("S1", "S1_conf", "ST", "ST_conf")
    record = {
        "method1": {k: m1[k] for k in keep},
        "method2": {k: m2[k] for k in keep} | {"S1_std": m2["S1_std"], "ST_std": m2["ST_std"],
                                               "n_seeds_used": m2["n_seeds_used"]},
        "n_failed": n_failed,
        "failed_by_status": {s.name.lower(): int(np.sum(status == s)) for s in _statuses() if s != 0},
        "N": args.N, "C": int(len(samples)), "R": args.R, "d": args.d,
        "n_cells": n_cells_for_rings(settings.rings),
        "paper": sobol.PAPER,
        "simulation_seconds": study.seconds,
        "lane_utilisation": study.lane_utilisation,
    }
    write_json(args.out / "indices.json", record)
    write_npz(args.out / "g.npz", g=g, status=status, samples=samples, seeds=seeds,
              names=np.asarray(sobol.NAMES))
    Ns = [n for n in (2 ** k for k in range(2, 20)) if n <= args.N]
    Rs = sorted(set(np.linspace(2, args.R, min(args.R - 1, 8)).astype(int))) if args.R > 1 else [1]
    try:
        sobol.plot_convergence(sobol.convergence(g, Ns, Rs), args.out / "convergence.png")
    except ValueError as exc:  # too few converged seeds for a panel
        print(f"convergence plot skipped: {exc}")
    print(sobol.table(m1, m2))
    print(f"{n_failed} of {g.size} simulations did not converge (left out, not averaged in)")
    print(f"wrote {args.out / 'indices.json'}, {args.out / 'g.npz'}, {args.out / 'convergence.png'}")
    return 0


def _statuses():
    from .status import Status

    return list(Status)


COMMANDS = {"simulate": cmd_simulate, "sobol": cmd_sobol}


def main(argv=None) -> int:
    from .params import ParameterError

    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ParameterError as exc:
        print(f"jaxpd {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
