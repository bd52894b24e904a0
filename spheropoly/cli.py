"""The ``spheropoly`` command line, a thin layer over the Python API.

Bad input prints one line ``spheropoly: error: …`` naming the file, the field and the fix, and
exits with code 2 before anything is written. A run that goes unstable prints
``spheropoly: run stopped: …`` (which grains, which step, the likely cause) and exits with 3;
what it had saved stays on disk.
"""

import argparse
import os
import sys
import tempfile
from pathlib import Path

from .errors import SimulationError, SpheropolyError

__all__ = ["main"]


def _shape_from_args(args):
    from .shapes import load

    return load(args.shape, radius=args.radius, size=args.size, tolerance=args.tolerance,
                max_vertices=args.max_vertices)


def _atomic_write(out_path, write):
    """Call ``write(tmp_path)`` then move the file into place: no half-written outputs."""
    out_path = Path(out_path)
    if not out_path.parent.exists():
        raise SpheropolyError(f"--out {out_path}: folder {out_path.parent} does not exist; "
                              "create it first or pick another path")
    fd, tmp = tempfile.mkstemp(suffix=out_path.suffix, dir=out_path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, out_path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return out_path


def _cmd_shape_info(args):
    from .viz.shape_preview import shape_summary_lines

    shape = _shape_from_args(args)
    print(f"{shape.name}:")
    for line in shape_summary_lines(shape):
        print("  " + line)
    return 0


def _cmd_shape_show(args):
    from .viz.shape_preview import save_shape_preview

    out = Path(args.out) if args.out else Path(f"{Path(args.shape).stem}.png")
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise SpheropolyError(f"--out {out}: unknown picture format {out.suffix!r}; "
                              "use .png, .pdf or .svg")
    shape = _shape_from_args(args)
    _atomic_write(out, lambda tmp: save_shape_preview(shape, tmp))
    print(f"wrote {out}")
    return 0


def _cmd_checkpoint_convert(args):
    from .studies.checkpoint import LEGACY_NAME, convert

    folders = []
    for given in args.folders:
        folder = Path(given)
        if not folder.is_dir():
            raise SpheropolyError(f"{folder}: no such folder")
        found = ([folder] if (folder / LEGACY_NAME).is_file()
                 else sorted(p.parent for p in folder.rglob(LEGACY_NAME)))
        if not found:
            raise SpheropolyError(f"{folder}: no {LEGACY_NAME} in it or below it; nothing to "
                                  "convert")
        folders += found
    for folder in folders:
        print(f"converted {convert(folder)}")
    return 0


def _add_shape_options(parser):
    parser.add_argument("shape", help="library name (cow, pill, disk, ...) or outline file")
    parser.add_argument("--radius", type=float, help="sweep radius [length]")
    parser.add_argument("--size", type=float,
                        help="area-equivalent diameter of the target [length]")
    parser.add_argument("--tolerance", type=float, help="simplification tolerance [length]")
    parser.add_argument("--max-vertices", type=int, help="cap on core vertices (≥ 3)")


def build_parser():
    parser = argparse.ArgumentParser(
        prog="spheropoly",
        description="2D DEM of granular media with spheropolygon grains.")
    sub = parser.add_subparsers(dest="command", required=True)

    shape = sub.add_parser("shape", help="inspect and draw grain shapes")
    shape_sub = shape.add_subparsers(dest="shape_command", required=True)
    info = shape_sub.add_parser("info", help="print mass properties and fidelity")
    _add_shape_options(info)
    info.set_defaults(func=_cmd_shape_info)
    show = shape_sub.add_parser("show", help="draw target, core and swept shape")
    _add_shape_options(show)
    show.add_argument("--out", help="picture to write (.png/.pdf/.svg); default NAME.png")
    show.set_defaults(func=_cmd_shape_show)

    checkpoint = sub.add_parser("checkpoint", help="checkpoints of runs and campaigns")
    checkpoint_sub = checkpoint.add_subparsers(dest="checkpoint_command", required=True)
    conv = checkpoint_sub.add_parser(
        "convert", help="convert the pickled checkpoints (checkpoint.pkl) of an earlier "
        "version to checkpoint.npz; this unpickles them: only for files you made")
    conv.add_argument("folders", nargs="+", help="a run or campaign folder, or a folder "
                      "holding them (a sweep): every checkpoint.pkl in it or below it")
    conv.set_defaults(func=_cmd_checkpoint_convert)

    from . import cli_sim

    cli_sim.add_commands(sub)
    return parser


def main(argv=None):
    """Entry point; returns the exit code (0 ok, 2 bad input or failed run)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except SpheropolyError as exc:
        print(f"spheropoly: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"spheropoly: run stopped: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("spheropoly: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout
        return 141


if __name__ == "__main__":
    sys.exit(main())
