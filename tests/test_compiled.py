"""The compiled programs of a process (jaxpd/solve/compiled.py): the memory maps stay bounded
however many scene shapes a process meets, the persistent compile cache is where its variable
says, and the command line's parser is built without importing JAX (so ``jaxpd --help`` is quick).

The maps tests run in a fresh process: dropping the compiled programs there leaves the programs
of the other tests alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jaxpd import ParameterError
from jaxpd.solve import compiled

ROOT = Path(__file__).resolve().parent.parent
HAS_MAPS = Path("/proc/self/maps").exists()

SIZES = r"""
import json, os, sys
import numpy as np
from jaxpd import Params, Settings, draw_noise, hex_lattice, simulate
from jaxpd.solve.compiled import memory_maps, use_compile_cache
folder = use_compile_cache()
points = np.asarray(hex_lattice(4))
counts = []
for n in json.loads(sys.argv[1]):  # each size compiles its own programs
    noise = draw_noise(seed=0, n_cells=n, d=0.3)
    simulate(Params(delta=1.08, alpha=0.9, beta=0.5), noise, Settings(max_iterations=2000), positions=points[:n])
    counts.append(memory_maps())
print(json.dumps({"counts": counts, "cache": str(folder), "entries": len(os.listdir(folder))}))
"""


def _sizes_in_a_fresh_process(sizes, tmp_path, max_maps: str) -> dict:
    """Simulate one tiny scene of each cell count of ``sizes`` in a new process with
    ``JAXPD_MAX_MAPS=max_maps`` and a persistent cache in ``tmp_path``: its maps after each."""
    env = {compiled.MAPS_ENV: max_maps, compiled.CACHE_ENV: str(tmp_path / "cache")}
    return _last_json_line(SIZES, json.dumps(list(sizes)), env, tmp_path, 1800)


def _last_json_line(code: str, arg: str, env: dict, tmp_path, timeout: int):
    """Run ``code`` with ``arg`` in a fresh Python process (this checkout, CPU, ``env`` added, no
    outside compile cache): the JSON of its last line of output."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu", **env}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    out = subprocess.run(
        [sys.executable, "-c", code, arg], env=env, capture_output=True, text=True, cwd=tmp_path, timeout=timeout
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.splitlines()[-1])


@pytest.mark.skipif(not HAS_MAPS, reason="no /proc/self/maps to count")
def test_dropping_the_programs_before_each_run_keeps_the_maps_flat(tmp_path):
    """With the limit at 0 every run starts from no compiled program: the second size adds no
    maps (each size's programs alone add ~370 in 2-D, so without the bound this fails), and the
    persistent cache of JAXPD_COMPILE_CACHE received the programs."""
    got = _sizes_in_a_fresh_process([7, 8], tmp_path, "0")
    first, second = got["counts"]
    assert second - first <= 150, got
    assert Path(got["cache"]) == tmp_path / "cache" and got["entries"] >= 2


@pytest.mark.slow
@pytest.mark.skipif(not HAS_MAPS, reason="no /proc/self/maps to count")
def test_forty_sizes_in_one_process_stay_under_the_bound(tmp_path):
    """40 distinct scene sizes in one process, the limit 3,000 maps above the first run's count:
    the maps never pass the limit by more than one run's programs (1,000), where without the bound
    they would grow by ~370 a size (~15,000)."""
    probe = _sizes_in_a_fresh_process([6], tmp_path, "off")["counts"][0]
    limit = probe + 3000
    counts = _sizes_in_a_fresh_process(range(7, 47), tmp_path, str(limit))["counts"]
    assert len(counts) == 40
    assert max(counts) <= limit + 1000, counts
    assert any(b < a for a, b in zip(counts, counts[1:])), counts  # the programs were dropped, and the maps went


