"""jaxpd's version, in a module of its own so that every layer can name it (the studies' fingerprints
and manifests record it) without importing the package's front door."""

__version__ = "0.1.0"
