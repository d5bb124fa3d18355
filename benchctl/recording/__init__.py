"""Recording runs: the crash-safe MCAP :class:`Recorder` and run-folder/manifest helpers.

Reading run folders back is :mod:`analysis.runs`.
"""

from benchctl.recording.recorder import (
    EVENT_SCHEMA_NAME,
    METADATA_NAME,
    STATE_SCHEMA_NAME,
    Recorder,
    StateEncoder,
    jsonable,
)
from benchctl.recording.runfolder import (
    FIGURES_DIR,
    FINAL_STATUSES,
    MANIFEST_NAME,
    MCAP_NAME,
    RESULTS_NAME,
    RUN_ID_RE,
    RUN_STATUSES,
    TRIALS_NAME,
    finish_manifest,
    git_commit,
    new_run_dir,
    read_manifest,
    start_manifest,
    utc_now_iso,
    write_json_atomic,
    write_manifest,
)

__all__ = [
    "Recorder",
    "StateEncoder",
    "jsonable",
    "STATE_SCHEMA_NAME",
    "EVENT_SCHEMA_NAME",
    "METADATA_NAME",
    "MANIFEST_NAME",
    "MCAP_NAME",
    "RESULTS_NAME",
    "TRIALS_NAME",
    "FIGURES_DIR",
    "RUN_STATUSES",
    "FINAL_STATUSES",
    "RUN_ID_RE",
    "new_run_dir",
    "write_manifest",
    "read_manifest",
    "start_manifest",
    "finish_manifest",
    "write_json_atomic",
    "git_commit",
    "utc_now_iso",
]
