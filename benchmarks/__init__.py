"""The benchmarks: each script a module of this package, run from the repository root as
``python -m benchmarks.NAME [args]`` (``python -m benchmarks.run_all --list`` names them all).
They import each other as ``benchmarks.common``, ``benchmarks.tables`` and jaxpd as the
installed (editable) package; run from the root, ``python -m`` puts the checkout first, so a
script measures the code beside it."""
