"""Sobol sensitivity analysis of the stochastic model (Section 3, Algorithm 1, Appendix B).

The simulations are run elsewhere; this module only samples the parameters and analyses the
outputs ``g`` of shape ``(R, C)``: ``R`` seeds (each seed's noise ω(r) is the same for every
sample, as Algorithm 1 asks) by ``C = N (D + 2)`` Saltelli samples, NaN where a simulation did
not converge.

* Method 2 (Hart et al. 2017, the paper's choice): Sobol indices per seed, then their mean.
* Method 1 (Marino et al. 2008): the mean of ``g`` over seeds per sample, then one analysis.

``D = 4``: ``δ, α, β`` of Table 1 and a dummy ``γ`` on ``[0, 1]`` that enters nothing, whose
indices are the significance threshold of Marino et al. The design and its sampling are in
:mod:`jaxpd.studies.design`; the analysis here is pure NumPy/SALib;
:func:`jaxpd.studies.sobol_study.run_sobol_study` is the whole study (simulations through
:func:`jaxpd.studies.runner.run_study`, both analyses, the files), as ``jaxpd sobol`` runs it.
"""

from __future__ import annotations

import numpy as np

from ..checks import is_integer
from .design import NAMES, SYMBOLS, D, problem, sample  # the design, re-exported for the analysis' users
from .seeds import t_half_width

__all__ = [
    "NAMES",
    "D",
    "SYMBOLS",
    "problem",
    "sample",
    "PAPER",
    "first_order_combined",
    "analyze_method1",
    "analyze_method2",
    "convergence",
    "table",
    "salib_model",
]

# Table B.1 (R = 70, C = 1500), in the layout of the analysis outputs.
PAPER = {
    "method1": {
        "S1": {"delta": 0.03, "alpha": 0.90, "beta": 0.02, "dummy": 0.0},
        "ST": {"delta": 0.08, "alpha": 0.94, "beta": 0.02, "dummy": 0.0},
    },
    "method2": {
        "S1": {"delta": 0.03, "alpha": 0.67, "beta": 0.02, "dummy": 0.0},
        "ST": {"delta": 0.31, "alpha": 0.90, "beta": 0.24, "dummy": 0.0},
    },
}


def _problem(prob: dict | None) -> dict:
    """The SALib problem of an analysis: Table 1's (:func:`problem`) unless one is given."""
    return problem() if prob is None else prob


def _as_g(g, prob: dict | None = None) -> np.ndarray:
    D = _problem(prob)["num_vars"]
    g = np.asarray(g, dtype=float)
    if g.ndim == 1:
        g = g[None, :]
    if g.ndim != 2 or g.shape[1] == 0 or g.shape[1] % (D + 2):
        raise ValueError(f"g must have shape (R, N (D + 2)) with D = {D}, got {g.shape}")
    return g


def _salib(y, num_resamples, conf_level, seed, prob: dict | None = None):
    # SALib ignores a falsy seed (0) and would draw from NumPy's global state: shift by one.
    from SALib.analyze import sobol as sobol_analyze

    return sobol_analyze.analyze(
        _problem(prob), y, calc_second_order=False, num_resamples=num_resamples, conf_level=conf_level, seed=seed + 1
    )


def _named(values, prob: dict | None = None) -> dict:
    return {n: float(v) for n, v in zip(_problem(prob)["names"], values)}


_FIRST_ORDER = ("saltelli", "combined")
"""First-order estimators: SALib's (Saltelli et al. 2010, the paper's) or :func:`first_order_combined`."""


def _first_order_saltelli(A, AB, B):
    """``S_i = mean(f_B (f_ABi − f_A)) / V`` (Saltelli et al. 2010, Table 2 (b); SALib's
    estimator), ``V`` the variance of ``f_A, f_B``. ``A, B`` ``(..., N)``, ``AB`` ``(..., N, D)``
    (base points on the last axis but one); the output should be centred, as SALib centres it:
    this estimator is not shift invariant. Its error is small where ``T_i`` is (``f_ABi ≈ f_A``)."""
    V = np.var(np.concatenate([A, B], axis=-1), axis=-1)
    return np.mean(B[..., None] * (AB - A[..., None]), axis=-2) / V[..., None]


