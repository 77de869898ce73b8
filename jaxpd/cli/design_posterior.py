"""``jaxpd calibrate --study-design FILE --observe OUTPUT=VALUE[:SE] ...``: the posterior over the
names a design file varies, given observed outputs
(:func:`jaxpd.inference.design_posterior.design_posterior`). Every option is checked before any
work; the output folder gets ``posterior.json`` and the study's checkpoints (``study/``)."""

from __future__ import annotations

import sys

from ..checks import ParameterError
from .checks import _check_memory, _out, _scene_size, _settings
from .cluster import connect

__all__ = ["cmd_design_posterior", "parse_observe"]

_OTHER = (("observed_g", "--observed-g"), ("csv", "--csv"), ("posterior", "--posterior"), ("joint", "--joint"))


def parse_observe(items) -> list:
    """``OUTPUT=VALUE[:SE]`` per item → ``[(output, value[, se])]`` (a malformed item refused, naming
    ``--observe``)."""
    out = []
    for item in items:
        name, eq, rest = item.partition("=")
        value, colon, se = rest.partition(":")
        try:
            numbers = [float(value)] + ([float(se)] if colon else [])
        except ValueError:
            numbers = None
        if not eq or not name or numbers is None:
            raise ParameterError(f"--observe {item!r}: give OUTPUT=VALUE or OUTPUT=VALUE:SE, e.g. g=-0.21:0.01")
        out.append((name, *numbers))
    return out


def cmd_design_posterior(args) -> int:
    from ..inference.design_emulator import Training
    from ..inference.design_posterior import check_design_posterior, design_posterior
    from ..inference.observations import check_observations
    from ..inference.sampling import Sampler
    from ..io import write_json
    from ..model.scene import scene_cells
    from ..studies.design_file import load_design

    if args.study_design is None:
        raise ParameterError("--observe needs --study-design FILE (the design whose names the posterior is over)")
    given = [flag for attr, flag in _OTHER if getattr(args, attr)]
    if given:
        raise ParameterError(f"--study-design takes its observations from --observe; leave out {', '.join(given)}")
    if not args.observe:
        raise ParameterError("--study-design needs --observe OUTPUT=VALUE[:SE] (one or more)")
    if list(args.d) != [0.5]:
        raise ParameterError(
            "--d: with --study-design the observations are at the design's fixed values; fix d in "
            "the design file's [fixed] table"
        )
    observations = parse_observe(args.observe)
    design = load_design(args.study_design)
    settings = _settings(args)
    sampler = dict(
        training=Training(train_N=args.train_N),
        sampler=Sampler(n_chains=args.chains, n_warmup=args.warmup, n_samples=args.draws),
    )
    try:
        observations = check_observations(observations, args.observed_n)
        check_design_posterior(design, observations, args.seeds, settings, args.out, **sampler)
    except ParameterError as exc:
        text = str(exc)
        for api, flag in (
            ("n_chains", "--chains"),
            ("n_warmup", "--warmup"),
            ("n_samples", "--draws"),
            ("train_N", "--train-N"),
            ("observed-n", "--observed-n"),
            ("seeds", "--seeds"),
            ("observations", "--observe"),
        ):
            if text.startswith(api):
                text = flag + text[len(api) :]
                break
        raise ParameterError(text) from None
    _check_memory(scene_cells(settings), settings, lanes=args.lanes)
    executor = connect(args)
    _out(args.out)
    print(
        f"posterior over {', '.join(design.names)} given {', '.join(observations.outputs)}: "
        f"{args.train_N} base samples × {args.seeds} seeds of {_scene_size(settings)}, then NUTS"
    )
    post = design_posterior(
        design,
        observations,
        args.seeds,
        settings,
        args.out,
        lanes=args.lanes,
        progress=True,
        executor=executor,
        **sampler,
    )
    write_json(args.out / "posterior.json", post.record())
    for n in post.names:
        lo, hi = post.ci90[n]
        print(
            f"{n} = {post.median[n]:.4g} (median), 90% [{lo:.4g}, {hi:.4g}], sd/prior sd "
            f"{post.sd[n] / post.prior_sd[n]:.2f}, R-hat {post.diagnostics['r_hat'][n]:.3f}, "
            f"ESS {post.diagnostics['ess'][n]:.0f}"
        )
    print(f"wrote {args.out / 'posterior.json'}")
    for problem in post.problems:
        print(f"jaxpd calibrate: warning: {problem}", file=sys.stderr)
    return 0
