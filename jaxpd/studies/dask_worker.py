"""The set-up of every Dask worker of a study (imported only when a ``distributed.Client`` is
given, so jaxpd itself does not need Dask): :class:`Float64`, registered by
:func:`jaxpd.studies.executors.prepare`, runs on every worker, those of now and those that join
later, before its first task."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["Float64"]


class Float64(WorkerPlugin):
    """Import jaxpd in the worker (which turns on float64, ``jax_enable_x64``: the model's
    default precision, which its tolerance needs) and check it, before the worker's first trace."""

    name = "jaxpd-float64"
    idempotent = True

    def setup(self, worker=None):
        import importlib

        import jax

        # the package itself, in this fresh process: its __init__ is the one place that turns float64 on
        importlib.import_module("jaxpd")
        importlib.import_module("jaxpd.solve.compiled").use_compile_cache()  # a joining worker reads, not compiles

        if not jax.config.jax_enable_x64:
            raise RuntimeError("float64 (jax_enable_x64) could not be turned on in this Dask worker")
