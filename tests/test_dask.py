"""Studies on an executor (jaxpd.studies.executors): a Dask LocalCluster of two worker processes
on the 19-cell scene gives the local run's numbers bit for bit, survives a worker killed without
warning, resumes after the driver stops, and refuses a scheduler it cannot reach; a
concurrent.futures pool does the same work; a chunk whose workers keep dying stops the study
with an error naming it; fewer chunks than workers is said, and the bar's rate counts the wait;
a cluster that speaks TLS runs a study and refuses a client without its certificate."""

import concurrent.futures
import dataclasses
import os
import re
import signal
import time

import numpy as np
import pytest

distributed = pytest.importorskip(
    "distributed", reason="Dask (distributed) is not installed: pip install 'jaxpd[dask]'"
)

from jaxpd import Settings  # noqa: E402
from jaxpd.studies import chunks, executors, sobol  # noqa: E402
from jaxpd.studies.runner import RunOptions, StudyError, StudyInterrupted, run_study  # noqa: E402

SMALL = Settings(rings=2)  # 19 cells
SAMPLES = sobol.sample(2)  # 12 Saltelli samples
SEEDS = [0, 1]
CHUNK = 4  # 24 simulations in 6 chunks


def _opts(**knobs) -> RunOptions:
    return RunOptions(chunk_size=CHUNK, progress=False, **knobs)


@pytest.fixture(scope="module")
def reference():
    return run_study(SAMPLES, SEEDS, 0.5, SMALL, None, options=_opts())


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    )
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _same(result, reference):
    assert result.complete
    for key in ("g", "status", "load_steps", "dr_iterations", "F"):
        assert np.asarray(result.data[key]).tobytes() == np.asarray(reference.data[key]).tobytes(), key


def _writes(monkeypatch, after=None):
    """Count the chunk files the driver writes (``after(n)`` runs once the n-th is on disk)."""
    written = []
    real = chunks.write_npz

    def counting(path, **arrays):
        out = real(path, **arrays)
        written.append(path.name)
        if after is not None:
            after(len(written))
        return out

    monkeypatch.setattr(chunks, "write_npz", counting)
    return written


def _leftovers(out):
    return [p.name for p in out.rglob("*") if p.name.startswith(".") or p.suffix in (".tmp", ".claim")]


def test_a_local_cluster_gives_the_local_numbers_and_records_its_workers(client, reference, tmp_path, monkeypatch):
    written = _writes(monkeypatch)
    r = run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts(executor=client, workers=1))
    _same(r, reference)
    assert r.computed_chunks == 6 and sorted(written) == sorted(set(written)) and len(written) == 6
    import json

    record = json.loads((tmp_path / "s" / "study.json").read_text())
    assert record["executor"]["kind"] == "dask" and len(record["executor"]["workers"]) == 2
    assert record["executor"]["hosts"] and sum(record["executor"]["chunks_by_host"].values()) == 6
    assert r.executor["kind"] == "dask" and not _leftovers(tmp_path / "s")
    again = run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts())
    assert again.computed_chunks == 0  # the local runner accepts the cluster's chunks: the same study
    _same(again, reference)


def test_a_worker_killed_after_the_first_commit(client, reference, tmp_path, monkeypatch):
    pids = client.run(os.getpid)
    killed = []

    def kill(n):
        if n == 1:
            victim = next(iter(pids.values()))
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    written = _writes(monkeypatch, kill)
    r = run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts(executor=client, workers=1))
    assert killed
    _same(r, reference)
    assert len(written) == 6 and len(set(written)) == 6  # every chunk committed once
    assert not _leftovers(tmp_path / "s")
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it


def test_the_driver_stopped_then_rerun_computes_only_the_missing_chunks(client, reference, tmp_path, monkeypatch):
    def stop(n):
        if n == 2:
            raise KeyboardInterrupt

    _writes(monkeypatch, stop)
    with pytest.raises(StudyInterrupted, match="run the same command again to resume"):
        run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts(executor=client, workers=1))
    kept = sorted(p.name for p in (tmp_path / "s" / "chunks").glob("chunk_*.npz"))
    assert len(kept) == 2
    written = _writes(monkeypatch)
    r = run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts(executor=client, workers=1))
    assert r.computed_chunks == 4 and not set(written) & set(kept)
    _same(r, reference)


