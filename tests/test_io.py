"""Output files: atomic (never half-written), with ordinary permissions, folders checked first."""

import os
import stat

import numpy as np
import pytest
from matplotlib.figure import Figure

from jaxpd import ParameterError
from jaxpd.io import atomic_path, check_output_dir, save_figure, write_json, write_npz


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_files_get_the_umask_permissions_not_0600(tmp_path):
    old = os.umask(0o022)
    try:
        paths = [write_json(tmp_path / "a.json", {"x": 1}), write_npz(tmp_path / "a.npz", x=np.zeros(2))]
        fig = Figure()
        fig.subplots().plot([0, 1])
        paths.append(save_figure(fig, tmp_path / "a.png"))
    finally:
        os.umask(old)
    for p in paths:
        assert _mode(p) == 0o644, (p, oct(_mode(p)))


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")

    class Broken(Figure):
        def savefig(self, fname, **kwargs):
            with open(fname, "wb") as f:
                f.write(b"half")
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        save_figure(Broken(), target)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "anim.gif") as tmp:
            assert tmp.endswith(".gif")  # writers pick the format from the suffix
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]


def test_output_folder_is_checked_before_any_work(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ParameterError, match="--out .* is a file"):
        check_output_dir(tmp_path / "file")
    with pytest.raises(ParameterError, match="--figures .* cannot be written"):
        check_output_dir(tmp_path / "file" / "below", "figures")
    assert check_output_dir(tmp_path / "new" / "deep").is_dir()


def test_importing_jaxpd_leaves_the_matplotlib_backend_alone(tmp_path):
    """Every module that draws (and the CLI) imports without choosing a backend; x64 is the one
    process-wide setting, and it is documented."""
    import subprocess
    import sys

    code = (
        "import matplotlib; matplotlib.use('svg'); "
        "import jaxpd, jaxpd.figures.plots, jaxpd.figures.animation, jaxpd.figures.sobol, jaxpd.studies.sweeps, "
        "jaxpd.studies.sobol_study, jaxpd.cli, jaxpd.cli.simulate, jaxpd.cli.sobol, jaxpd.cli.calibrate, jax; "
        "print(matplotlib.get_backend(), jax.config.jax_enable_x64)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
    )
    assert out.stdout.split() == ["svg", "True"]
