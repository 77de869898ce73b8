"""Batched studies: one call for R seeds × C samples, chunks that resume, devices and processes."""

import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from jaxpd import Noise, Params, Settings, Status, noises_for_seeds, simulate, simulate_batch
from jaxpd.model.params import ParameterError
from jaxpd.studies.runner import RunOptions, StudyError, run_study

TINY = Settings(rings=1)  # 7 cells
SAMPLES = np.array(
    [[1.08, 0.5, 0.5, 0.1], [1.15, 0.3, 1.0, 0.9], [1.01, 0.9, 0.0, 0.5], [1.08, 0.5, 0.5, 0.7], [1.12, 0.7, 0.3, 0.2]]
)
SEEDS = [0, 1, 2]
Q4 = RunOptions(chunk_size=4, lanes=4, progress=False)  # chunks of 4 on a queue of 4 lanes


@pytest.fixture(scope="module")
def batch():
    return simulate_batch(SAMPLES, noises_for_seeds(SEEDS, 7, 0.5), TINY)  # the default layout: cores on a CPU


def test_batch_has_seed_and_sample_axes_and_matches_single_runs(batch):
    assert batch.result.g.shape == (3, 5)
    noises = noises_for_seeds(SEEDS, 7, 0.5)
    for r, c in [(0, 0), (2, 1), (1, 4)]:
        single = simulate(Params(*SAMPLES[c, :3]), Noise(noises.omega[r], noises.dying[r]), TINY)
        assert int(single.status) == int(batch.result.status[r, c])
        if Status.of(single.status).ok:
            assert abs(float(single.g) - float(batch.result.g[r, c])) < 1e-4


def test_every_sample_of_a_seed_sees_the_same_noise(batch):
    """Algorithm 1: samples 0 and 3 differ only in the dummy, so they give identical g."""
    g = np.asarray(batch.result.g)
    np.testing.assert_array_equal(g[:, 0], g[:, 3])
    assert len(set(np.round(g[:, 1], 12))) == 3  # and the seeds do differ


@pytest.fixture(scope="module")
def queued():
    return simulate_batch(SAMPLES, noises_for_seeds(SEEDS, 7, 0.5), TINY, lanes=4)


def test_flatten_design_is_seed_major():
    from jaxpd.solve.batch import flatten_design

    noises = noises_for_seeds(SEEDS, 7, 0.5)
    params, noise = flatten_design(SAMPLES, noises)
    C = len(SAMPLES)
    for r in range(len(SEEDS)):
        for c in range(C):
            job = r * C + c
            assert tuple(float(v[job]) for v in params) == tuple(SAMPLES[c, :3])
            np.testing.assert_array_equal(noise.omega[job], noises.omega[r])
            np.testing.assert_array_equal(noise.dying[job], noises.dying[r])
    with pytest.raises(ParameterError, match="noises"):
        flatten_design(SAMPLES, Noise(noises.omega[0], noises.dying[0]))


def test_layout_and_utilisation_are_reported(batch, queued):
    assert batch.layout == "cores" and batch.lanes == 1 and batch.lane_utilisation == 1.0
    assert 1 <= batch.workers <= os.cpu_count() and 0.0 < batch.core_utilisation <= 1.05
    assert queued.layout == "queue" and queued.lanes == 4
    assert 0.7 < queued.lane_utilisation <= 1.0


def test_layouts_agree_and_the_cores_layout_does_not_depend_on_its_workers(batch, queued):
    """The cores layout runs every job as the same computation whichever thread takes it: bit
    for bit the same numbers for 1 and 2 workers; the queue fuses the same physics differently,
    which moves g only by rounding (the model's path dependence amplifies it to ~1e-5)."""
    one = simulate_batch(SAMPLES, noises_for_seeds(SEEDS, 7, 0.5), TINY, layout="cores", workers=1)
    two = simulate_batch(SAMPLES, noises_for_seeds(SEEDS, 7, 0.5), TINY, layout="cores", workers=2)
    assert one.workers == 1 and two.workers == 2
    for field in ("g", "status", "dr_iterations", "positions"):
        np.testing.assert_array_equal(np.asarray(getattr(one.result, field)), np.asarray(getattr(two.result, field)))
    np.testing.assert_array_equal(np.asarray(batch.result.status), np.asarray(queued.result.status))
    np.testing.assert_allclose(np.asarray(batch.result.g), np.asarray(queued.result.g), atol=1e-4, equal_nan=True)


def test_layout_arguments_are_checked():
    noises = noises_for_seeds([0], 7, 0.5)
    with pytest.raises(ParameterError, match="layout"):
        simulate_batch(SAMPLES[:1], noises, TINY, layout="gpu")
    with pytest.raises(ParameterError, match="lanes"):
        simulate_batch(SAMPLES[:1], noises, TINY, layout="cores", lanes=4)
    with pytest.raises(ParameterError, match="workers"):
        simulate_batch(SAMPLES[:1], noises, TINY, workers=0)


def test_bad_samples_are_refused():
    with pytest.raises(ParameterError, match="samples"):
        simulate_batch(np.zeros((3, 2)), noises_for_seeds([0], 7, 0.5), TINY)
    with pytest.raises(ParameterError, match="alpha"):
        simulate_batch(np.array([[1.08, 1.6, 0.0]]), noises_for_seeds([0], 7, 0.5), TINY)


