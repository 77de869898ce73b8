"""The differentiable relaxation of the paper's model: how to ask for it.

The relaxation makes every discrete event of a simulation continuous: a dying cell fades out of
its bonds while ``1 + g`` crosses ``[α − w/2, α + w/2]`` (the removal window ``w``), and new
bonds enter the horizon over a relative edge ``ε``. The weights themselves are part of the
model (:mod:`jaxpd.model.weights`), which computes nothing of them unless the settings ask; this
module only builds those settings. ``calibrate(method="relaxed")`` differentiates through them.
"""

from __future__ import annotations

import dataclasses

from ..model.params import Settings

__all__ = ["relaxed_settings"]


def relaxed_settings(
    settings: Settings = Settings(), *, removal_window: float = 0.1, horizon_edge: float = 0.05
) -> Settings:
    """``settings`` with the differentiable relaxation switched on (validated): a removal window
    ``w`` in ``[0, 2)`` (below ``2 α`` of every sample) and a horizon edge ``ε`` in ``[0, 1)``;
    both 0 give the paper's model back."""
    return dataclasses.replace(settings, removal_window=removal_window, horizon_edge=horizon_edge).validate()
