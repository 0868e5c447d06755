"""Run folders, their JSON files, and crash-safe columnar rollouts of B runs at once.

`folders` names every file of a run folder. Every file is written to a temporary name in
the same folder and moved into place with `os.replace`, so a run killed at any moment
leaves only complete files: a crashed run's rollout is its complete parts, readable with
`load_rollout`.

A rollout has one declared schema, `rollout_schema`, built from the names of the
sensations, emotions, behaviours and lamps: the writer stores exactly those columns and
the viewer checks a rollout against the same schema.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import glob
import json
import math
import os
import re
import secrets
import shutil
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from emorl.experiments import folders
from emorl.experiments.folders import (
    PART_NAME,
    PARTS_DIR,
    ROLLOUT_FILE,
    RUN_STATES,
    STATE_FAILED,
    STATE_FINISHED,
    STATE_RUNNING,
    STATUS_FILE,
)
from emorl.experiments.process import writer, writer_alive
from emorl.mind.emotions import EMOTIONS, MOODS
from emorl.mind.sensations import SENSATIONS
from emorl.world.khepera import N_IR

PART_PATTERN = re.compile(folders.PART_PATTERN)

PART_COMPRESSION = "snappy"
"""Parts are transient and written on the control loop's time, so they favour speed."""
ROLLOUT_COMPRESSION = "zstd"
ROLLOUT_COMPRESSION_LEVEL = 3
MERGED_ROW_GROUP_ROWS = 65_536
"""Row-group size of the merged rollout: large enough to compress well, small enough
that merging never holds more than one group of rows in memory."""

JSON_INDENT = 2
_TEMP_TOKEN_BYTES = 4


class RunFolderError(ValueError):
    """A run folder or one of its files is missing, malformed or in the way.

    The message is one line naming the path, the problem and the fix.
    """


def _one_line(error: BaseException) -> str:
    """Library errors (pyarrow's especially) can span lines; our messages must not."""
    return " ".join(str(error).split()) or type(error).__name__


# --------------------------------------------------------------------------- JSON


def _jsonable(value: Any, where: str, path: Path) -> Any:
    """Convert numpy values, paths, tuples and dataclasses into plain JSON values.

    Non-finite floats become null: strict JSON, so a browser can read it too.
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.generic | np.ndarray):
        return _jsonable(value.tolist(), where, path)
    if isinstance(value, enum.Enum):
        return _jsonable(value.value, where, path)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {field.name: getattr(value, field.name) for field in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        converted = {}
        for key, item in value.items():
            if isinstance(key, bool) or not isinstance(key, str | int):
                raise RunFolderError(
                    f"{path}: key {key!r} at {where or 'top level'} is a {type(key).__name__};"
                    " JSON keys must be strings, convert it first"
                )
            converted[str(key)] = _jsonable(item, f"{where}.{key}" if where else str(key), path)
        return converted
    if isinstance(value, list | tuple):
        return [_jsonable(item, f"{where}[{i}]", path) for i, item in enumerate(value)]
    raise RunFolderError(
        f"{path}: value at {where or 'top level'} is a {type(value).__name__}, which has no"
        " JSON form; convert it to a number, string, list or dict first"
    )


def json_bytes(obj: Any, path: Path = Path("<json>")) -> bytes:
    """The exact bytes `write_json` writes: sorted keys, fixed indent, trailing newline."""
    text = json.dumps(
        _jsonable(obj, "", path),
        sort_keys=True,
        indent=JSON_INDENT,
        ensure_ascii=False,
        allow_nan=False,
    )
    return (text + "\n").encode("utf-8")


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Have `write` fill a temporary file in the same folder, fsync it, then os.replace it.

    Readers see the old file or the complete new one, never a torn one. `write` gets a
    path rather than a handle so pyarrow can write natively (twice as fast as through a
    Python file object).
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise RunFolderError(
            f"{path}: folder {path.parent} does not exist; create the run folder first"
        )
    temp = path.with_name(f".{path.name}.{secrets.token_hex(_TEMP_TOKEN_BYTES)}.tmp")
    try:
        write(temp)
        fd = os.open(temp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def _write_bytes(data: bytes) -> Callable[[Path], None]:
    def write(temp: Path) -> None:
        with open(temp, "xb") as handle:  # "x": never clobber another writer's temp file
            handle.write(data)

    return write


def write_json(path: Path, obj: Any) -> None:
    """Atomically write `obj` as JSON; identical inputs give identical bytes."""
    _atomic_write(Path(path), _write_bytes(json_bytes(obj, Path(path))))


def read_json(path: Path, fix: str = "restore or delete it") -> dict[str, Any]:
    """Read a JSON object written by `write_json`; `fix` ends the error of a file that is
    not one."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RunFolderError(f"{path} does not exist; check the path") from None
    except (OSError, UnicodeDecodeError) as error:
        raise RunFolderError(f"{path} cannot be read ({_one_line(error)})") from error
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise RunFolderError(f"{path} is not valid JSON ({_one_line(error)}); {fix}") from error
    if not isinstance(value, dict):
        raise RunFolderError(
            f"{path} holds a JSON {type(value).__name__}, expected an object; {fix}"
        )
    return value


