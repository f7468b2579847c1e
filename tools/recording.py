"""`python -m tools.recording record_dir=DIR`: finalise the journals a killed recording left, rewrite the manifest.

A recording (`tools.drive ... record=true`, tools/recorder/recorder.py) journals every tick and
finalises the journal into its shard on every normal way out; a journal left by a killed run is
finalised by the next recording into the same folder, or by this command.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from dataset_format import SHARD_DIR, SHARD_PREFIX
from tools.common.cli import fail, tool_main, user_errors
from tools.recorder.recorder import JOURNAL_SUFFIX, check_not_collection, finalize_leftovers, write_manifest

TOOL = "tools.recording"


@tool_main("recording")
def main(cfg: DictConfig) -> None:
    """Finalise the folder's journals that no running recorder holds, then print what the dataset holds."""
    if cfg.record_dir is None:
        fail(TOOL, "record_dir is required: record_dir=DIR, the folder a recording wrote")
    root = Path(str(cfg.record_dir))
    if not (root / SHARD_DIR).is_dir():
        fail(TOOL, f"record_dir={root} is not a record_dir (no {SHARD_DIR}/ folder)")
    with user_errors(TOOL, ValueError):
        check_not_collection(root)
    written = finalize_leftovers(root)
    manifest = write_manifest(root)
    live = [p.name for p in (root / SHARD_DIR).glob(f"{SHARD_PREFIX}*{JOURNAL_SUFFIX}")]
    print(
        f"finalised {len(written)} journal(s); {manifest['episodes']} episodes, {manifest['samples']} frames "
        f"in {root}" + (f"; still recording: {', '.join(sorted(live))}" if live else "")
    )


if __name__ == "__main__":
    main()
