"""Where the study commands (``jaxpd sobol``, ``jaxpd sweep``, ``jaxpd calibrate``) run their
simulations: this machine's cores (the default), or a Dask cluster
(:func:`jaxpd.studies.runner.run_study` with an executor, docs/cluster.md):

* ``--scheduler ADDRESS`` / ``--scheduler-file FILE``: an existing cluster (``dask scheduler``
  and ``dask worker`` processes, dask-mpi);
* ``--cluster local --workers N``: ``N`` worker processes on this machine, its cores shared
  among them;
* ``--cluster slurm --jobs N --cores C --memory M --walltime T [--queue Q]``: ``N`` batch jobs of
  dask-jobqueue's ``SLURMCluster``, one worker process of ``C`` threads each, which retires a
  little before its wall time (``--lifetime``) and is replaced by a new job.

``--tls-ca-file``/``--tls-cert``/``--tls-key`` close any of them with TLS (Dask's ``Security``,
``tls://`` addresses); without them a ``tls://`` scheduler takes Dask's own configuration
(``distributed.comm.tls.*``). The local cluster listens on the loopback address only.

:func:`check` refuses bad or incomplete flags, and flags without Dask installed, before any
work; :func:`connect` connects (refusing a scheduler it cannot reach) just before the command's
first output, and the command closes what it started when it ends (:func:`closing`)."""

from __future__ import annotations

import contextlib
import re
import sys
from pathlib import Path

from ..checks import ParameterError

__all__ = [
    "cluster_args",
    "check",
    "connect",
    "closing",
    "chunk_threads",
    "walltime_seconds",
    "lifetime",
    "slurm_cluster",
    "security",
    "CONNECT_TIMEOUT",
]

CONNECT_TIMEOUT = 10.0
"""Seconds to reach a scheduler before the command refuses it."""

INSTALL = "pip install 'jaxpd[dask]'"

LOOPBACK = "127.0.0.1"
"""Where ``--cluster local`` listens: this machine only, never its network."""

TLS_FLAGS = (("tls_ca_file", "--tls-ca-file"), ("tls_cert", "--tls-cert"), ("tls_key", "--tls-key"))
"""The TLS flags (attribute, flag), named as ``dask scheduler`` and ``dask worker`` name theirs."""


def cluster_args(p, workers: bool = True) -> None:
    """The cluster options of a study command (``workers``: add ``--workers``, which ``jaxpd
    sobol`` already has for its threads)."""
    g = p.add_argument_group(
        "cluster",
        f"run the simulations on a Dask cluster (needs {INSTALL}); the default is "
        "this machine's cores. See docs/cluster.md",
    )
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="address of a running Dask scheduler, e.g. tcp://head-node:8786 (dask scheduler + dask worker)",
    )
    g.add_argument(
        "--scheduler-file",
        type=Path,
        metavar="FILE",
        default=None,
        help="the scheduler's JSON file (dask scheduler --scheduler-file FILE, dask-mpi)",
    )
    g.add_argument(
        "--cluster",
        choices=("local", "slurm"),
        default=None,
        help="start a cluster: local (--workers processes on this machine) or slurm (--jobs batch jobs)",
    )
    if workers:
        g.add_argument(
            "--workers", type=int, default=None, help="--cluster local: worker processes (default one per core)"
        )
    g.add_argument("--jobs", type=int, default=None, help="--cluster slurm: batch jobs, one worker (node) each")
    g.add_argument("--cores", type=int, default=None, help="--cluster slurm: cores per job (one thread each)")
    g.add_argument("--memory", default=None, help="--cluster slurm: memory per job, e.g. 64GB")
    g.add_argument("--walltime", default=None, help="--cluster slurm: wall time per job, [D-]HH:MM:SS")
    g.add_argument("--queue", default=None, help="--cluster slurm: partition (default the site's)")
    tls = (
        "; with --tls-ca-file and --tls-cert the cluster speaks TLS (a tls:// scheduler; default: "
        "Dask's config distributed.comm.tls.*)"
    )
    g.add_argument("--tls-ca-file", type=Path, metavar="FILE", default=None, help="the cluster's CA certificate (PEM)")
    g.add_argument("--tls-cert", type=Path, metavar="FILE", default=None, help="this client's certificate (PEM)" + tls)
    g.add_argument(
        "--tls-key", type=Path, metavar="FILE", default=None, help="its private key (PEM; default: in --tls-cert)"
    )


def walltime_seconds(text: str) -> int:
    """Seconds of a SLURM wall time ``[D-]HH:MM:SS``; ParameterError otherwise."""
    m = re.fullmatch(r"(?:(\d+)-)?(\d{1,3}):(\d{2}):(\d{2})", str(text).strip())
    if not m or int(m.group(3)) >= 60 or int(m.group(4)) >= 60:
        raise ParameterError(f"--walltime must be [D-]HH:MM:SS (SLURM's format, e.g. 04:00:00), got {text!r}")
    days, hours, minutes, seconds = (int(g or 0) for g in m.groups())
    total = ((days * 24 + hours) * 60 + minutes) * 60 + seconds
    if total < 300:
        raise ParameterError(f"--walltime must be at least 5 minutes, got {text!r}")
    return total