def _first_order_janon(A, AB, B):
    """``S_i = (mean(Y Y') − m²) / (mean((Y² + Y'²) / 2) − m²)``, ``m = mean((Y + Y') / 2)``, on
    the pick-freeze pair ``Y = f_B``, ``Y' = f_ABi`` that shares ``x_i`` alone (Janon et al. 2014,
    ESAIM: P&S 18, the estimator ``T_N``; Monod et al. 2006, §4.2.4.2). Asymptotically efficient
    among estimators from that pair; its variance vanishes as ``S_i → 1``, where Saltelli's does
    not, and is about ``1/N`` near ``S_i = 0``. Shapes as :func:`_first_order_saltelli`."""
    Y, Yp = B[..., None], AB
    m = np.mean((Y + Yp) / 2, axis=-2)
    return (np.mean(Y * Yp, axis=-2) - m**2) / (np.mean((Y**2 + Yp**2) / 2, axis=-2) - m**2)


def _pick_freeze(y, D: int = D):
    """``(A, AB, B)`` of one design ``y`` ``(N (D + 2),)`` in SALib's block order, standardised."""
    blocks = np.asarray(y, dtype=float).reshape(-1, D + 2)
    blocks = (blocks - blocks.mean()) / (blocks.std() or 1.0)
    return blocks[:, 0], blocks[:, 1:-1], blocks[:, -1]


def first_order_combined(y, num_resamples: int = 200, conf_level: float = 0.95, seed: int = 0, D: int = D) -> dict:
    """First-order indices of one design ``y`` as ``w S_Saltelli + (1 − w) S_Janon`` per index,
    with the weight that minimises the bootstrap variance of the combination,
    ``w = (v_J − c) / (v_S + v_J − 2c)`` clipped to ``[0, 1]`` (``v`` the variances, ``c`` the
    covariance of the two over ``num_resamples`` resamples of the base points; ``w = 1`` where both
    are constant). Both estimate the same index from the same simulations; the combination's bootstrap
    variance is never larger than the better one's (Saltelli's for small indices with small totals, Janon's
    for large ones). ``S1_conf``: the normal-quantile half-width of the combination's bootstrap;
    ``S1_weight``: ``w``."""
    from scipy import stats

    if not is_integer(num_resamples) or num_resamples < 50:
        raise ValueError(f"the combined estimator needs num_resamples >= 50 for its weights, got {num_resamples!r}")
    A, AB, B = _pick_freeze(y, D)
    k = np.random.default_rng(seed).integers(0, len(A), (num_resamples, len(A)))
    boot = np.stack([_first_order_saltelli(A[k], AB[k], B[k]), _first_order_janon(A[k], AB[k], B[k])])  # (2, n, D)
    dev = boot - boot.mean(axis=1, keepdims=True)
    vs, vj, c = (dev[0] ** 2).mean(0), (dev[1] ** 2).mean(0), (dev[0] * dev[1]).mean(0)
    den, w = vs + vj - 2 * c, np.ones(D)
    varies = den > 1e-300
    w[varies] = np.clip((vj - c)[varies] / den[varies], 0.0, 1.0)
    point = w * _first_order_saltelli(A, AB, B) + (1 - w) * _first_order_janon(A, AB, B)
    q = stats.norm.ppf(0.5 + conf_level / 2)
    return {"S1": point, "S1_conf": q * np.std(w * boot[0] + (1 - w) * boot[1], axis=0, ddof=1), "S1_weight": w}


def _check_first_order(first_order: str) -> None:
    if first_order not in _FIRST_ORDER:
        raise ValueError(f"first_order must be one of {', '.join(_FIRST_ORDER)}, got {first_order!r}")


