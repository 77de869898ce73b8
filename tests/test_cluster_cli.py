"""The cluster flags of the study commands (jaxpd.cli.cluster) refuse, before any work and
without creating the output folder, what cannot run: Dask not installed, flags that conflict or
are incomplete, a wall time SLURM would not take, a scheduler that cannot be reached, TLS flags
without their partner, their file or an encrypted address. The local cluster listens on the
loopback address, and a study's idle-worker warning is one line; the SLURM workers get the TLS
flags."""

import sys

import pytest

from jaxpd.cli import cluster, main

PEM = __file__  # a file that exists, for the checks that come before any certificate is read

STUDIES = {
    "sobol": ["sobol", "--N", "2", "--R", "2", "--rings", "1"],
    "sweep": ["sweep", "--seeds", "1", "--rings", "1", "--figure", "5"],
    "calibrate": ["calibrate", "--observed-g", "-0.2", "--rings", "1", "--seeds", "2", "--grid", "6"],
}


def _refused(tmp_path, capsys, argv, *words):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    assert not out.exists()
    return err


@pytest.mark.parametrize("command", sorted(STUDIES))
@pytest.mark.parametrize(
    "flags",
    [
        ["--scheduler", "tcp://127.0.0.1:1"],
        ["--cluster", "local"],
        ["--cluster", "slurm", "--jobs", "2", "--cores", "4", "--memory", "8GB", "--walltime", "01:00:00"],
    ],
    ids=["scheduler", "local", "slurm"],
)
def test_without_dask_the_flags_say_how_to_install_it(command, flags, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    monkeypatch.setitem(sys.modules, "dask_jobqueue", None)
    _refused(tmp_path, capsys, [*STUDIES[command], *flags], "pip install 'jaxpd[dask]'", flags[0])


@pytest.mark.parametrize(
    "flags, words",
    [
        (["--scheduler", "tcp://a:1", "--cluster", "local"], ["two ways to find a cluster"]),
        (["--jobs", "2"], ["--jobs", "--cluster slurm"]),
        (["--cluster", "slurm", "--jobs", "2"], ["--cluster slurm", "needs"]),
        (["--cluster", "slurm", "--jobs", "2", "--cores", "4", "--memory", "8GB", "--walltime", "1h"], ["--walltime"]),
        (
            ["--cluster", "slurm", "--jobs", "2", "--cores", "4", "--memory", "lots", "--walltime", "01:00:00"],
            ["--memory"],
        ),
        (["--scheduler-file", "no-such-file.json"], ["--scheduler-file", "not a file"]),
        (["--tls-ca-file", PEM], ["--tls-ca-file", "secure a cluster"]),
        (["--scheduler", "tls://a:1", "--tls-cert", PEM], ["--tls-cert", "needs --tls-ca-file"]),
        (
            ["--scheduler", "tls://a:1", "--tls-ca-file", "no.pem", "--tls-cert", PEM],
            ["--tls-ca-file no.pem", "not a file"],
        ),
        (["--scheduler", "tcp://a:1", "--tls-ca-file", PEM, "--tls-cert", PEM], ["not encrypted", "tls://"]),
    ],
)
def test_conflicting_or_incomplete_flags_are_refused(flags, words, tmp_path, capsys):
    pytest.importorskip("distributed", reason="these refusals come after the check that Dask is installed")
    pytest.importorskip("dask_jobqueue", reason="these refusals come after the check that dask-jobqueue is installed")
    _refused(tmp_path, capsys, [*STUDIES["sobol"], *flags], *words)


def test_workers_without_a_local_cluster_is_refused_where_it_counts_processes(tmp_path, capsys):
    _refused(tmp_path, capsys, [*STUDIES["sweep"], "--workers", "2"], "--workers", "--cluster local")


def test_an_unreachable_scheduler_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed", reason="Dask (distributed) is not installed")
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 2.0)
    _refused(
        tmp_path,
        capsys,
        [*STUDIES["sobol"], "--scheduler", "tcp://127.0.0.1:1"],
        "cannot reach the Dask scheduler",
        "tcp://127.0.0.1:1",
    )


def test_walltime_and_lifetime():
    assert cluster.walltime_seconds("01:00:00") == 3600
    assert cluster.walltime_seconds("2-00:00:00") == 2 * 86400
    assert cluster.walltime_seconds("00:30:00") == 1800
    with pytest.raises(Exception, match="walltime"):
        cluster.walltime_seconds("30:00")
    assert 3600 - 300 < cluster.lifetime(3600) < 3600 and cluster.lifetime(86400) == 86400 - 4320


def test_the_slurm_job_script_asks_for_what_the_flags_say(capsys):
    pytest.importorskip("dask_jobqueue", reason="dask-jobqueue is not installed")
    import argparse

    args = argparse.Namespace(cores=8, memory="16GB", walltime="01:00:00", queue="short")
    with cluster.slurm_cluster(args) as slurm:  # no job is submitted
        script = slurm.job_script()
    assert "#SBATCH -t 01:00:00" in script and "#SBATCH -p short" in script and "--nthreads 8" in script
    assert f"--lifetime {cluster.lifetime(3600)}s" in script


def test_the_local_cluster_listens_on_the_loopback_address_only(monkeypatch, capsys):
    distributed = pytest.importorskip("distributed", reason="Dask (distributed) is not installed")
    import argparse

    asked = {}

    class Fake:
        def __init__(self, *args, **kwargs):
            asked.update(kwargs)

        def close(self):
            pass

    monkeypatch.setattr(distributed, "LocalCluster", Fake)
    monkeypatch.setattr(distributed, "Client", Fake)
    args = argparse.Namespace(command="sobol", cluster="local", workers=2, scheduler=None, scheduler_file=None)
    with cluster.closing(args):
        cluster.connect(args)
        import warnings

        from jaxpd.studies.executors import IdleWorkers

        warnings.warn("1 chunk to compute for 2 worker threads", IdleWorkers)
    assert asked["host"] == "127.0.0.1" and asked["security"] is None
    assert capsys.readouterr().err == "jaxpd sobol: warning: 1 chunk to compute for 2 worker threads\n"  # one line


def test_the_slurm_workers_speak_tls_with_the_flags_certificates(tmp_path):
    pytest.importorskip("dask_jobqueue", reason="dask-jobqueue is not installed")
    pytest.importorskip("cryptography", reason="Security.temporary needs cryptography")
    import argparse

    from distributed.security import Security

    made = Security.temporary()
    files = {}
    for name, text in (("ca", made.tls_ca_file), ("cert", made.tls_client_cert), ("key", made.tls_client_key)):
        files[name] = tmp_path / f"{name}.pem"
        files[name].write_text(text)
    args = argparse.Namespace(cores=2, memory="4GB", walltime="01:00:00", queue=None)
    args.tls_ca_file, args.tls_cert, args.tls_key = files["ca"], files["cert"], files["key"]
    assert cluster.security(args).require_encryption
    with cluster.slurm_cluster(args) as slurm:  # no job is submitted
        script = slurm.job_script()
        assert slurm.scheduler_address.startswith("tls://")
    assert "--protocol tls://" in script and f"--tls-ca-file {files['ca']}" in script
    assert f"--tls-cert {files['cert']}" in script and f"--tls-key {files['key']}" in script
