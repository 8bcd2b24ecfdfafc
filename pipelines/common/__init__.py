"""Small helpers shared by the pipelines library: atomic files, output folders, timing."""

from pipelines.common.files import (
    ensure_writable_dir,
    folder_lock,
    read_json,
    relative_path,
    require_file,
    write_json_atomic,
)
from pipelines.common.timing import median_ms

__all__ = ["folder_lock",
           "ensure_writable_dir", "median_ms", "read_json", "relative_path", "require_file", "write_json_atomic"]
