"""Fault injection: a running study is interrupted with Ctrl-C (SIGINT), then killed (SIGKILL),
then resumed; the result is bit-identical to the same study computed without interruption."""

import os
import signal
import subprocess
import sys
import time

import numpy as np

from jaxpd import Settings
from jaxpd.studies import sobol
from jaxpd.studies.runner import RunOptions, run_study

N, R, RINGS, CHUNK = 16, 4, 1, 8  # 384 simulations of 7 cells in 48 chunks: seconds, not minutes


def _start(out, env):
    cmd = [
        sys.executable,
        "-m",
        "jaxpd.cli",
        "sobol",
        "--N",
        str(N),
        "--R",
        str(R),
        "--rings",
        str(RINGS),
        "--chunk-size",
        str(CHUNK),
        "--out",
        str(out),
    ]
    # a background process may inherit SIGINT ignored: give the child the default handler
    return subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _chunks(out):
    return sorted((out / "study" / "chunks").glob("chunk_*.npz")) if (out / "study" / "chunks").exists() else []


def _wait_for(proc, out, n, timeout=120):
    t0 = time.monotonic()
    while len(_chunks(out)) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the study wrote no chunks"
        time.sleep(0.02)


def test_sigint_then_sigkill_then_resume_is_bit_identical(tmp_path):
    out = tmp_path / "study"
    env = dict(
        os.environ, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jit"), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0"
    )

    proc = _start(out, env)
    _wait_for(proc, out, 2)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    stopped = time.monotonic() - t0
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    assert "interrupted" in stderr and "run the same command again to resume" in stderr
    assert stopped < 20, stopped
    kept = _chunks(out)
    assert 2 <= len(kept) < 48, "interrupted before the end"
    stamps = {c.name: c.stat().st_mtime_ns for c in kept}

    proc = _start(out, env)  # resumes, then is killed without warning
    _wait_for(proc, out, len(kept) + 2)
    proc.kill()
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert len(_chunks(out)) < 48, "killed before the end"

    proc = _start(out, env)  # finishes what is left
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert len(_chunks(out)) == 48
    for c in kept:  # chunks written before an interruption are never recomputed
        assert c.stat().st_mtime_ns == stamps[c.name]

    reference = run_study(
        sobol.sample(N),
        np.arange(R),
        0.5,
        Settings(rings=RINGS),
        None,
        options=RunOptions(chunk_size=CHUNK, progress=False),
    )
    with np.load(out / "g.npz") as f:
        assert f["g"].tobytes() == np.asarray(reference.data["g"]).tobytes()
        np.testing.assert_array_equal(f["status"], reference.data["status"])


def test_progress_bar_counts_the_time_of_the_first_chunk():
    """A one-chunk study's bar starts with its chunk: the time and rate it shows are the chunk's,
    not 0 s and millions of simulations per second."""
    import time

    from jaxpd.studies.progress import Progress

    bar = Progress(8, 1, enabled=True)
    bar.computing(8)
    assert bar.bar is not None and bar.bar.n == 0 and bar.bar.total == 8
    time.sleep(0.05)
    bar.computed(8, 1)
    assert bar.bar.n == 8 and bar.bar.format_dict["elapsed"] >= 0.05
    bar.close()
    off = Progress(8, 1, enabled=False)
    off.computing(8)
    off.computed(8, 1)
    assert off.bar is None