def config_number(config: dict[str, Any], dotted: str, path: Path, positive: bool = True) -> float:
    """A number a run's config.json holds at `dotted` ('task.control_timestep'), or one
    line naming the file and the field if an edit broke it."""
    value: Any = config
    for key in dotted.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if not number or not math.isfinite(value) or (positive and not value > 0):
        kind = "a positive number" if positive else "a number"
        raise RunFolderError(
            f"{path}: {dotted} is {value!r}, not {kind}; restore the file or re-run"
        )
    return float(value)


# --------------------------------------------------------------------------- status


def write_status(
    folder: Path, state: str, rows: int = 0, error: str | None = None
) -> dict[str, Any]:
    """Record how far a run got, for resuming sweeps and for viewers following it live."""
    if state not in RUN_STATES:
        raise ValueError(f"run state {state!r} is not one of {', '.join(RUN_STATES)}")
    status = {"state": state, "error": error, "rows": int(rows), **writer()}
    write_json(Path(folder) / STATUS_FILE, status)
    return status


def describe_state(status: dict[str, Any]) -> str:
    """A run's state in words: running, finished, failed, or stopped (killed)."""
    if status["state"] == STATE_RUNNING and not writer_alive(status):
        return f"stopped: its process ({status['pid']}) is gone after {status['rows']} rows"
    return status["state"]


def read_status(folder: Path) -> dict[str, Any]:
    """The run's status.json, checked to have a known state and a row count."""
    folder = Path(folder)
    _require_run_folder(folder)
    path = folder / STATUS_FILE
    status = read_json(path)
    if status.get("state") not in RUN_STATES:
        raise RunFolderError(
            f"{path}: state {status.get('state')!r} is not one of {', '.join(RUN_STATES)};"
            " restore the file or re-run"
        )
    rows = status.get("rows")
    if isinstance(rows, bool) or not isinstance(rows, int) or rows < 0:
        raise RunFolderError(
            f"{path}: rows {rows!r} is not a row count; restore the file or re-run"
        )
    return status


def run_is_finished(folder: Path) -> bool:
    """Whether a sweep can skip this run: status finished and the rollout merged.

    A folder that does not exist, or has no status.json, is simply not finished; a
    corrupt status.json is an error, so that nobody silently re-runs over it.
    """
    folder = Path(folder)
    if not (folder / STATUS_FILE).is_file():
        return False
    status = read_status(folder)
    if status["state"] != STATE_FINISHED:
        return False
    return status["rows"] == 0 or (folder / ROLLOUT_FILE).is_file()


