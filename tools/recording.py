"""`python -m tools.recording finalize DIR`: finalise the journals a killed recording left in DIR, rewrite its manifest.

A recording (`tools.drive ... record=true`, tools/recorder/recorder.py) journals every tick and
finalises the journal into its shard on every normal way out; a journal left by a killed run is
finalised by the next recording into the same folder, or by this command.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dataset_format import SHARD_DIR, SHARD_PREFIX
from tools.recorder.recorder import JOURNAL_SUFFIX, check_not_collection, finalize_leftovers, write_manifest


def main(argv: list[str] | None = None) -> int:
    """`python -m tools.recording finalize DIR`: finalise a killed run's journals in DIR and rewrite its manifest."""
    parser = argparse.ArgumentParser(prog="python -m tools.recording", description=main.__doc__)
    parser.add_argument("command", choices=["finalize"])
    parser.add_argument("dir", type=Path, help="a record_dir")
    args = parser.parse_args(argv)
    root = args.dir
    if not (root / SHARD_DIR).is_dir():
        print(f"tools.recording: error: {root} is not a record_dir (no {SHARD_DIR}/ folder)", file=sys.stderr)
        return 2
    try:
        check_not_collection(root)
    except ValueError as exc:
        print(f"tools.recording: error: {exc}", file=sys.stderr)
        return 2
    written = finalize_leftovers(root)
    manifest = write_manifest(root)
    live = [p.name for p in (root / SHARD_DIR).glob(f"{SHARD_PREFIX}*{JOURNAL_SUFFIX}")]
    print(
        f"finalised {len(written)} journal(s); {manifest['episodes']} episodes, {manifest['samples']} frames in {root}"
        + (f"; still recording: {', '.join(sorted(live))}" if live else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