def test_a_thread_pool_is_an_executor_too(reference, tmp_path):
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        r = run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts(executor=pool))
    _same(r, reference)
    assert r.executor["kind"] == "ThreadPoolExecutor"
    from jaxpd import ParameterError

    with pytest.raises(ParameterError, match="window"):
        run_study(SAMPLES, SEEDS, 0.5, SMALL, None, options=_opts(executor=pool, window=0))


class _Killed(distributed.KilledWorker):
    def __init__(self):
        Exception.__init__(self, "the workers running it died")

    def __str__(self):
        return "the workers running it died"


class _Dying(concurrent.futures.Executor):
    """Runs each chunk in the calling thread, except that the first ``fail`` tasks (all, when
    ``None``) come back as Dask's KilledWorker."""

    def __init__(self, fail=None):
        self.fail, self.calls = fail, 0

    def submit(self, fn, *args):
        self.calls += 1
        f = concurrent.futures.Future()
        if self.fail is None or self.calls <= self.fail:
            f.set_exception(_Killed())
        else:
            f.set_result(fn(*args))
        return f


def test_killed_worker_is_resubmitted_then_named(reference, tmp_path):
    flaky = _Dying(fail=3)
    r = run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "a", options=_opts(executor=flaky, window=2))
    _same(r, reference)
    assert flaky.calls == 6 + 3
    dead = _Dying()
    with pytest.raises(StudyError, match=r"chunk 0 was lost 4 times"):
        run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "b", options=_opts(executor=dead, window=1))
    assert dead.calls == executors.KILLED_RETRIES + 1
    assert not list((tmp_path / "b" / "chunks").glob("*"))


def test_a_closed_client_is_refused_before_any_work(tmp_path):
    c = distributed.Client(distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None))
    c.cluster.close()
    c.close()
    with pytest.raises(StudyError, match="not connected"):
        run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts(executor=c))
    assert not (tmp_path / "s").exists()


def test_jaxpd_sobol_with_scheduler_gives_the_local_numbers(client, reference, tmp_path, capsys):
    from jaxpd.cli import main

    args = ["sobol", "--N", "2", "--R", "2", "--rings", "2", "--chunk-size", str(CHUNK)]  # the study above
    assert main([*args, "--out", str(tmp_path / "local")]) == 0
    assert main([*args, "--scheduler", client.scheduler.address, "--out", str(tmp_path / "dask")]) == 0
    with np.load(tmp_path / "local" / "g.npz") as a, np.load(tmp_path / "dask" / "g.npz") as b:
        assert a["g"].tobytes() == b["g"].tobytes() and a["status"].tobytes() == b["status"].tobytes()
        assert a["g"].tobytes() == np.asarray(reference.data["g"]).tobytes()
    import json

    record = json.loads((tmp_path / "dask" / "study" / "study.json").read_text())
    assert record["executor"]["kind"] == "dask" and record["executor"]["scheduler"] == client.scheduler.address
    assert client.status == "running"  # the command closed its own client, not the cluster


class _Slow(concurrent.futures.ThreadPoolExecutor):
    """Two threads, each chunk held back ``delay`` seconds before it is computed (a worker far away)."""

    delay = 1.0

    def submit(self, fn, *args):
        def late(*a):
            time.sleep(self.delay)
            return fn(*a)

        return super().submit(late, *args)