def _require_run_folder(folder: Path) -> None:
    if not folder.exists():
        raise RunFolderError(f"{folder} does not exist; check the run folder path")
    if not folder.is_dir():
        raise RunFolderError(f"{folder} is not a folder; point at a run folder")
    if not (folder / STATUS_FILE).is_file():
        raise RunFolderError(
            f"{folder} is not an emorl run folder (no {STATUS_FILE});"
            " point at a folder written by emorl run"
        )


def create_run_folder(path: Path, overwrite: bool = False) -> Path:
    """Create an empty run folder marked running.

    An existing non-empty folder is left alone unless `overwrite`, and even then only
    deleted if it is a run folder (has status.json): overwrite must never wipe a folder
    emorl did not make.
    """
    path = Path(path)
    if path.is_symlink():
        raise RunFolderError(f"{path} is a symlink; pick another --out")
    if path.exists() and not path.is_dir():
        raise RunFolderError(f"{path} exists and is not a folder; pick another --out")
    if path.is_dir() and any(path.iterdir()):
        if not overwrite:
            raise RunFolderError(f"{path} already exists; pass --overwrite or pick another --out")
        if not (path / STATUS_FILE).is_file():
            raise RunFolderError(
                f"{path} is not an emorl run folder (no {STATUS_FILE}), so --overwrite will not"
                " delete it; pick another --out or remove it yourself"
            )
        shutil.rmtree(path)
    path.mkdir(parents=True, exist_ok=True)
    write_status(path, STATE_RUNNING, rows=0)
    return path


def prepare_run_folder(path: Path, overwrite: bool = False) -> Path:
    """The folder a run writes into, created empty and marked running.

    Usually `path` itself (see `create_run_folder`). To overwrite an existing run it is a
    fresh hidden sibling instead, which `commit_run_folder` swaps in only once the new run
    has finished: a run that fails leaves the old one as it was.
    """
    path = Path(path)
    if overwrite and path.is_dir() and not path.is_symlink() and any(path.iterdir()):
        if not (path / STATUS_FILE).is_file():
            create_run_folder(path, overwrite=True)  # refuses, in one line
        temp = path.parent / f".{path.name}{NEW_SUFFIX}{os.getpid()}"
        if temp.exists():
            shutil.rmtree(temp)
        for stale in path.parent.glob(f".{glob.escape(path.name)}{NEW_SUFFIX}*"):
            if stale.is_dir() and not _writer_alive_in(stale):  # a killed rerun's leftovers
                shutil.rmtree(stale, ignore_errors=True)
        return create_run_folder(temp)
    return create_run_folder(path, overwrite)


def _writer_alive_in(folder: Path) -> bool:
    """Whether the process writing a run folder still runs (True if it cannot be told)."""
    from emorl.experiments.process import writer_alive

    try:
        return writer_alive(read_status(folder))
    except RunFolderError:
        return False  # no readable status: nothing of value in it


def commit_run_folder(written: Path, path: Path) -> None:
    """Put a finished run's folder in place: the old run goes only once the new is there."""
    if Path(written) == Path(path):
        return
    old = path.parent / f".{path.name}{OLD_SUFFIX}{os.getpid()}"
    if old.exists():
        shutil.rmtree(old)
    if path.exists():  # (someone may have removed the old run meanwhile)
        path.rename(old)
    Path(written).rename(path)
    if old.exists():
        shutil.rmtree(old)


def discard_run_folder(written: Path, path: Path) -> None:
    """Drop a failed overwrite's new folder; the old run stays (nothing to do otherwise)."""
    if Path(written) != Path(path) and Path(written).exists():
        shutil.rmtree(written)


NEW_SUFFIX, OLD_SUFFIX = ".new-", ".old-"
"""Name parts of the hidden siblings of an overwrite (with the process id)."""


# --------------------------------------------------------------------------- the schema