def lifetime(walltime: int) -> int:
    """A worker's ``--lifetime`` in seconds: a little under its job's wall time (5 %, at least 2
    minutes), so it hands its work back and retires before SLURM kills the job."""
    return max(60, walltime - max(120, walltime // 20))


def _given(args) -> list[str]:
    names = [("scheduler", "--scheduler"), ("scheduler_file", "--scheduler-file"), ("cluster", "--cluster")]
    return [flag for attr, flag in names if getattr(args, attr, None) is not None]


def _slurm_only(args) -> list[str]:
    return [f"--{n}" for n in ("jobs", "cores", "memory", "walltime", "queue") if getattr(args, n, None) is not None]


def check(args) -> None:
    """Refuse, before any work, cluster flags that conflict, are incomplete or malformed, or
    that need Dask when it is not installed (one line saying how to install it)."""
    given = _given(args)
    slurm = _slurm_only(args)
    workers = getattr(args, "workers", None)
    if not given:
        if _tls_given(args):
            raise ParameterError(
                f"{', '.join(_tls_given(args))} secure a cluster: add --scheduler tls://... or --cluster"
            )
        if slurm:
            raise ParameterError(f"{', '.join(slurm)} belong to --cluster slurm; add it or leave them out")
        if workers is not None and getattr(args, "command", None) != "sobol":
            raise ParameterError(
                "--workers counts the worker processes of --cluster local; add it or leave --workers out"
            )
        return
    if len(given) > 1:
        raise ParameterError(f"{' and '.join(given)} are two ways to find a cluster; give one of them")
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ParameterError(f"{given[0]} needs Dask, which is not installed: {INSTALL}") from None
    if args.cluster != "slurm" and slurm:
        raise ParameterError(f"{', '.join(slurm)} belong to --cluster slurm, not {given[0]}")
    if args.cluster == "slurm":
        try:
            import dask_jobqueue  # noqa: F401
        except ImportError:
            raise ParameterError(f"--cluster slurm needs dask-jobqueue, which is not installed: {INSTALL}") from None
        missing = [f"--{n}" for n in ("jobs", "cores", "memory", "walltime") if getattr(args, n) is None]
        if missing:
            raise ParameterError(
                f"--cluster slurm needs {', '.join(missing)} (e.g. --jobs 4 --cores 32 --memory 64GB "
                "--walltime 04:00:00)"
            )
        for name in ("jobs", "cores"):
            if not isinstance(getattr(args, name), int) or getattr(args, name) < 1:
                raise ParameterError(f"--{name} must be an integer >= 1, got {getattr(args, name)}")
        from dask.utils import parse_bytes

        try:
            if parse_bytes(args.memory) <= 0:
                raise ValueError
        except (ValueError, TypeError):
            raise ParameterError(f"--memory must be an amount like 64GB or 500MiB, got {args.memory!r}") from None
        walltime_seconds(args.walltime)
    if args.scheduler_file is not None and not Path(args.scheduler_file).is_file():
        raise ParameterError(
            f"--scheduler-file {args.scheduler_file} is not a file (the scheduler writes it: "
            "dask scheduler --scheduler-file FILE)"
        )
    if workers is not None and args.cluster != "local":
        raise ParameterError(f"--workers belongs to --cluster local; with {given[0]} each worker sizes its own threads")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ParameterError(f"--workers must be an integer >= 1, got {workers}")
    _check_tls(args)


def _tls_given(args) -> list[str]:
    """The TLS flags given, by their names."""
    return [flag for attr, flag in TLS_FLAGS if getattr(args, attr, None) is not None]


def _check_tls(args) -> None:
    """The TLS flags: the CA and the certificate together, each an existing file, and only with an
    encrypted scheduler address; a ``tls://`` scheduler without them needs Dask's TLS config."""
    tls = _tls_given(args)
    address = getattr(args, "scheduler", None)
    if not tls:
        if address is not None and address.startswith("tls://") and not _tls_configured():
            raise ParameterError(
                f"--scheduler {address} speaks TLS: give the cluster's certificates (--tls-ca-file FILE "
                "--tls-cert FILE [--tls-key FILE]) or set Dask's config distributed.comm.tls.ca-file and "
                "distributed.comm.tls.client.cert"
            )
        return
    missing = [flag for attr, flag in TLS_FLAGS[:2] if getattr(args, attr, None) is None]
    if missing:
        raise ParameterError(f"{', '.join(tls)} need{'s' * (len(tls) == 1)} {' and '.join(missing)} too")
    for attr, flag in TLS_FLAGS:
        path = getattr(args, attr, None)
        if path is not None and not Path(path).is_file():
            raise ParameterError(f"{flag} {path} is not a file (a PEM certificate or key)")
    if address is not None and not address.startswith("tls://"):
        raise ParameterError(
            f"--scheduler {address} is not encrypted: with {', '.join(tls)} give its tls:// address "
            "(dask scheduler --protocol tls ...)"
        )


@contextlib.contextmanager
def closing(args):
    """Around a command: whatever :func:`connect` starts for it is closed when it ends."""
    with contextlib.ExitStack() as stack:
        args._cluster_stack = stack
        yield


def chunk_threads(args):
    """The ``workers`` (host threads) a study command passes on: ``--workers`` on this machine;
    ``None`` on a cluster, where each worker sizes its own (there ``--workers`` counts processes)."""
    return None if _given(args) else getattr(args, "workers", None)


def connect(args):
    """The Dask client of the cluster the flags ask for (``None``: this machine), connected and
    with workers on their way; a scheduler that cannot be reached, or refuses this client's
    certificate, is refused here. Inside the command a study's :class:`IdleWorkers` warning is
    one line."""
    if not _given(args):
        return None
    import distributed

    stack = getattr(args, "_cluster_stack", None) or contextlib.ExitStack()
    try:
        if args.cluster == "local":
            client = _local(distributed, args, stack)
        elif args.cluster == "slurm":
            client = _slurm(args, stack)
        else:
            client = _remote(distributed, args)
            stack.callback(client.close)
        stack.enter_context(_warning_lines(args.command))
    except ParameterError:
        stack.close()
        raise
    return client


def _remote(distributed, args):
    """A client of the running scheduler of ``--scheduler`` or ``--scheduler-file``, refused in
    one line when it cannot be reached or refuses the certificate."""
    where = f"--scheduler {args.scheduler}" if args.scheduler is not None else f"--scheduler-file {args.scheduler_file}"
    found = {"address": args.scheduler} if args.scheduler is not None else {"scheduler_file": str(args.scheduler_file)}
    try:
        return distributed.Client(**found, security=security(args), timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError, AssertionError) as exc:
        # TypeError, AssertionError: what distributed raises for a tls:// address without usable certificates
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if "certificate" in reason.lower() or "ssl" in reason.lower():  # not "tls": the address has it
            raise ParameterError(
                f"{where}: the Dask scheduler refused this client's TLS ({reason}); give the cluster's "
                "--tls-ca-file and a --tls-cert it signed"
            ) from None
        raise ParameterError(
            f"{where}: cannot reach the Dask scheduler within {CONNECT_TIMEOUT:g} s ({reason}); "
            "check the address (tls:// for a cluster that speaks TLS), or start one with 'dask scheduler'"
        ) from None


def security(args):
    """Dask's ``Security`` of the TLS flags (encryption required; the one certificate for this
    client, the scheduler and the workers a command starts), or ``None`` without them: Dask's
    own config (``distributed.comm.tls.*``) then applies."""
    if not _tls_given(args):
        return None
    from distributed.security import Security

    ca, cert = str(args.tls_ca_file), str(args.tls_cert)
    key = None if args.tls_key is None else str(args.tls_key)
    roles = {
        f"tls_{role}_{part}": value
        for role in ("client", "scheduler", "worker")
        for part, value in (("cert", cert), ("key", key))
    }
    return Security(require_encryption=True, tls_ca_file=ca, **roles)


def _tls_configured() -> bool:
    """Whether Dask's config names a CA and a client certificate (``distributed.comm.tls.*``)."""
    import dask

    return bool(dask.config.get("distributed.comm.tls.ca-file", None)) and bool(
        dask.config.get("distributed.comm.tls.client.cert", None)
    )


@contextlib.contextmanager
def _warning_lines(command: str):
    """While the command runs: the study's :class:`jaxpd.studies.executors.IdleWorkers` printed as
    one line ``jaxpd COMMAND: warning: ...`` (a user's line, not Python's file:line form); every
    other warning as before."""
    import warnings

    from ..studies.executors import IdleWorkers

    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, IdleWorkers):
                print(f"jaxpd {command}: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def _local(distributed, args, stack):
    from ..solve.driver import default_workers

    cores = default_workers()
    n = args.workers or cores
    cluster = distributed.LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host=LOOPBACK,  # the scheduler runs what it is sent: no one on the network reaches it
        dashboard_address=None,
        resources={"cores": max(1, cores // n)},
        security=security(args),
    )
    stack.callback(cluster.close)
    client = distributed.Client(cluster)
    stack.callback(client.close)
    return client


def slurm_cluster(args):
    """dask-jobqueue's ``SLURMCluster`` of the flags, no job submitted yet: one worker process of
    ``--cores`` threads per job, retiring :func:`lifetime` seconds into its wall time."""
    from dask_jobqueue import SLURMCluster

    wall = walltime_seconds(args.walltime)
    return SLURMCluster(
        cores=args.cores,
        processes=1,
        memory=args.memory,
        walltime=args.walltime,
        queue=args.queue,
        security=security(args),
        worker_extra_args=["--lifetime", f"{lifetime(wall)}s", "--lifetime-stagger", "60s"],
    )


def _slurm(args, stack):
    import distributed

    cluster = slurm_cluster(args)
    stack.callback(cluster.close)
    cluster.adapt(minimum_jobs=args.jobs, maximum_jobs=args.jobs)  # a job that ends is replaced
    client = distributed.Client(cluster)
    stack.callback(client.close)
    return client
