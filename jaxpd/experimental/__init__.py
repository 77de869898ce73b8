"""Experimental parts of jaxpd, kept because the simulator runs them, not recommended.

:mod:`jaxpd.experimental.relaxation` switches on the differentiable relaxation
(``Settings(removal_window=w, horizon_edge=ε)``: the removal fade and the smooth horizon edge,
whose weights :mod:`jaxpd.model.weights` computes), which ``calibrate(method="relaxed")``
differentiates through. The relaxed calibration is a
measured dead end: the seed-mean AD derivative ``∂g/∂α`` of the relaxed model vanishes (0 to
machine precision, against a slope of the seed mean of 0.4–0.5), because every load step
measures the horizon afresh and the final equilibrium belongs to the survivors alone, so α
reaches ``g`` only through discrete choices of the path that a fade does not make
differentiable (docs/calibration.md; ``benchmarks/relaxation.py``). With
``w = ε = 0`` (the defaults) the weights are 1 and the model is the paper's.

No module outside this package imports it: the core computes nothing of the relaxation unless
the settings ask for it.
"""
