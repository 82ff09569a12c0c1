"""``sil keygen``: a MAVLink 2 signing key file (32 random bytes as hex, mode 0600)."""

from __future__ import annotations

import os
from pathlib import Path

from sil_contract import runconfig, signing


def register(sub) -> None:
    keygen = sub.add_parser("keygen", help="create a MAVLink 2 signing key file (0600)",
                            description="Write 32 random bytes as 64 hex digits to FILE, readable by "
                                        "its owner only; use it with sil-autopilot --signing-key FILE "
                                        "and pymavlink's setup_signing(bytes.fromhex(...)).")
    keygen.add_argument("file", metavar="FILE")
    keygen.add_argument("--force", action="store_true", help="replace an existing file")
    keygen.set_defaults(run=main)


def main(args) -> int:
    path = Path(args.file)
    if path.exists() and not args.force:
        runconfig.fail("sil keygen", f"{args.file} exists (use --force to replace it)")
    try:
        signing.write_key(path, os.urandom(32))
    except OSError as e:
        runconfig.fail("sil keygen", f"cannot write {args.file}: {e.strerror}")
    print(f"signing key written to {args.file} (mode 0600, fingerprint "
          f"{signing.fingerprint(signing.load_key(path))})")
    return 0
