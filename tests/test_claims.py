"""Several processes on one study folder without jax.distributed: chunks are claimed, so the
processes share the work instead of repeating it, and a crashed claim expires."""

import json
import os
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np

from jaxpd import Settings
from jaxpd.studies.runner import RunOptions, run_study

TINY = Settings(rings=1)  # 7 cells
SAMPLES = np.array(
    [
        [1.08, 0.5, 0.5, 0.1],
        [1.15, 0.3, 1.0, 0.9],
        [1.01, 0.9, 0.0, 0.5],
        [1.08, 0.5, 0.5, 0.7],
        [1.12, 0.7, 0.3, 0.2],
        [1.05, 0.4, 0.8, 0.3],
    ]
)
SEEDS = list(range(6))


def test_two_processes_on_one_folder_compute_every_chunk_once(tmp_path):
    out = tmp_path / "study"
    script = textwrap.dedent(f"""
        import json, sys, numpy as np
        from jaxpd import Settings
        from jaxpd.studies.runner import RunOptions, run_study
        r = run_study(np.array({SAMPLES.tolist()}), {SEEDS}, 0.5, Settings(rings=1), r"{out}",
                      options=RunOptions(chunk_size=2, progress=False, workers=1))
        print(json.dumps({{"computed": r.computed_chunks, "complete": r.complete}}))
        np.save(sys.argv[1], r.data["g"])
    """)
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", script, str(tmp_path / f"g{i}.npy")],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    outputs = [p.communicate(timeout=600) for p in procs]
    for p, (stdout, stderr) in zip(procs, outputs):
        assert p.returncode == 0, stderr[-3000:]
    reports = [json.loads(o[0].strip().splitlines()[-1]) for o in outputs]
    n_chunks = len(SAMPLES) * len(SEEDS) // 2
    assert all(r["complete"] for r in reports)
    assert sum(r["computed"] for r in reports) == n_chunks  # every chunk computed once, by one of them
    assert not list((out / "chunks").glob("*.claim"))
    alone = run_study(SAMPLES, SEEDS, 0.5, TINY, tmp_path / "alone", options=RunOptions(chunk_size=2, progress=False))
    for i in range(2):
        np.testing.assert_array_equal(np.load(tmp_path / f"g{i}.npy"), alone.data["g"])


def test_a_crashed_claim_expires(tmp_path):
    out = tmp_path / "study"
    (out / "chunks").mkdir(parents=True)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)  # a process that has ended
    host = socket.gethostname()
    (out / "chunks" / "chunk_00000.claim").write_text(json.dumps({"host": host, "pid": pid, "time": time.time()}))
    # a claim of a live process on another host, older than the timeout, expires too
    (out / "chunks" / "chunk_00001.claim").write_text(
        json.dumps({"host": host + "-elsewhere", "pid": os.getpid(), "time": time.time() - 10.0})
    )
    r = run_study(SAMPLES[:2], [0], 0.5, TINY, out, options=RunOptions(chunk_size=1, progress=False, claim_timeout=5.0))
    assert r.complete and r.computed_chunks == 2
    assert not list((out / "chunks").glob("*.claim"))