def test_the_limit_and_the_cache_folder_come_from_their_variables(monkeypatch, tmp_path):
    monkeypatch.setenv(compiled.MAPS_ENV, "off")
    assert compiled.maps_limit() is None and compiled.bound_compiled() is False
    monkeypatch.setenv(compiled.MAPS_ENV, "25000")
    assert compiled.maps_limit() == 25000
    monkeypatch.setenv(compiled.MAPS_ENV, "many")
    with pytest.raises(ParameterError, match="JAXPD_MAX_MAPS must be an integer >= 0 or 'off', got 'many'"):
        compiled.maps_limit()
    monkeypatch.delenv(compiled.MAPS_ENV)
    assert 0 < compiled.maps_limit() <= compiled.DEFAULT_MAPS
    monkeypatch.setenv(compiled.CACHE_ENV, "off")
    assert compiled.cache_folder() is None
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path / "here"))
    assert compiled.cache_folder() == tmp_path / "here"
    monkeypatch.delenv(compiled.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compiled.cache_folder() == tmp_path / "xdg" / "jaxpd" / "jax"


def test_the_command_line_turns_the_cache_on_before_it_runs(monkeypatch):
    """A refused command still starts with the cache on (it is set before anything runs);
    ``jaxpd design``, which compiles nothing, does not."""
    from jaxpd.cli import main

    calls = []
    monkeypatch.setattr(compiled, "use_compile_cache", lambda: calls.append(1))
    assert main(["simulate", "--rings", "0", "--out", "unused"]) == 2
    assert calls == [1]
    main(["design"])
    assert calls == [1]


COMPILES = r"""
import json, logging, re, sys
import jax
names = []

class Count(logging.Handler):
    def emit(self, record):
        found = re.search(r"Finished XLA compilation of (\S+)", record.getMessage())
        names.extend([found.group(1)] if found else [])

logging.getLogger("jax").addHandler(Count(level=logging.WARNING))
jax.config.update("jax_log_compiles", True)
from jaxpd.cli import main
rc = main(["simulate", "--rings", "1", "--out", sys.argv[1]])
print(json.dumps({"rc": rc, "programs": names}))
"""


def test_a_small_simulate_compiles_only_the_simulation(tmp_path):
    """``jaxpd simulate`` of the 1-ring scene, in a fresh process (what other tests compiled
    would hide this run's compiles), compiles one program: the simulation's ``_start`` (its
    slots suffice, so no ``_resume``); the summary and the picture read host copies, so no NumPy
    reduction of a JAX array compiles a program of its own."""
    counted = _last_json_line(COMPILES, str(tmp_path / "out"), {compiled.CACHE_ENV: "off"}, tmp_path, 600)
    assert counted == {"rc": 0, "programs": ["jit(_start)"]}


def test_a_dask_worker_turns_the_cache_on(monkeypatch):
    dask_worker = pytest.importorskip("jaxpd.studies.dask_worker")
    calls = []
    monkeypatch.setattr(compiled, "use_compile_cache", lambda: calls.append(1))
    dask_worker.Float64().setup()
    assert calls == [1]


def test_the_parser_is_built_without_jax_and_float64_is_still_on(tmp_path):
    """``import jaxpd.cli``, its parser and ``jaxpd design`` (which compiles nothing) import no JAX
    (``jaxpd --help`` does not pay for it); a JAX array made afterwards is float64, as importing
    jaxpd promises."""
    code = (
        "import contextlib, io, sys, jaxpd.cli\n"
        "jaxpd.cli._parser()\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    jaxpd.cli.main(['design'])\n"
        "print('jax' in sys.modules)\n"
        "import jax.numpy as jnp\n"
        "from jaxpd import Settings, simulate\n"
        "print(jnp.ones(1).dtype)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}
    env.pop("JAX_ENABLE_X64", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["False", "float64"]


def test_every_public_name_loads_from_its_home():
    """``jaxpd.NAME`` is the object of the module ``_HOMES`` names, for every name of ``__all__``,
    and the type checkers' imports of ``jaxpd/__init__.py`` name the same homes."""
    import ast
    import importlib

    import jaxpd

    assert set(jaxpd.__all__) == set(jaxpd._HOMES)
    for name, home in jaxpd._HOMES.items():
        assert getattr(jaxpd, name) is getattr(importlib.import_module(home, "jaxpd"), name), name
    tree = ast.parse((ROOT / "jaxpd" / "__init__.py").read_text())
    declared = {
        a.name: "." + n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level for a in n.names
    }
    assert {k: v for k, v in declared.items() if k != "__version__"} == jaxpd._HOMES
    with pytest.raises(AttributeError, match="no attribute 'simulatee'"):
        jaxpd.simulatee


def test_maps_the_drop_cannot_free_do_not_make_every_run_recompile(monkeypatch):
    """A process whose maps stay past the limit after a drop (other libraries' code) drops its
    programs again only once they have grown by min(limit, 5000) maps, not before every run."""
    counts = iter([21_000, 20_500, 21_000, 25_400, 25_600, 20_700])  # before a run, or just after a drop
    monkeypatch.setattr(compiled, "memory_maps", lambda: next(counts))
    monkeypatch.setitem(compiled._LEFT, "maps", 0)
    dropped = []
    monkeypatch.setattr(compiled.jax, "clear_caches", lambda: dropped.append(1))
    monkeypatch.setenv(compiled.MAPS_ENV, "20000")
    assert [compiled.bound_compiled() for _ in range(4)] == [True, False, False, True]
    assert len(dropped) == 2


@pytest.mark.parametrize(
    "error, code",
    [("jaxpd.inference.calibrate.CalibrationError", 3), ("jaxpd.studies.chunks.StudyError", 2), ("ValueError", None)],
)
def test_the_command_line_still_maps_each_error_to_its_exit_code(monkeypatch, capsys, error, code):
    """The errors the command line catches without importing their modules up front still give
    their exit codes (3: the computation's result is undefined; 2: refused), and others propagate."""
    import importlib

    import jaxpd.cli as cli

    module, _, name = error.rpartition(".")
    kind = getattr(importlib.import_module(module), name) if module else ValueError

    def fail(args):
        raise kind("what went wrong")

    monkeypatch.setattr(compiled, "use_compile_cache", lambda: None)
    monkeypatch.setitem(cli._COMMANDS, "design", (cli._COMMANDS["design"][0], fail))
    monkeypatch.setattr(cli, "_WITHOUT_JAX", ())
    if code is None:
        with pytest.raises(ValueError):
            cli.main(["design"])
    else:
        assert cli.main(["design"]) == code
        assert capsys.readouterr().err == "jaxpd design: error: what went wrong\n"
