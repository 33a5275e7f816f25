"""Files a run leaves for others to read (summary.json, plant.json, params.yaml, entry.json),
written whole or not at all: a temporary file in the same folder, flushed to disk, then renamed
over the name. A reader never sees half a file, and a full disk leaves the old file (or none)
instead of a truncated one. Free of rclpy."""

from __future__ import annotations

import json
import os


def write_text_atomic(path, text: str) -> None:
    """Write `text` to `path` (UTF-8) atomically; OSError (a full disk, a read-only folder) is
    raised with nothing left under `path`'s name but what was there before."""
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        try:
            os.remove(tmp)
        except OSError:
            pass
        if isinstance(err, OSError) and err.filename is None:  # a write: name the file
            raise OSError(err.errno, err.strerror, path) from err
        raise


def write_json_atomic(path, obj, indent: int = 2) -> None:
    """json.dump of `obj` to `path`, atomically (write_text_atomic)."""
    write_text_atomic(path, json.dumps(obj, indent=indent))
