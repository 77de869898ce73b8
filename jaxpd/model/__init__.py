"""What a simulation is: parameters and settings, packings and noise, neighbour lists, the force
law, the deformation gradient and the status of a result (paper Sections 2.1–2.2, Appendix A).

Nothing here relaxes, loops over load steps or knows about studies: these modules are the bottom
of the package, importing only :mod:`jaxpd.checks`."""