def analyze_method2(
    g,
    conf_level: float = 0.95,
    seed: int = 0,
    num_resamples: int = 2,
    first_order: str = "saltelli",
    problem: dict | None = None,
) -> dict:
    """Method 2: one SALib analysis per seed row of ``g``, then the mean over seeds.

    The design is made of blocks of ``D + 2`` columns, one per base sample (SALib's order: ``A``,
    ``AB_1 … AB_D``, ``B``). Where a simulation did not converge, its block is left out of that
    seed's analysis (the remaining blocks are still a valid design; ``n_blocks_dropped`` counts
    them); a seed row with fewer than 2 complete blocks is left out whole and counted in
    ``n_failed``; ``n_seeds_used`` rows remain. ``S1``/``ST`` are the means, ``S1_std``/``ST_std``
    the spread (ddof 1) over seeds and ``S1_conf``/``ST_conf`` the half-width of the
    ``conf_level`` confidence interval of the mean, Student-t: ``t_{R-1} · std / √R`` (NaN with a
    single seed). ``S1_seeds``/``ST_seeds`` hold the per-seed values (the distribution of
    Algorithm 1). SALib's bootstrap does not enter these intervals; ``S1_boot_seeds``/
    ``ST_boot_seeds`` hold its per-seed half-widths (the sampling error of one seed's indices,
    meaningful with ``num_resamples`` of about 100 or more). ``first_order="combined"`` takes each
    seed's ``S1`` (and its bootstrap) from :func:`first_order_combined` instead of SALib.
    ``problem``: the SALib problem of the design's sampled columns
    (:meth:`jaxpd.studies.design.Design.problem`; default Table 1's).
    """
    _check_first_order(first_order)
    g = _as_g(g, problem)
    names = _problem(problem)["names"]
    D = len(names)
    blocks = g.reshape(len(g), -1, D + 2)  # (R, N, D + 2)
    complete = np.isfinite(blocks).all(axis=2)  # (R, N)
    ok = complete.sum(axis=1) >= 2
    if not ok.any():
        raise ValueError(f"no seed row of g has 2 complete Saltelli blocks (all {len(g)} rows hold NaN)")
    designs = [blocks[r][complete[r]].reshape(-1) for r in np.flatnonzero(ok)]
    per = [_salib(y, num_resamples, conf_level, seed, problem) for y in designs]
    if first_order == "combined":
        for y, p in zip(designs, per):
            p.update(first_order_combined(y, num_resamples, conf_level, seed, D))
    R = len(per)
    out = {"n_seeds_used": R, "n_failed": int((~ok).sum()), "n_blocks_dropped": int((~complete[ok]).sum())}
    for key in ("S1", "ST"):
        vals = np.array([p[key] for p in per])  # (R, D)
        std = vals.std(axis=0, ddof=1) if R > 1 else np.zeros(D)
        out[key] = _named(vals.mean(axis=0), problem)
        out[key + "_std"] = _named(std, problem)
        out[key + "_conf"] = _named(t_half_width(vals, conf_level), problem)
        out[key + "_seeds"] = {n: vals[:, j] for j, n in enumerate(names)}
        boot = np.array([p[key + "_conf"] for p in per])
        out[key + "_boot_seeds"] = {n: boot[:, j] for j, n in enumerate(names)}
    return out


def analyze_method1(
    g,
    conf_level: float = 0.95,
    seed: int = 0,
    num_resamples: int = 100,
    first_order: str = "saltelli",
    problem: dict | None = None,
) -> dict:
    """Method 1: average ``g`` over seeds per sample, then one SALib analysis whose
    ``S1_conf``/``ST_conf`` are SALib's bootstrap half-widths (normal quantile).
    ``first_order="combined"`` takes ``S1``, ``S1_conf`` (and ``S1_weight``) from
    :func:`first_order_combined` instead.

    Each sample is averaged over the seeds that converged there; ``n_failed`` counts the samples
    where some seed did not (their mean mixes fewer seeds). A sample without any converged seed
    raises ``ValueError``. ``problem`` as for :func:`analyze_method2`.
    """
    _check_first_order(first_order)
    g = _as_g(g, problem)
    finite = np.isfinite(g)
    counts = finite.sum(axis=0)
    if (counts == 0).any():
        bad = np.flatnonzero(counts == 0)
        raise ValueError(
            f"{len(bad)} samples have no converged seed (first: column {bad[0]}); "
            "Method 1 needs at least one per sample"
        )
    mean = np.where(finite, g, 0.0).sum(axis=0) / counts
    res = _salib(mean, num_resamples, conf_level, seed, problem)
    out = {"n_seeds_used": int(finite.any(axis=1).sum()), "n_failed": int((counts < len(g)).sum())}
    if first_order == "combined":
        res.update(first_order_combined(mean, num_resamples, conf_level, seed, _problem(problem)["num_vars"]))
        out["S1_weight"] = _named(res["S1_weight"], problem)
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        out[key] = _named(res[key], problem)
    return out


