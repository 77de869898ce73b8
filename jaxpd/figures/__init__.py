"""Pictures drawn from arrays and records: populations, animations, Figs. 5–6, Sobol
convergence, calibration and posteriors. No module here runs a study; studies call them."""