@dataclasses.dataclass(frozen=True)
class Column:
    """A group of rollout columns: `key` alone, or key_<suffix> for each suffix."""

    key: str
    kind: str
    """'float64', 'int64', 'bool', or 'string' (stored as codes into `suffixes`' place:
    a string column's `categories`)."""
    suffixes: tuple[str, ...] = ()
    categories: tuple[str, ...] = ()
    """A string column's possible values."""

    @property
    def names(self) -> list[str]:
        return [f"{self.key}_{s}" for s in self.suffixes] if self.suffixes else [self.key]

    @property
    def width(self) -> int:
        return max(1, len(self.suffixes))

    @property
    def arrow(self) -> pa.DataType:
        return pa.string() if self.kind == "string" else pa.from_numpy_dtype(np.dtype(self.kind))

    @property
    def buffer_dtype(self) -> np.dtype:
        return np.dtype(np.int16 if self.kind == "string" else self.kind)


def _numbered(n: int) -> tuple[str, ...]:
    return tuple(str(i) for i in range(n))


def rollout_schema(choices: Sequence[str], n_lamps: int, n_sensors: int = N_IR) -> list[Column]:
    """The columns of a rollout, in order: one row per control step of one run."""
    f, sensed = "float64", _numbered(n_sensors)
    return [
        Column("step", "int64"),
        Column("time", f),
        Column("x", f),
        Column("y", f),
        Column("heading", f),
        Column("command", f, _numbered(2)),
        Column("wheel", f, _numbered(2)),
        Column("ir", f, sensed),
        Column("light", f, sensed),
        Column("energy", f),
        Column("eating", f),
        Column("odour", f),
        Column("contact_force", f),
        Column("bump", "bool"),
        Column("lamp_lit", "bool", _numbered(n_lamps)),
        Column("lamp_energy", f, _numbered(n_lamps)),
        Column("lamp_window", f, _numbered(n_lamps)),
        Column("deaths", "int64"),
        Column("collisions", "int64"),
        Column("eaten", f),
        Column("sensation", f, SENSATIONS),
        Column("feeling", f, SENSATIONS),
        Column("hormone", f, SENSATIONS),
        Column("emotion", f, EMOTIONS),
        Column("dominant", "string", categories=MOODS),
        Column("behaviour", "string", categories=tuple(choices)),
        Column("decision", "bool"),
        Column("reward", f),
        Column("td_error", f),
        Column("q", f, tuple(choices)),
    ]


def arrow_schema(columns: Sequence[Column]) -> pa.Schema:
    """The Arrow schema of a rollout with these columns."""
    return pa.schema([(name, c.arrow) for c in columns for name in c.names])


def schema_problem(table_schema: pa.Schema, columns: Sequence[Column]) -> str | None:
    """What makes a rollout's schema differ from the declared one, or None if it matches."""
    expected = arrow_schema(columns)
    names = set(table_schema.names)
    missing = [name for name in expected.names if name not in names]
    if missing:
        return f"lacks columns {missing[:5]}"
    for field in expected:
        found = table_schema.field(field.name).type
        if found != field.type:
            return f"has column {field.name!r} of type {found}, expected {field.type}"
    return None


# --------------------------------------------------------------------------- writing


def _string_columns(schema: pa.Schema) -> list[str]:
    """Dictionary-encode only strings: trying it on float columns triples the write time."""
    return [field.name for field in schema if pa.types.is_string(field.type)]


def _write_part(path: Path, table: pa.Table) -> None:
    _atomic_write(
        path,
        lambda temp: pq.write_table(
            table,
            str(temp),
            compression=PART_COMPRESSION,
            use_dictionary=_string_columns(table.schema),
        ),
    )


@contextlib.contextmanager
def _memory_handed_back():
    """Arrow allocates from the C library's allocator inside this block.

    The merge passes the whole rollout through large, short-lived tables (each part read,
    each row group written). mimalloc, Arrow's default, keeps freed pages mapped, so each
    would add to the run's resident size for good; glibc hands large blocks straight back.
    The file is the same byte for byte; a default run peaks ~60 MB lower
    (docs/performance.md, "Memory").
    """
    previous = pa.default_memory_pool()
    pa.set_memory_pool(pa.system_memory_pool())
    try:
        yield
    finally:
        pa.set_memory_pool(previous)


