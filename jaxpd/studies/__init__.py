"""Many simulations: the Table 1 design, the checkpointed chunked runner and its fingerprints,
seed statistics, the stochastic Sobol analysis (fixed and adaptive) and the sweeps of
Figs. 5–6. Built on :mod:`jaxpd.solve`; nothing in the physics imports it."""
