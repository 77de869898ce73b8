"""The serial NumPy baseline (benchmarks/numpy_baseline.py): independent of JAX and jaxpd, same
scene and noise as jaxpd.model.scene, and the same model as jaxpd.simulate on a 19-cell scene."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BASELINE = Path(__file__).resolve().parents[1] / "benchmarks" / "numpy_baseline.py"


@pytest.fixture(scope="module")
def nb():
    spec = importlib.util.spec_from_file_location("numpy_baseline", BASELINE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["numpy_baseline"] = module
    spec.loader.exec_module(module)
    return module


def test_imports_without_jax():
    code = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('numpy_baseline', {str(BASELINE)!r})\n"
        "m = importlib.util.module_from_spec(spec); sys.modules['numpy_baseline'] = m; spec.loader.exec_module(m)\n"
        "s = m.Settings(rings=1)\n"
        "out = m.simulate_numpy(m.Params(1.08, 0.5, 0.5), m.draw_noise(0, 7, 0.5), s)\n"
        "assert out['status'] == 'converged', out['status']\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('jax', 'jaxlib', 'jaxpd'))\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_scene_matches_jaxpd(nb):
    from jaxpd.model import packing, scene

    for rings in (1, 2, 5):
        a, b = nb.hex_lattice(rings, 5.0), packing.hex_lattice(rings, 5.0)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for seed, n, d in ((0, 19, 0.5), (7, 91, 0.3), (123, 37, 1.0)):
        a, b = nb.draw_noise(seed, n, d), scene.draw_noise(seed, n, d)
        assert np.array_equal(a.omega, b.omega) and np.array_equal(a.dying, b.dying)


def test_agrees_with_jaxpd(nb):
    from jaxpd import Params, Settings, draw_noise, simulate

    params, settings = Params(1.08, 0.5, 0.5), Settings(rings=2)
    noise = draw_noise(3, 19, 0.5)
    ref = simulate(params, noise, settings)
    out = nb.simulate_numpy(nb.Params(1.08, 0.5, 0.5), nb.draw_noise(3, 19, 0.5), nb.Settings(rings=2))
    assert out["status"] == "converged" and int(ref.status) == 0
    assert abs(out["g"] - float(ref.g)) < 1e-4
    # jaxpd's Params, Noise and Settings are read by field name, with the same result.
    again = nb.simulate_numpy(params, noise, settings)
    assert again["g"] == out["g"] and again["dr_iterations"] == out["dr_iterations"]