def convergence(g, Ns, Rs, conf_level: float = 0.95, problem: dict | None = None) -> dict:
    """Method 2's indices against the design size (first ``N' (D + 2)`` columns, all seeds) and
    against the number of seeds (first ``R'`` rows, all columns), for Fig. 4.

    Returns ``{"N", "C", "R": arrays, "by_N", "by_R": {"S1", "ST", "S1_conf", "ST_conf":
    {name: array}}, "R_all", "C_all": the full sizes held fixed in each
    sweep}``. Powers of two ``N'`` make each prefix exactly ``sample(N')``.
    """
    g = _as_g(g, problem)
    names = _problem(problem)["names"]
    D = len(names)
    N_max = g.shape[1] // (D + 2)
    Ns, Rs = [int(n) for n in Ns], [int(r) for r in Rs]
    if any(not 2 <= n <= N_max for n in Ns):
        raise ValueError(f"each N' must lie in [2, {N_max}] for g with {g.shape[1]} columns, got {Ns}")
    if any(not 1 <= r <= len(g) for r in Rs):
        raise ValueError(f"each R' must lie in [1, {len(g)}], got {Rs}")

    def collect(results):
        keys = ("S1", "ST", "S1_conf", "ST_conf")
        return {k: {n: np.array([res[k][n] for res in results]) for n in names} for k in keys}

    by_N = [analyze_method2(g[:, : n * (D + 2)], conf_level, problem=problem) for n in Ns]
    by_R = [analyze_method2(g[:r], conf_level, problem=problem) for r in Rs]
    return {
        "N": np.array(Ns),
        "C": np.array(Ns) * (D + 2),
        "R": np.array(Rs),
        "by_N": collect(by_N),
        "by_R": collect(by_R),
        "R_all": len(g),
        "C_all": g.shape[1],
    }


def _plus_minus(value: float, half_width: float) -> str:
    """``0.31 ± 0.05``; a half-width of 100 or more without decimals (``115.87 ± 177``)."""
    return f"{value:.2f} ± {half_width:.2f}" if abs(half_width) < 100 else f"{value:.2f} ± {half_width:.0f}"


def table(method1: dict, method2: dict, names=None, paper: bool | None = None) -> str:
    """Table B.1's layout, ours (± confidence half-width), with the paper's numbers beside them
    when ``paper`` (default: when ``names`` are Table 1's, :data:`NAMES`; the paper's numbers
    are those of its output g only). Each column is as wide as its widest entry, so large
    numbers keep it aligned."""
    names = NAMES if names is None else tuple(names)
    paper = names == NAMES if paper is None else paper
    rows = [["", "ours M1", "ours M2"] + (["paper M1", "paper M2"] if paper else [])]
    for n in names:
        for letter, key in (("T", "ST"), ("S", "S1")):
            row = [f"{letter}_{SYMBOLS.get(n, n)}"]
            row += [_plus_minus(m[key][n], m[key + "_conf"][n]) for m in (method1, method2)]
            row += [f"{PAPER[m][key][n]:.2f}" for m in ("method1", "method2")] if paper else []
            rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [r[0].ljust(widths[0] + 2) + "".join(v.rjust(w + 2) for v, w in zip(r[1:], widths[1:])) for r in rows]
    return "\n".join([lines[0], "-" * len(lines[0]), *lines[1:]])


def salib_model(run):
    """Wrap ``run(samples (C, 4)) -> g (R, C)`` as ``f(X) -> (C, R)`` for
    ``SALib.ProblemSpec.evaluate``: one output column per seed, so ``sp.analyze_sobol(
    calc_second_order=False)`` gives Method 2's per-seed indices (outputs ``Y1 … YR``)."""

    def f(X, *args, **kwargs):
        X = np.asarray(X, dtype=float)
        g = np.asarray(run(X, *args, **kwargs), dtype=float)
        if g.ndim != 2 or g.shape[1] != len(X):
            raise ValueError(f"run must return g of shape (R, {len(X)}), got {g.shape}")
        return g.T

    return f