def test_one_chunk_for_two_workers_warns_and_its_rate_counts_the_wait(reference, tmp_path, capsys):
    options = RunOptions(chunk_size=24, progress=True)  # the whole study in one chunk
    with (
        _Slow(2) as pool,
        pytest.warns(executors.IdleWorkers, match=r"1 will idle; a chunk size of 12 \(--chunk-size 12"),
    ):
        r = run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=dataclasses.replace(options, executor=pool))
    assert r.complete and r.computed_chunks == 1
    err = capsys.readouterr().err
    assert "chunks=0/1, running=1" in err  # drawn while the chunk is out, before it comes back
    final = err.replace("\r", "\n").strip().splitlines()[-1]
    rate = re.search(r"([\d.]+)(s/sim|sim/s)", final)
    assert rate and "chunks=1/1, running=0" in final, final
    sims_per_s = 1 / float(rate.group(1)) if rate.group(2) == "s/sim" else float(rate.group(1))
    assert sims_per_s <= 24 / _Slow.delay  # the bar's clock ran while the chunk was out


def test_the_idle_warning_says_what_gives_every_worker_work():
    assert executors.idle_workers(6, 2, 24, 4, begun=False) is None  # enough chunks
    assert executors.idle_workers(0, 8, 24, 4, begun=True) is None  # nothing left to do
    text = executors.idle_workers(1, 8, 96, 96, begun=False)
    assert "7 will idle" in text and "--chunk-size 12" in text  # 96 // 8: eight chunks
    assert "any chunk size" in executors.idle_workers(1, 8, 5, 5, begun=False)
    assert "keeps its chunk size, 32" in executors.idle_workers(1, 4, 96, 32, begun=True)


@pytest.fixture(scope="module")
def tls():
    """A LocalCluster that speaks TLS only (a throwaway certificate: Security.temporary), on the
    loopback address, one in-process worker; and the certificate's files."""
    pytest.importorskip("cryptography", reason="Security.temporary needs cryptography")
    from distributed.security import Security

    security = Security.temporary()
    cluster = distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        host="127.0.0.1",
        security=security,
        dashboard_address=None,
        silence_logs=40,
    )
    yield cluster, security
    cluster.close()


def _pem_files(security, folder):
    """The client's CA, certificate and key of ``security`` (PEM text) as files, as their flags."""
    folder.mkdir()
    flags = []
    for flag, text in (
        ("--tls-ca-file", security.tls_ca_file),
        ("--tls-cert", security.tls_client_cert),
        ("--tls-key", security.tls_client_key),
    ):
        path = folder / f"{flag[2:]}.pem"
        path.write_text(text)
        flags += [flag, str(path)]
    return flags


def test_a_study_on_a_tls_cluster_gives_the_local_numbers(tls, reference, tmp_path):
    cluster, security = tls
    assert cluster.scheduler_address.startswith("tls://127.0.0.1:")
    with distributed.Client(cluster.scheduler_address, security=security) as c:
        _same(run_study(SAMPLES, SEEDS, 0.5, SMALL, tmp_path / "s", options=_opts(executor=c)), reference)
    from jaxpd.cli import main

    args = ["sobol", "--N", "2", "--R", "2", "--rings", "2", "--chunk-size", str(CHUNK), "--out", str(tmp_path / "o")]
    assert main([*args, "--scheduler", cluster.scheduler_address, *_pem_files(security, tmp_path / "pem")]) == 0
    with np.load(tmp_path / "o" / "g.npz") as a:
        assert a["g"].tobytes() == np.asarray(reference.data["g"]).tobytes()


@pytest.mark.parametrize("client", ["no certificate", "another certificate"])
def test_a_client_without_the_clusters_certificate_is_refused(tls, client, tmp_path, capsys):
    from distributed.security import Security

    from jaxpd.cli import main

    cluster, _ = tls
    address, flags = cluster.scheduler_address, []
    if client == "another certificate":  # signed by no CA the cluster trusts
        flags = _pem_files(Security.temporary(), tmp_path / "pem")
    out = tmp_path / "out"
    assert (
        main(["sobol", "--N", "2", "--R", "2", "--rings", "2", "--scheduler", address, *flags, "--out", str(out)]) == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and address in err, err
    word = {"no certificate": "--tls-ca-file", "another certificate": "refused"}[client]
    assert word in err and not out.exists(), err
