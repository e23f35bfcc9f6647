"""Command line interface ``orchestrate``."""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Sequence

__all__ = ["main"]

log = logging.getLogger("orchestrator")


def _cmd_build(args: argparse.Namespace) -> int:
    from .build import build_fmus, default_build_dir

    out = Path(args.out) if args.out else default_build_dir()
    for path in build_fmus(out, args.fmu or None):
        print(path)
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="orchestrate",
        description="Build and co-simulate the FMUs of the levitated-shaft project.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build all FMUs (default into ./build/fmu)")
    p.add_argument("--out", help="output folder for the .fmu files")
    p.add_argument("--fmu", action="append", help="build only this FMU (repeatable)")
    p.set_defaults(func=_cmd_build)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("orchestrate: interrupted; results written so far are kept", file=sys.stderr)
        return 130
    except (ValueError, RuntimeError, OSError) as exc:
        log.debug("failure", exc_info=True)
        print(f"orchestrate: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
