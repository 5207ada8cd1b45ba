"""posefit's command line: parse, call the library, print a summary, set the exit status.

A user mistake (:class:`PosefitError`) is one line on standard error and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from . import __version__
from .config import add_hints_file, load_config
from .errors import InputError, OutputError, PosefitError
from .hint_requests import result_hint_requests
from .io import read_tracks, write_poses
from .io.atomic import atomic_text, check_output, is_stdout, output_batch
from .io.hints import write_hint_requests
from .pipeline import prepare_tracks, solve_prepared
from .report import build_report, format_summary

log = logging.getLogger("posefit")
EXIT_USER_ERROR = 2


class _OneLine(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"posefit: {record.levelname.lower()}: {record.getMessage()}"


def _setup_logging(verbosity: int) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLine())
    log.handlers[:] = [handler]
    log.setLevel(logging.WARNING if verbosity <= 0 else logging.INFO if verbosity == 1 else 10)
    log.propagate = False
    # Progress of long solves shows on a terminal, not in logs and pipes (unless -v).
    show = verbosity > 0 or sys.stderr.isatty()
    logging.getLogger("posefit.progress").setLevel(logging.INFO if show else logging.WARNING)


def default_output(tracks_path: Path) -> Path:
    """``<TRACKS stem>.posefit.csv`` beside the input (INTERFACE.md)."""
    return tracks_path.with_name(f"{tracks_path.stem}.posefit.csv")


def _check_outputs(inputs: Sequence[Path], outputs: Sequence[Path | None]) -> None:
    ins = {p.resolve() for p in inputs}
    outs: set[Path] = set()
    for out in outputs:
        if out is None:
            continue
        if out.resolve() in ins:
            raise InputError("refusing to overwrite an input file", path=out)
        if out.resolve() in outs:
            raise InputError("given for two outputs: each needs its own file", path=out)
        outs.add(out.resolve())
        check_output(out)


def run_solve(args: argparse.Namespace) -> int:
    tracks_path = Path(args.tracks)
    out = Path(args.output) if args.output else default_output(tracks_path)
    report_path = Path(args.report) if args.report else None
    rrd_path = Path(args.rrd) if args.rrd else None
    ask_path = Path(args.suggest_hints) if args.suggest_hints else None
    inputs = [tracks_path, Path(args.config), *map(Path, args.hints)]
    _check_outputs(inputs, [out, report_path, rrd_path, ask_path])
    config = _load_config(args)
    tracks = read_tracks(tracks_path)
    options = {"clamp": True} if args.clamp else {}
    if args.clamp and args.method != "naive":
        log.warning("--clamp applies to --method naive only: ignored")
        options = {}
    prepared = prepare_tracks(tracks, config)
    result = solve_prepared(prepared, config, method=args.method, **options)
    requests = result_hint_requests(result, config)
    report = build_report(prepared, config, result, requests)
    for w in result.warnings:
        log.warning("%s", w)
    view_path = rrd_path
    # All outputs or none: a report that cannot be written must not leave the result behind.
    with output_batch():
        write_poses(out, result.poses)
        if report_path is not None:
            with atomic_text(report_path) as fh:
                json.dump(report, fh, indent=2)
                fh.write("\n")
        if rrd_path is not None or args.spawn:
            from .viz.recording import spawn_path, write_recording

            view_path = rrd_path if rrd_path is not None else spawn_path()
            write_recording(view_path, prepared, config, {result.method: result})
        if ask_path is not None:
            write_hint_requests(ask_path, requests)
    if args.spawn:
        from .viz.recording import open_viewer

        open_viewer(view_path)
    # An output written to standard output (the result, or the report: -o x.csv --report
    # /dev/stdout lost the summary) must not get the summary mixed into it.
    written = (out, report_path, rrd_path, ask_path)
    say = sys.stderr if any(p is not None and is_stdout(p) for p in written) else sys.stdout
    print(format_summary(report), file=say)
    if ask_path is not None and requests:
        print(
            f"{len(requests)} frame(s) to check in the video: {ask_path} (correct it, then "
            f"solve again with --hints {ask_path})",
            file=say,
        )
    elif ask_path is not None:
        print(
            "no frame to check: every segment's 150-frame stretch and every run the fit "
            "carried across a weakly judged passing already holds a hint where it is tilted, "
            "or none is clearly tilted, or (through a pinhole) a hint could not choose between "
            f"its readings there; this does not mean every sign is right ({ask_path})",
            file=say,
        )
    print(
        f"wrote {out}"
        + (f", {report_path}" if report_path else "")
        + (f", {rrd_path}" if rrd_path else "")
        + (f", {ask_path}" if ask_path else ""),
        file=say,
    )
    return 0


def _load_config(args: argparse.Namespace):
    """The config, with the ``--hints`` files' hints added."""
    config = load_config(args.config)
    given_in = [str(args.config)] * len(config.hints)  # where each hint came from
    for path in args.hints:
        before = len(config.hints)
        config = add_hints_file(config, path, given_in)
        given_in += [str(path)] * (len(config.hints) - before)
    return config


