"""What the solver takes for the samples of a study design (:class:`jaxpd.studies.design.Design`):
the columns mapped to δ, α, β, the death fraction per sample and the material's constants,
and the dying counts behind the surviving fraction."""

from __future__ import annotations

import numpy as np

from ..model.params import Settings
from .design import TABLE1, Design

__all__ = ["design_jobs", "dying_counts"]


def design_jobs(design: Design, samples, d: float, settings: Settings):
    """What the solver takes for the samples of ``design``: ``(settings, samples (C, 3) of δ, α, β,
    d per sample or None, material constants per sample or None)``. Fixed material constants
    enter the settings (static: one compile per study all the same); varied ones go per job;
    ``None`` where nothing varies, so Table 1's studies run exactly as before."""
    import dataclasses

    if design.is_table1:
        return settings, samples, None, None
    fixed = design.fixed_values()
    constants = {k: fixed[k] for k in ("E", "nu", "s_max") if k in fixed}
    if constants:
        settings = dataclasses.replace(settings, material=dataclasses.replace(settings.material, **constants)).validate()
    values = design.inputs(samples, d, settings.material)
    job_samples = np.column_stack([values["delta"], values["alpha"], values["beta"]])
    job_d = values["d"] if "d" in design.names else None
    varied = {k: values[k] for k in ("E", "nu", "s_max") if k in design.names}
    return settings, job_samples, job_d, varied or None


def dying_counts(samples, d: float, n_cells: int, design: Design = TABLE1) -> np.ndarray:
    """The number of dying cells of each sample ``(C,)``: ``round(d N)`` (as the noise draws them,
    :func:`jaxpd.model.scene.draw_noise`) at the sample's own ``d`` where the design varies it."""
    if "d" in design.columns:
        ds = np.asarray(samples, float)[:, design.columns.index("d")]
    else:
        ds = np.full(len(samples), design.fixed_values().get("d", d), float)
    return np.array([int(round(float(x) * n_cells)) for x in ds])