class RolloutWriter:
    """Buffers one row per control step of each of B runs, and writes each run's rollout
    into its own run folder in crash-safe chunks.

    Rows are columns of (chunk_rows, B, width) buffers, one per `Column`; `append` takes one
    (B, width) array per column key. Each full buffer becomes one part per run,
    `rollout/part-NNNNN.parquet`, and that run's status.json row count is updated. A run is
    closed on its own (`close`): finished, its parts merge into `rollout.parquet`; failed,
    its rows so far stay in parts. The runs' schemas differ only in names (a run's choices
    name its Q columns); their column shapes must agree.
    """

    def __init__(
        self, folders: Sequence[Path], schemas: Sequence[Sequence[Column]], chunk_rows: int
    ) -> None:
        if isinstance(chunk_rows, bool) or not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ValueError(f"chunk_rows must be a positive int, got {chunk_rows!r}")
        self.folders = [Path(f) for f in folders]
        for folder in self.folders:
            status = read_status(folder)
            if status["state"] != STATE_RUNNING:
                raise RunFolderError(
                    f"{folder} is marked {status['state']}; create a new run folder"
                    " (create_run_folder) before writing a rollout"
                )
            parts = folder / PARTS_DIR
            if (folder / ROLLOUT_FILE).exists() or (parts.exists() and any(parts.iterdir())):
                raise RunFolderError(
                    f"{folder} already holds a rollout; create a new run folder"
                    " (create_run_folder with overwrite) instead of appending to it"
                )
            parts.mkdir(exist_ok=True)
        self.schemas = [list(s) for s in schemas]
        shapes = {tuple((c.key, c.kind, c.width) for c in s) for s in self.schemas}
        if len(shapes) != 1:
            raise ValueError("the runs of a batch must record the same column shapes")
        n = len(self.folders)
        self.chunk_rows = chunk_rows
        self._buffers = {
            c.key: np.zeros((chunk_rows, n, *([c.width] if c.suffixes else [])), c.buffer_dtype)
            for c in self.schemas[0]
        }
        """Per column group, (chunk_rows, B) or (chunk_rows, B, width) for a vector: a step's
        rows of all runs side by side, written in one contiguous copy."""
        self._buffered = 0
        self._written = np.zeros(n, dtype=np.int64)
        self._parts = 0
        self._flushed = np.full(n, -1)
        """The last part each run has written."""
        self.open = np.ones(n, dtype=bool)
        """(B,) runs still recording."""

    @property
    def rows(self) -> np.ndarray:
        """(B,) rows appended to each run so far, written or buffered."""
        return self._written + np.where(self.open, self._buffered, 0)

    def append(self, values: Mapping[str, Any]) -> None:
        """Store one row of every run: for each column key a (B,) or (B, width) array, or one
        value for all runs."""
        if not self.open.any():
            raise RunFolderError(f"{self.folders[0]}: the rollout writer is closed")
        if len(values) != len(self._buffers) or self._written.sum() + self._buffered == 0:
            missing = sorted(set(self._buffers) - set(values))
            extra = sorted(set(values) - set(self._buffers))
            if missing or extra:
                raise ValueError(f"rollout row lacks {missing} and has unknown {extra}")
        if self._buffered == self.chunk_rows:  # the last flush failed: retry it first
            self._flush()
        i = self._buffered
        for key, buffer in self._buffers.items():
            buffer[i] = values[key]
        self._buffered = i + 1
        if self._buffered == self.chunk_rows:
            self._flush()

    def _table(self, run: int, n: int) -> pa.Table:
        """Run `run`'s first n buffered rows as an Arrow table, columns in schema order."""
        arrays = []
        for column in self.schemas[run]:
            block = self._buffers[column.key][:n, run]
            if column.kind == "string":
                arrays.append(pa.array(column.categories).take(pa.array(block)))
            elif not column.suffixes:
                arrays.append(pa.array(block))
            else:
                arrays.extend(
                    pa.array(np.ascontiguousarray(block[:, j])) for j in range(column.width)
                )
        return pa.Table.from_arrays(arrays, schema=arrow_schema(self.schemas[run]))

    def _flush(self, runs: Sequence[int] | None = None) -> None:
        """Write the buffered rows of the open runs (or of `runs`) as their next parts.

        A run whose part is written is not written again if another run's write fails
        (a full disk, say): the next append retries only the runs still unwritten.
        """
        n = self._buffered
        if n == 0:
            return
        for run in np.flatnonzero(self.open) if runs is None else runs:
            if self._flushed[run] == self._parts:
                continue
            folder = self.folders[run]
            part = folder / PARTS_DIR / PART_NAME.format(index=self._parts)
            _write_part(part, self._table(run, n))
            self._flushed[run] = self._parts
            self._written[run] += n
            write_status(folder, STATE_RUNNING, rows=int(self._written[run]))
        if runs is None:
            self._parts += 1
            self._buffered = 0

    def close(
        self, run: int, finished: bool = True, error: str | None = None, mark: bool = True
    ) -> None:
        """Close one run: flush its rows; then merge and mark it finished, or mark it failed
        with `error`. With `mark` False a finished run is merged but still says running: the
        caller marks it finished once everything else is written. Closing twice does
        nothing. If the flush or merge itself fails the run is marked failed with that error
        (its parts stay readable) and it propagates."""
        if not self.open[run]:
            return
        folder = self.folders[run]
        try:
            self._flush([run])
            self.open[run] = False
            if finished:
                _merge(folder)
        except BaseException as failure:
            self.open[run] = False
            write_status(
                folder, STATE_FAILED, rows=int(self._written[run]), error=_one_line(failure)
            )
            raise
        if finished and not mark:
            return
        state = STATE_FINISHED if finished else STATE_FAILED
        write_status(folder, state, rows=int(self._written[run]), error=error)

    def close_all(self, finished: bool = True, error: str | None = None) -> None:
        """Close every run still open (the end of a batch, or a failure of all of it)."""
        for run in np.flatnonzero(self.open):
            self.close(int(run), finished, error)


