"""The ``tlfmctl`` command line: what people type.

``tlfmctl info`` prints the arm's parameters and natural frequencies; ``tlfmctl reproduce
--out DIR`` runs the paper's scenario (`tlfmctl.reproduction`); ``tlfmctl rig`` the model
against the shipped rig run; ``tlfmctl design --params FILE --out DIR`` digital designs
for an arm of one's own. The command only formats
what the library computes; it holds no physics of its own.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .model import TLFM
from .params import TLFMParams

__all__ = ["main", "info_text"]


def _format_value(value):
    if isinstance(value, tuple):
        return ", ".join(f"{v:.6g}" for v in value)
    return f"{value:.6g}"


def info_text(params=None, n_modes=2):
    """The parameter table and natural frequencies at theta2 = 0, as text.

    Parameters
    ----------
    params : TLFMParams, optional
    n_modes : int
        Modes per link.

    Returns
    -------
    str

    Examples
    --------
    >>> print(info_text().splitlines()[0])
    tlfmctl: two-link flexible arm (Quanser 2DSFL defaults), 2 modes per link
    """
    source = "Quanser 2DSFL defaults" if params is None else "parameters given"
    params = TLFMParams() if params is None else params
    arm = TLFM(params, n_modes)
    lines = [f"tlfmctl: two-link flexible arm ({source}), {n_modes} modes per link", "",
             f"{'parameter':<20} {'value (link 1, link 2)':<28} unit"]
    for name, value, unit in params.table():
        lines.append(f"{name:<20} {_format_value(value):<28} {unit}")
    lines += ["", "natural frequencies at rest, theta2 = 0 (Hz):"]
    for joints in ("clamped", "free"):
        f = arm.natural_frequencies(0.0, joints) / (2 * np.pi)
        lines.append(f"  joints {joints:<8} " + "  ".join(f"{v:8.3f}" for v in f))
    for i, m in enumerate(arm.modes):
        f = m.omega / (2 * np.pi)
        lines.append(f"  link {i + 1} clamped-mass modes " + "  ".join(f"{v:8.3f}" for v in f))
    return "\n".join(lines)


def _output_arguments(parser):
    """--out, --markdown and --force, as `reproduce` and `rig` take them."""
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--markdown", default=None,
                        help="also write the report here, image links relative to it")
    parser.add_argument("--force", action="store_true",
                        help="overwrite files in the output folder that it did not write")


def _params_argument(parser):
    parser.add_argument("--params", default=None, metavar="FILE",
                        help="the arm from a parameters file (TLFMParams.to_file; "
                             "tlfmctl rig writes one) instead of the datasheet's")


def _read_params(parser, path):
    """The TLFMParams of --params FILE (None without it), or the parser's error."""
    if path is None:
        return None
    from .params import read_params_file

    try:
        return read_params_file(path)[0]
    except (OSError, ValueError) as error:
        parser.error(f"--params: {error}")


def _pairs(parser, option, text):
    """{key: value} of an option written KEY=VALUE,KEY=VALUE, or the parser's error."""
    if text is None:
        return None
    pairs = {}
    for item in (part.strip() for part in text.split(",") if part.strip()):
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            parser.error(f"{option}: {item!r} is not COLUMN=VALUE (in {text!r})")
        pairs[key.strip()] = value.strip()
    return pairs


def _read_runs(parser, runs, columns, units):
    """The RigRuns of the --run FILE [FILE ...] options, one run each (None without
    them), or the parser's error naming the run it cannot read."""
    if runs is None:
        if columns is not None or units is not None:
            parser.error("--columns and --units describe the file of --run FILE")
        return None
    from .rig import load_run

    columns, units = _pairs(parser, "--columns", columns), _pairs(parser, "--units", units)
    read = []
    for n, paths in enumerate(runs, start=1):
        try:
            read.append(load_run(paths[0] if len(paths) == 1 else paths, columns, units))
        except (OSError, ValueError) as error:
            which = f" (run {n} of {len(runs)})" if len(runs) > 1 else ""
            parser.error(f"--run{which}: {error}")
    return read