def run_compare(args: argparse.Namespace) -> int:
    from .compare import check_truth, compare, compare_outputs, format_table, write_compare
    from .io import read_poses

    tracks_path = Path(args.tracks)
    outdir = (
        Path(args.output) if args.output else tracks_path.with_name(f"{tracks_path.stem}.compare")
    )
    if outdir.exists() and not outdir.is_dir():
        # a device such as /dev/stdout too: compare writes several files
        kind = "is a file" if outdir.is_file() else "is not a folder"
        raise OutputError(
            f"{kind}: compare's -o names the folder it writes into (compare.json, the "
            "figures, a recording)",
            path=outdir,
        )
    inputs = [tracks_path, Path(args.config), *map(Path, args.hints)]
    if args.truth:
        inputs.append(Path(args.truth))
    _check_outputs(inputs, compare_outputs(outdir, truth=args.truth is not None))
    config = _load_config(args)
    tracks = read_tracks(tracks_path)
    truth = read_poses(args.truth) if args.truth else None
    if truth is not None:
        truth = check_truth(truth, config, tracks, path=args.truth)
    comparison = compare(tracks, config, truth)
    for method, result in comparison.results.items():
        for w in result.warnings:
            log.warning("%s: %s", method, w)
    paths = write_compare(outdir, tracks, config, comparison, truth=truth)
    print(format_table(comparison))
    print(f"wrote {outdir}/: " + ", ".join(p.name for p in paths))
    return 0


def _hints_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--hints",
        metavar="HINTS.toml",
        action="append",
        default=[],
        help="a TOML file of [[hints]] added to the config's (e.g. a corrected "
        "--suggest-hints file); may be given more than once",
    )


class _Parser(argparse.ArgumentParser):
    """argparse with a usage mistake said in one line (the contract's "one clear line on
    standard error"), not the usage block before it."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="posefit",
        description="3D motion of an articulated body from one camera's 2D marker tracks.",
    )
    parser.add_argument("--version", action="version", version=f"posefit {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("solve", help="reconstruct 3D poses from 2D tracks")
    p.add_argument("tracks", help="tracks CSV (long or wide layout, or DeepLabCut CSV)")
    p.add_argument("-c", "--config", required=True, help="skeleton and camera TOML")
    p.add_argument("--method", choices=("optimize", "naive"), default="optimize")
    p.add_argument("-o", "--output", help="3D result CSV (default: <TRACKS stem>.posefit.csv)")
    p.add_argument("--report", help="write a JSON report of the solve here")
    p.add_argument("--rrd", help="write a rerun.io recording here")
    p.add_argument("--spawn", action="store_true", help="open the rerun viewer on the result")
    p.add_argument("--clamp", action="store_true", help="naive: clamp cos α > 1 to 1")
    _hints_argument(p)
    p.add_argument(
        "--suggest-hints",
        metavar="HINTS.toml",
        help="write the frames where a hint would help most, with the fit's reading there, "
        "as [[hints]] to check in the video and give back with --hints",
    )
    p.set_defaults(func=run_solve)

    p = sub.add_parser("compare", help="run naive and optimize on the same input, side by side")
    p.add_argument("tracks", help="tracks CSV")
    p.add_argument("-c", "--config", required=True, help="skeleton and camera TOML")
    p.add_argument("--truth", help="ground-truth 3D result CSV to score both methods against")
    p.add_argument("-o", "--output", help="output folder (default: <TRACKS stem>.compare/)")
    _hints_argument(p)
    p.set_defaults(func=run_compare)
    from .video.commands import register as register_video

    register_video(sub)
    return parser


def _parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """``parser.parse_args``, but an unknown argument after the command is the command's
    mistake, said in its form (``posefit solve: error: ... (see posefit solve --help)``, as
    a missing -c is): argparse leaves extras to the top parser, which said "posefit: error"."""
    args, extra = parser.parse_known_args(argv)
    if extra:
        words = list(sys.argv[1:] if argv is None else argv)
        sub = _subcommands(parser).get(args.command)
        after = args.command in words and extra[0] in words[words.index(args.command) + 1 :]
        (sub if sub is not None and after else parser).error(
            f"unrecognized arguments: {' '.join(extra)}"
        )
    return args


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = _parse(parser, argv)
    _setup_logging(args.verbose)
    try:
        return args.func(args)
    except BrokenPipeError:
        # the reader of stdout went away (posefit ... | head): not an error of ours; stdout
        # is pointed at devnull so that the interpreter's final flush stays quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except PosefitError as exc:
        print(f"posefit: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("posefit: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
