"""``oracle-grasp keys``: make and inspect the Ed25519 keys of signed motion.

    oracle-grasp keys make operator reasoner --out /etc/oracle-grasp/keys
    oracle-grasp keys id /etc/oracle-grasp/keys/operator.pub

Exit 0 done, 2 bad usage or an unreadable key.
"""

from __future__ import annotations

import argparse
import sys

from shared.cli_parser import CliParser
from shared.keys import NAME_RULE, is_name
from shared.signing import KeyFileError, key_id, load_public_key, make_key_pair


def build_parser() -> argparse.ArgumentParser:
    parser = CliParser(prog="oracle-grasp keys", description=(
        "Keys for signed motion: the arm executes only ArmCommands signed by an operator key and Grasps signed "
        "by a reasoner key it trusts (oracle-grasp arm --command-key/--grasp-key)."))
    sub = parser.add_subparsers(dest="action", required=True)
    make = sub.add_parser("make", help="write NAME.key (private, 0600) and NAME.pub for each NAME")
    make.add_argument("names", nargs="+", metavar="NAME", help="e.g. operator reasoner")
    make.add_argument("--out", required=True, metavar="DIR",
                      help="folder for the keys, outside the source tree (created 0700 when missing)")
    make.add_argument("--force", action="store_true", help="replace keys that exist (a rotation)")
    ident = sub.add_parser("id", help="print the key id of public or private key files")
    ident.add_argument("files", nargs="+", metavar="FILE.pub")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.action == "make":
            return _make(args)
        for path in args.files:
            print(f"{key_id(load_public_key(path))}  {path}")
    except KeyFileError as exc:
        print(f"oracle-grasp keys: {exc}", file=sys.stderr)
        return 2
    return 0


def _make(args: argparse.Namespace) -> int:
    from pathlib import Path

    out = Path(args.out)
    for name in args.names:
        if not is_name(name):
            print(f"oracle-grasp keys: key name {name!r}: expected {NAME_RULE}", file=sys.stderr)
            return 2
        if (out / f"{name}.key").exists() and not args.force:
            print(f"oracle-grasp keys: {out / (name + '.key')} exists; pass --force to replace it", file=sys.stderr)
            return 2
    out.mkdir(mode=0o700, parents=True, exist_ok=True)
    for name in args.names:
        private, public = make_key_pair(name, out)
        print(f"{name}: {key_id(load_public_key(public))}  private {private} (0600), public {public}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