def _merge(folder: Path) -> None:
    """Stream a run's parts, in order, into one rollout.parquet, then remove them."""
    parts_dir = folder / PARTS_DIR
    parts = _part_paths(parts_dir)
    if parts:
        with _memory_handed_back():
            schema = _read_parquet(parts[0]).schema

            def write(temp: Path) -> None:
                with pq.ParquetWriter(
                    str(temp),
                    schema,
                    compression=ROLLOUT_COMPRESSION,
                    compression_level=ROLLOUT_COMPRESSION_LEVEL,
                    use_dictionary=_string_columns(schema),
                ) as writer:
                    pending: pa.Table | None = None
                    for part in parts:
                        table = _read_parquet(part)
                        pending = table if pending is None else pa.concat_tables([pending, table])
                        # Fixed-size row groups: the file depends on the rows only.
                        while pending.num_rows >= MERGED_ROW_GROUP_ROWS:
                            writer.write_table(pending.slice(0, MERGED_ROW_GROUP_ROWS))
                            pending = pending.slice(MERGED_ROW_GROUP_ROWS)
                    if pending is not None and pending.num_rows:
                        writer.write_table(pending)

            _atomic_write(folder / ROLLOUT_FILE, write)
    shutil.rmtree(parts_dir)


# --------------------------------------------------------------------------- reading


