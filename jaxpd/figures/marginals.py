"""The marginals of a sampled posterior over a design's names: per name, the histogram of the draws
beside the prior's density, the median and the 90% interval, and a name the observations do not
inform marked as such (the record's ``identification``)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..io import save_figure
from ..model.inputs import SYMBOLS

__all__ = ["plot_marginals"]

_COLUMNS = 3  # panels per row


def _panel(ax, post, i, name, prior, identified):
    """One name's panel: posterior histogram, prior density, median and interval."""
    lo, hi = prior["box"]
    ax.hist(post.samples[:, i], bins=40, range=(lo, hi), density=True, color="#4C9BE8", alpha=0.7, label="posterior")
    ax.plot(prior["density"]["x"], prior["density"]["p"], "k--", lw=1.2, label="prior")
    a, b = post.ci90[name]
    ax.axvspan(a, b, color="#4C9BE8", alpha=0.12)
    ax.axvline(post.median[name], color="#1F5FA8", lw=1.2)
    ratio = post.sd[name] / post.prior_sd[name]
    verdict = "" if identified else ": not identified"
    ax.set_title(
        f"{SYMBOLS.get(name, name)} {post.median[name]:.3g} [{a:.3g}, {b:.3g}]\nsd/prior sd {ratio:.2f}{verdict}",
        fontsize=8,
        color="k" if identified else "#C0392B",
    )
    ax.set_xlim(lo, hi)
    ax.set_xlabel(SYMBOLS.get(name, name))


def plot_marginals(post, path):
    """Write the marginals of ``post`` (a sampled :class:`jaxpd.inference.result.Posterior` whose
    ``likelihood`` holds each name's ``prior`` with its density, as
    :func:`jaxpd.inference.design_posterior.posterior_from_emulator` gives it) to ``path``; returns ``path``."""
    k = len(post.names)
    rows, cols = -(-k // _COLUMNS), min(k, _COLUMNS)
    fig = Figure(figsize=(3.2 * cols, 2.7 * rows), constrained_layout=True)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    verdicts = post.likelihood.get("identification", {}).get("names", {})
    for i, name in enumerate(post.names):
        identified = verdicts.get(name, {}).get("identified", True)
        _panel(axes[i], post, i, name, post.likelihood["prior"][name], identified)
    for ax in axes[k:]:
        ax.set_axis_off()
    axes[0].set_ylabel("density")
    axes[0].legend(fontsize=7)
    save_figure(fig, path, dpi=100)
    return path