def _run_feedbacks(parser, feedbacks, runs):
    """--feedback: one loop for all runs (default full), or one per --run, in order."""
    if feedbacks is None:
        return "full"
    if len(feedbacks) == 1:
        return feedbacks[0]
    count = 1 if runs is None else len(runs)
    if len(feedbacks) != count:
        parser.error(f"--feedback given {len(feedbacks)} times for {count} run(s): give it "
                     "once for all runs or once per --run")
    return feedbacks


def _parser():
    """The command line's parser: ``info``, ``reproduce``, ``rig`` and ``design``."""
    parser = argparse.ArgumentParser(prog="tlfmctl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="print the arm's parameters and natural frequencies")
    info.add_argument("--modes", type=int, default=2, help="modes per link (default 2)")
    _params_argument(info)
    rep = sub.add_parser("reproduce", help="run the paper's scenario and write metrics.json, "
                                           "Figures 2-8 and report.md")
    _output_arguments(rep)
    _params_argument(rep)
    rep.add_argument("--draws", type=int, default=64,
                     help="Monte-Carlo draws (default 64, about 2.5 s of work each; 0: none)")
    rep.add_argument("--quick", action="store_true",
                     help="skip the trade-off and spillover studies and make 8 Monte-Carlo "
                          "draws (about 1.5 min instead of 5)")
    rep.add_argument("--jobs", type=int, default=None,
                     help="worker processes for the studies (default: the machine's cores; "
                          "1: serial)")
    rig = sub.add_parser("rig", help="the model against the shipped Quanser run: fit "
                                     "tables, overlays, sensitivity (docs/rig.md)")
    _output_arguments(rig)
    _params_argument(rig)
    rig.add_argument("--run", nargs="+", action="append", default=None, metavar="FILE",
                     help="a run of your own rig instead of the shipped one: a CSV file, or "
                          "one or several QUARC .mat logs (tlfmctl.rig.load_run, docs/rig.md); "
                          "once per run for several runs, fitted together with --fit")
    rig.add_argument("--columns", default=None, metavar="COLUMN=NAME,...",
                     help="where each run column is in the file (load_run's columns), e.g. "
                          "theta1_deg=enc1,defl1_deg=gauge1 or theta1_deg=angles[0]")
    rig.add_argument("--units", default=None, metavar="COLUMN=UNIT,...",
                     help="the unit each column is written in (load_run's units), e.g. "
                          "theta1_deg=rad")
    rig.add_argument("--feedback", choices=("full", "partial"), action="append",
                     default=None,
                     help="the loop that produced the run: Quanser's full- or partial-state "
                          "feedback (default full); once for all runs, or once per --run "
                          "in their order")
    rig.add_argument("--no-designs", action="store_true",
                     help="leave out the designs made on the identified arm (seven designs "
                          "and runs)")
    rig.add_argument("--fit", action="store_true",
                     help="identify the parameters again first (about 1.5 min a start on "
                          "2 cores)")
    rig.add_argument("--starts", type=int, default=1,
                     help="with --fit: fit from this many starts (the default one, then "
                          "seeded draws) and report the spread of the optima")
    rig.add_argument("--cross-validate", action="store_true",
                     help="fit on the run's first half and score on its second half "
                          "(about a minute); with several runs, leave one run out")
    rig.add_argument("--jobs", type=int, default=None,
                     help="processes for the Jacobians (default: the machine's cores)")
    des = sub.add_parser("design", help="digital designs for an arm: gains to a file, "
                                        "margins, the predicted square-wave response "
                                        "and a report page")
    _output_arguments(des)
    _params_argument(des)
    des.add_argument("--sample-time", type=float, default=0.002,
                     help="sample time T in s (default 0.002, the rig's 500 Hz)")
    des.add_argument("--feedback", choices=("state", "output"), default="state",
                     help="what the controllers read: the arm's state, or its encoders "
                          "and gauges through a Kalman filter (default state)")
    des.add_argument("--delay", action="store_true",
                     help="design for one sample of computation delay, and run with it")
    des.add_argument("--integral", action="store_true",
                     help="integral action in the controllers' digital reaching law (a "
                          "joint held off by Coulomb friction is driven back)")
    des.add_argument("--disk-margin", type=float, default=None, metavar="ALPHA",
                     help="refine the composite's fast gain for this balanced disk margin "
                          "at each joint's torque (0.6: at least 0.5 where measured; "
                          "30-90 s a design)")
    des.add_argument("--controllers", default=None,
                     help="comma-separated controllers (default: the digital composite "
                          "and its baselines, reproduction.DESIGN_CONTROLLERS)")
    des.add_argument("--window", type=float, default=None,
                     help="seconds of the logged square waves to run (default all, 19.4)")
    return parser


def main(argv=None):
    """Entry point of the ``tlfmctl`` console script.

    Examples
    --------
    >>> main(["info", "--modes", "1"])  # doctest: +ELLIPSIS
    tlfmctl: two-link flexible arm (Quanser 2DSFL defaults), 1 modes per link
    ...
    0
    """
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "info":
        try:
            print(info_text(_read_params(parser, args.params), n_modes=args.modes))
        except ValueError as error:
            parser.error(str(error))
    elif args.command == "reproduce":
        import os

        from .reproduction import reproduce
        from .workers import process_pool

        jobs = (os.cpu_count() or 1) if args.jobs is None else args.jobs
        if jobs < 1 or args.draws < 0:
            parser.error(f"--jobs must be at least 1 and --draws at least 0, got "
                         f"{args.jobs} and {args.draws}")
        options = dict(markdown=args.markdown, force=args.force,
                       params=_read_params(parser, args.params),
                       monte_carlo_draws=min(args.draws, 8) if args.quick else args.draws,
                       tradeoff=not args.quick, spillover=not args.quick,
                       rig_sensors=not args.quick)
        try:
            if jobs == 1:
                reproduce(args.out, **options)
            else:
                with process_pool(jobs) as pool:
                    reproduce(args.out, executor=pool, **options)
        except OSError as error:  # the output locations, checked before any work
            parser.exit(2, f"tlfmctl reproduce: error: {error}\n")
    elif args.command == "rig":
        import os

        from .reproduction import rig_report

        jobs = (os.cpu_count() or 1) if args.jobs is None else args.jobs
        if jobs < 1:
            parser.error(f"--jobs must be at least 1, got {args.jobs}")
        params = _read_params(parser, args.params)
        runs = _read_runs(parser, args.run, args.columns, args.units)
        feedback = _run_feedbacks(parser, args.feedback, runs)
        try:
            rig_report(args.out, markdown=args.markdown, force=args.force, refit=args.fit,
                       jobs=jobs, params=params, run=runs, feedback=feedback,
                       designs=not args.no_designs, starts=args.starts,
                       cross_validate=args.cross_validate)
        except (OSError, ValueError) as error:
            parser.exit(2, f"tlfmctl rig: error: {error}\n")
    elif args.command == "design":
        from .reproduction import design_report

        params = _read_params(parser, args.params)
        chosen = ({} if args.controllers is None else
                  {"controllers": [c for c in args.controllers.split(",") if c]})
        try:
            design_report(args.out, params, sample_time=args.sample_time,
                          feedback=args.feedback, delay=args.delay, window=args.window,
                          markdown=args.markdown, force=args.force, integral=args.integral,
                          disk_margin=args.disk_margin, **chosen)
        except OSError as error:
            parser.exit(2, f"tlfmctl design: error: {error}\n")
        except ValueError as error:
            parser.error(str(error))
    return 0


if __name__ == "__main__":
    sys.exit(main())