def _read_parquet(path: Path) -> pa.Table:
    """Read one Parquet file; a truncated or corrupt file is a RunFolderError.

    FileNotFoundError passes through: a live run may have just merged its parts.
    """
    try:
        with open(path, "rb") as handle:
            return pq.ParquetFile(handle).read()
    except FileNotFoundError:
        raise
    except (pa.ArrowException, OSError) as error:
        raise RunFolderError(
            f"{path} is truncated or corrupt ({_one_line(error)}); re-run to regenerate it"
        ) from error


def _part_paths(parts_dir: Path) -> list[Path]:
    """The parts in order; a gap in the numbering means a part went missing."""
    if not parts_dir.is_dir():
        return []
    numbered = sorted(
        (int(match.group(1)), entry)
        for entry in parts_dir.iterdir()
        if (match := PART_PATTERN.match(entry.name))
    )
    for expected, (index, entry) in enumerate(numbered):
        if index != expected:
            missing = parts_dir / PART_NAME.format(index=expected)
            raise RunFolderError(
                f"{missing} is missing (found {entry.name} after it); the rollout has a gap,"
                " re-run to regenerate it"
            )
    return [entry for _, entry in numbered]


def _read_parts(folder: Path) -> pa.Table | None:
    parts = _part_paths(folder / PARTS_DIR)
    if not parts:
        return None
    tables = [_read_parquet(part) for part in parts]
    for part, table in zip(parts[1:], tables[1:], strict=True):
        if not table.schema.equals(tables[0].schema):
            raise RunFolderError(
                f"{part} has different columns from {parts[0].name}; re-run to regenerate it"
            )
    return pa.concat_tables(tables)


def load_rollout(folder: Path) -> pa.Table:
    """The run's rollout: rollout.parquet, or the parts so far of a live or crashed run."""
    folder = Path(folder)
    status = read_status(folder)
    merged = folder / ROLLOUT_FILE
    table = None
    try:
        table = _read_parquet(merged) if merged.exists() else _read_parts(folder)
    except FileNotFoundError:
        # The run finished between listing and reading its parts: read the merged file.
        if merged.exists():
            table = _read_parquet(merged)
    if table is None and status["state"] == STATE_FINISHED and status["rows"]:
        raise RunFolderError(
            f"{merged} is missing although the run finished with {status['rows']} rows;"
            " re-run to regenerate it"
        )
    if table is None:
        raise RunFolderError(
            f"{folder} has no rollout yet (status {status['state']}, {status['rows']} rows);"
            " wait for the first chunk or re-run"
        )
    return table


def read_columns(folder: Path, wanted: Sequence[str]) -> pa.Table:
    """Some columns of a finished run's rollout.parquet (names, or prefixes ending in '_'),
    a missing or corrupt file being a RunFolderError."""
    path = Path(folder) / ROLLOUT_FILE
    if not path.is_file():
        raise RunFolderError(f"{path} is missing although the run recorded one; re-run it")
    try:
        names = pq.read_schema(path).names
        columns = [
            n
            for n in names
            if n in wanted or n.startswith(tuple(w for w in wanted if w.endswith("_")))
        ]
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as error:
        raise RunFolderError(
            f"{path} is truncated or corrupt ({_one_line(error)}); re-run to regenerate it"
        ) from error


def column_block(table: pa.Table, key: str) -> np.ndarray:
    """Stack the columns key_0, key_1 ... of an array-valued key back into (n, width)."""
    pattern = re.compile(rf"^{re.escape(key)}_(\d+)$")
    indices = sorted(
        int(match.group(1)) for name in table.column_names if (match := pattern.match(name))
    )
    if not indices:
        raise KeyError(f"rollout has no columns {key}_0, {key}_1 ...; {key!r} was not an array")
    if indices != list(range(len(indices))):
        raise KeyError(f"rollout columns for {key!r} are not numbered 0..n-1: {indices}")
    columns = [table.column(f"{key}_{i}").to_numpy() for i in indices]
    return np.stack(columns, axis=1)
