"""The ``fibershell`` command."""
from __future__ import annotations

import argparse
import sys


def _info(_args) -> int:
    from . import __version__, compat
    print(f"fenics_fibershell {__version__}")
    for name, version in compat.library_versions().items():
        print(f"  {name:10s} {version}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="fibershell", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="print the versions of the numerical stack").set_defaults(run=_info)
    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
