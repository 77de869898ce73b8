"""How a simulation is solved: adaptive dynamic relaxation, the rules that end a relaxation, the
death process load step by load step, implicit derivatives, and the two layouts that run many
simulations (the lean loop on every core, the wide queue for accelerators).

Imports :mod:`jaxpd.model` only. With :mod:`jaxpd.model` it is the physics: the study
fingerprint hashes these two folders."""