def test_study_resumes_bit_identically_and_refuses_foreign_checkpoints(tmp_path, batch):
    out = tmp_path / "study"
    first = run_study(SAMPLES, SEEDS, 0.5, TINY, out, options=Q4)
    assert first.complete and first.computed_chunks == 4
    (out / "chunks" / "chunk_00002.npz").unlink()  # as if interrupted before that chunk
    again = run_study(SAMPLES, SEEDS, 0.5, TINY, out, options=Q4)
    assert again.computed_chunks == 1
    for key in first.data:
        np.testing.assert_array_equal(first.data[key], again.data[key])
    np.testing.assert_allclose(first.data["g"], np.asarray(batch.result.g), atol=1e-4)
    with pytest.raises(StudyError, match="different arguments"):
        run_study(SAMPLES, [0, 1, 5], 0.5, TINY, out, options=Q4)
    # resuming in another layout would mix numbers that differ by rounding: refused, and said
    with pytest.raises(StudyError, match=r"layout queue\(lanes=4, devices=1\) against cores"):
        run_study(SAMPLES, SEEDS, 0.5, TINY, out, options=RunOptions(chunk_size=4, progress=False))
    (out / "chunks" / "chunk_00001.npz").write_bytes(b"not an npz")
    with pytest.raises(StudyError, match="damaged"):
        run_study(SAMPLES, SEEDS, 0.5, TINY, out, options=Q4)


def test_tampered_chunk_is_refused(tmp_path):
    out = tmp_path / "study"
    run_study(SAMPLES[:2], [0], 0.5, TINY, out, options=RunOptions(chunk_size=2, progress=False))
    path = out / "chunks" / "chunk_00000.npz"
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["g"] = arrays["g"] + 1.0
    np.savez(path, **arrays)
    with pytest.raises(StudyError, match="checksum"):
        run_study(SAMPLES[:2], [0], 0.5, TINY, out, options=RunOptions(chunk_size=2, progress=False))


def test_processes_share_the_chunks(tmp_path):
    out = tmp_path / "study"
    part = run_study(SAMPLES, SEEDS, 0.5, TINY, out, options=RunOptions(chunk_size=4, progress=False), process=(1, 2))
    assert not part.complete and part.computed_chunks == 2
    assert np.all(part.data["status"][0, :4] == -1)  # chunk 0 belongs to process 0
    rest = run_study(SAMPLES, SEEDS, 0.5, TINY, out, options=RunOptions(chunk_size=4, progress=False), process=(0, 2))
    assert rest.complete and rest.computed_chunks == 2


def test_two_devices_give_the_same_numbers(batch, tmp_path):
    script = textwrap.dedent(f"""
        import numpy as np, jax
        from jaxpd import Settings, noises_for_seeds, simulate_batch
        assert len(jax.devices()) == 2
        b = simulate_batch(np.array({SAMPLES.tolist()}), noises_for_seeds({SEEDS}, 7, 0.5), Settings(rings=1), lanes=4)
        assert len(b.loop_iterations) == 2
        np.save("g.npy", np.asarray(b.result.g))
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    g2 = np.load(tmp_path / "g.npy")
    np.testing.assert_allclose(g2, np.asarray(batch.result.g), atol=1e-4, equal_nan=True)


def test_two_processes_with_jax_distributed_share_a_study(batch, tmp_path):
    """Multi-controller JAX on one machine: two processes joined by ``jax.distributed.initialize``
    run the same ``run_study`` into one folder; each computes its own chunks (by
    ``jax.process_index()``), and together they give the numbers of one process."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    out = tmp_path / "study"
    script = textwrap.dedent(f"""
        import sys
        import jax
        jax.distributed.initialize(coordinator_address="127.0.0.1:{port}", num_processes=2,
                                   process_id=int(sys.argv[1]), initialization_timeout=120)
        assert jax.process_count() == 2 and jax.process_index() == int(sys.argv[1])
        import numpy as np
        from jaxpd import Settings
        from jaxpd.studies.runner import RunOptions, run_study
        r = run_study(np.array({SAMPLES.tolist()}), {SEEDS}, 0.5, Settings(rings=1), r"{out}",
                      options=RunOptions(chunk_size=4, progress=False, lanes=4))
        print("computed", r.computed_chunks, "of", r.n_chunks)
        jax.distributed.shutdown()
    """)
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", script, str(i)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
        )
        for i in range(2)
    ]
    outputs = [p.communicate(timeout=600) for p in procs]
    for p, (stdout, stderr) in zip(procs, outputs):
        assert p.returncode == 0, stderr[-3000:]
    # 15 jobs in chunks of 4: process 0 takes chunks 0 and 2, process 1 chunks 1 and 3
    assert [o[0].split()[1] for o in outputs] == ["2", "2"]
    whole = run_study(SAMPLES, SEEDS, 0.5, TINY, out, options=Q4, process=(0, 1))
    assert whole.complete and whole.computed_chunks == 0
    np.testing.assert_allclose(whole.data["g"], np.asarray(batch.result.g), atol=1e-4, equal_nan=True)
