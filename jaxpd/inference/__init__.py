"""What is learned from simulations: emulators (Gaussian process, surrogates), emulated Sobol
indices and DGSM, calibration of α and its posterior (with the Metropolis sampler)."""
