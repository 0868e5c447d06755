"""Run folders and crash-safe rollouts.

A run folder is what `emorl run` leaves behind and what `emorl view` and the sweep
report read::

    runs/x/
        config.json      the full resolved config (written by the caller, `write_json`)
        metadata.json    versions, numeric kernels, model hash, seed (the caller, `write_json`)
        status.json      {"state": "running" | "finished" | "failed", "error": ..., "rows": ...}
        rollout/         part-00000.parquet, part-00001.parquet ... while a run is going
        rollout.parquet  the merged rollout, once the run finished
        summary.json
        figures/

Every file is written to a temporary name in the same folder and moved into place with
`os.replace`, so a run killed at any moment leaves only complete files: a crashed run's
rollout is its complete parts, readable with `load_rollout`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import json
import math
import operator
import os
import re
import secrets
import shutil
import struct
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

CONFIG_FILE = "config.json"
METADATA_FILE = "metadata.json"
STATUS_FILE = "status.json"
SUMMARY_FILE = "summary.json"
FIGURES_DIR = "figures"
ROLLOUT_FILE = "rollout.parquet"
PARTS_DIR = "rollout"
PART_NAME = "part-{index:05d}.parquet"
PART_PATTERN = re.compile(r"^part-(\d+)\.parquet$")

STATE_RUNNING = "running"
STATE_FINISHED = "finished"
STATE_FAILED = "failed"
RUN_STATES = (STATE_RUNNING, STATE_FINISHED, STATE_FAILED)

DEFAULT_CHUNK_ROWS = 2000
"""Rows per Parquet part: 40 s of simulated time at a 20 ms control step."""

PART_COMPRESSION = "snappy"
"""Parts are transient and written on the control loop's time, so they favour speed."""
ROLLOUT_COMPRESSION = "zstd"
ROLLOUT_COMPRESSION_LEVEL = 3
MERGED_ROW_GROUP_ROWS = 65_536
"""Row-group size of the merged rollout: large enough to compress well, small enough
that merging never holds more than one group of rows in memory."""

JSON_INDENT = 2
_TEMP_TOKEN_BYTES = 4
_MAX_KEYS_SHOWN = 5

# Scalar columns are packed with one `struct` call per row, so each numpy dtype needs
# the struct code of the same size ("=" is native byte order, standard sizes, no padding).
_STRUCT_CODES = {
    np.dtype(np.bool_): "?",
    np.dtype(np.int8): "b",
    np.dtype(np.uint8): "B",
    np.dtype(np.int16): "h",
    np.dtype(np.uint16): "H",
    np.dtype(np.int32): "i",
    np.dtype(np.uint32): "I",
    np.dtype(np.int64): "q",
    np.dtype(np.uint64): "Q",
    np.dtype(np.float16): "e",
    np.dtype(np.float32): "f",
    np.dtype(np.float64): "d",
}

RowValue = float | int | str | bool | np.ndarray | np.generic
Row = Mapping[str, RowValue]


class RunFolderError(ValueError):
    """A run folder or one of its files is missing, malformed or in the way.

    The message is one line naming the path, the problem and the fix.
    """


class RolloutSchemaError(RunFolderError):
    """A rollout row does not match the columns fixed by the first row."""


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


def read_json(path: Path) -> dict[str, Any]:
    """Read a JSON object written by `write_json`."""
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
        raise RunFolderError(
            f"{path} is not valid JSON ({_one_line(error)}); restore or delete it"
        ) from error
    if not isinstance(value, dict):
        raise RunFolderError(
            f"{path} holds a JSON {type(value).__name__}, expected an object; restore or delete it"
        )
    return value


# --------------------------------------------------------------------------- status


def write_status(
    folder: Path, state: str, rows: int = 0, error: str | None = None
) -> dict[str, Any]:
    """Record how far a run got, for resuming sweeps and for viewers following it live."""
    if state not in RUN_STATES:
        raise ValueError(f"run state {state!r} is not one of {', '.join(RUN_STATES)}")
    status = {"state": state, "error": error, "rows": int(rows)}
    write_json(Path(folder) / STATUS_FILE, status)
    return status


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


# --------------------------------------------------------------------------- writing


@dataclasses.dataclass(frozen=True)
class _Field:
    """One key of a rollout row: a scalar, a string, or a 1-D array of `width` elements."""

    key: str
    kind: str  # "scalar" | "string" | "array"
    dtype: np.dtype
    width: int = 1

    @property
    def columns(self) -> list[str]:
        if self.kind == "array":
            return [f"{self.key}_{i}" for i in range(self.width)]
        return [self.key]

    def describe(self) -> str:
        if self.kind == "string":
            return "str"
        if self.kind == "array":
            return f"{self.dtype} array of shape ({self.width},)"
        return f"{self.dtype} scalar"


def _field_for(key: Any, value: Any) -> _Field:
    """The column type a first-row value fixes for the rest of the run."""
    if not isinstance(key, str) or not key:
        raise RolloutSchemaError(f"rollout key {key!r} must be a non-empty str")
    if isinstance(value, str):
        return _Field(key, "string", np.dtype(object))
    if isinstance(value, np.ndarray) and value.ndim > 0:
        if value.ndim != 1 or value.size == 0:
            raise RolloutSchemaError(
                f"rollout key {key!r} has shape {value.shape}; only non-empty 1-D arrays"
                " are stored, flatten it or split it into several keys"
            )
        if value.dtype not in _STRUCT_CODES:
            raise RolloutSchemaError(
                f"rollout key {key!r} is a {value.dtype} array; only bool, int and float"
                " arrays are stored"
            )
        return _Field(key, "array", value.dtype.newbyteorder("="), value.shape[0])
    if isinstance(value, np.generic | np.ndarray):
        dtype = value.dtype
    elif isinstance(value, bool):
        dtype = np.dtype(np.bool_)
    elif isinstance(value, int):
        dtype = np.dtype(np.int64)
    elif isinstance(value, float):
        dtype = np.dtype(np.float64)
    else:
        raise RolloutSchemaError(
            f"rollout key {key!r} is a {type(value).__name__}; store a number, bool, str or"
            " numpy array (convert lists with np.asarray)"
        )
    dtype = dtype.newbyteorder("=")
    if dtype not in _STRUCT_CODES:
        raise RolloutSchemaError(
            f"rollout key {key!r} is a {dtype} value; store a bool, int or float"
        )
    return _Field(key, "scalar", dtype)


@dataclasses.dataclass(frozen=True)
class RowOrder:
    """The keys of a rollout row by kind, in the order `RolloutWriter.append_values` takes."""

    scalars: tuple[str, ...]
    arrays: tuple[str, ...]
    strings: tuple[str, ...]


def _tuple_getter(keys: list[str]) -> Callable[[Row], tuple[Any, ...]]:
    """itemgetter, but always returning a tuple (itemgetter of one key does not)."""
    if len(keys) == 1:
        (key,) = keys
        return lambda row: (row[key],)
    return operator.itemgetter(*keys)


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
    """Buffers one row per control step and writes the rollout in crash-safe chunks.

    The first row fixes the columns: scalars keep their type (Python float -> float64,
    int -> int64, bool -> bool, numpy scalars their own dtype), strings become string
    columns and a 1-D array `ir` of 8 elements becomes columns ir_0 .. ir_7. Later rows
    must have the same keys, array shapes and array dtypes; scalars are converted to the
    column's type, and a value that cannot be (a float in an int column, a str in a float
    column) is rejected like a missing key. A rejected row is not stored and the writer
    stays usable.

    Rows live in preallocated numpy buffers of `chunk_rows` rows; each full buffer is
    written as `rollout/part-NNNNN.parquet` and status.json's row count is updated.
    `close()` merges the parts into `rollout.parquet`. As a context manager an exception
    marks the run failed, keeps what was appended, and propagates.
    """

    def __init__(self, folder: Path, chunk_rows: int = DEFAULT_CHUNK_ROWS) -> None:
        folder = Path(folder)
        if isinstance(chunk_rows, bool) or not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ValueError(f"chunk_rows must be a positive int, got {chunk_rows!r}")
        status = read_status(folder)
        if status["state"] != STATE_RUNNING:
            raise RunFolderError(
                f"{folder} is marked {status['state']}; create a new run folder"
                " (create_run_folder) before writing a rollout"
            )
        parts_dir = folder / PARTS_DIR
        if (folder / ROLLOUT_FILE).exists() or (parts_dir.exists() and any(parts_dir.iterdir())):
            raise RunFolderError(
                f"{folder} already holds a rollout; create a new run folder"
                " (create_run_folder with overwrite) instead of appending to it"
            )
        parts_dir.mkdir(exist_ok=True)
        self.folder = folder
        self.chunk_rows = chunk_rows
        self._parts_dir = parts_dir
        self._fields: list[_Field] | None = None
        self._n_keys = 0
        self._buffered = 0  # rows in the buffers, not yet in a part
        self._rows_written = 0  # rows already in parts
        self._parts = 0
        self._closed = False

    # ---- schema

    def _start(self, row: Row) -> None:
        """Fix the schema from the first row and allocate the column buffers."""
        if not isinstance(row, Mapping) or not row:
            raise RolloutSchemaError(
                f"{self.folder}: the first rollout row is {type(row).__name__}"
                f"{' (empty)' if isinstance(row, Mapping) else ''}; append a non-empty dict"
                " of column name to value"
            )
        fields = [_field_for(key, value) for key, value in row.items()]
        names = [name for field in fields for name in field.columns]
        clashes = sorted({name for name in names if names.count(name) > 1})
        if clashes:
            raise RolloutSchemaError(
                f"{self.folder}: rollout columns {clashes} clash (an array key expands to"
                " key_0, key_1 ...); rename one of the keys"
            )
        scalars = [field for field in fields if field.kind == "scalar"]
        # All scalar columns of a row are packed with one struct call into a record buffer.
        self._scalar_getter = _tuple_getter([field.key for field in scalars]) if scalars else None
        self._packer = struct.Struct("=" + "".join(_STRUCT_CODES[f.dtype] for f in scalars))
        record_dtype = np.dtype([(field.key, field.dtype) for field in scalars])
        if record_dtype.itemsize != self._packer.size:
            raise AssertionError("record dtype and struct layout disagree")
        self._record = np.zeros(self.chunk_rows, dtype=record_dtype)
        self._record_bytes = memoryview(self._record.view(np.uint8)) if scalars else None
        # Arrays are copied row by row into (chunk_rows, width) buffers through flat
        # memoryviews: the copy checks shape and dtype for free and costs a fraction of
        # numpy's item assignment.
        self._arrays = {
            field.key: np.zeros((self.chunk_rows, field.width), dtype=field.dtype)
            for field in fields
            if field.kind == "array"
        }
        self._array_slots = [
            (key, memoryview(buffer.reshape(-1)), buffer.shape[1])
            for key, buffer in self._arrays.items()
        ]
        self._strings = {
            field.key: np.empty(self.chunk_rows, dtype=object)
            for field in fields
            if field.kind == "string"
        }
        self._fields = fields
        self._n_keys = len(fields)
        self._order = RowOrder(
            scalars=tuple(field.key for field in scalars),
            arrays=tuple(self._arrays),
            strings=tuple(self._strings),
        )
        self._string_buffers = tuple(self._strings.values())

    @property
    def columns(self) -> list[str]:
        """Column names in rollout order (empty until the first row)."""
        return [name for field in self._fields or [] for name in field.columns]

    @property
    def order(self) -> RowOrder | None:
        """The keys by kind that `append_values` takes (None until the first row)."""
        return self._order if self._fields is not None else None

    @property
    def rows(self) -> int:
        """Rows appended so far, written or still buffered."""
        return self._rows_written + self._buffered

    @property
    def closed(self) -> bool:
        return self._closed

    # ---- appending

    def append(self, row: Row) -> None:
        """Store one row; writes a part every `chunk_rows` rows."""
        if self._closed:
            raise RunFolderError(f"{self.folder}: the rollout writer is closed; open a new run")
        if self._fields is None:
            self._start(row)
        if self._buffered == self.chunk_rows:  # the last flush failed: retry before storing
            self._flush()
        i = self._buffered
        try:
            if len(row) != self._n_keys:
                raise KeyError("number of keys")
            # A missing key raises KeyError here; with the key count equal, no KeyError
            # means the key sets are equal.
            if self._scalar_getter is not None:
                self._packer.pack_into(
                    self._record_bytes, i * self._packer.size, *self._scalar_getter(row)
                )
            for key, flat, width in self._array_slots:
                start = i * width
                flat[start : start + width] = row[key]
            for key, buffer in self._strings.items():
                value = row[key]
                if not isinstance(value, str):
                    raise TypeError(key)
                buffer[i] = value
        except Exception as error:
            self._reject(row, error)
        self._stored(i)

    def append_values(
        self, scalars: Sequence[Any], arrays: Sequence[np.ndarray], strings: Sequence[str]
    ) -> None:
        """Store one row given as its values in `order`, after a first row through `append`.

        The same row as `append` of the dict with those keys and values (the same checks,
        the same bytes), for a caller that sends every row in one layout: it spares
        building a dict of a few dozen keys per row and looking each key up again.
        """
        if self._closed:
            raise RunFolderError(f"{self.folder}: the rollout writer is closed; open a new run")
        if self._fields is None:
            raise RolloutSchemaError(
                f"{self.folder}: append_values needs the columns fixed; append the first row"
                " as a dict"
            )
        if self._buffered == self.chunk_rows:  # the last flush failed: retry before storing
            self._flush()
        order = self._order
        sizes = (len(scalars), len(arrays), len(strings))
        if sizes != (len(order.scalars), len(order.arrays), len(order.strings)):
            raise RolloutSchemaError(
                f"{self.folder}: rollout row {self.rows} has {sizes[0]} scalars, {sizes[1]}"
                f" arrays and {sizes[2]} strings, expected {len(order.scalars)},"
                f" {len(order.arrays)} and {len(order.strings)}; send the values in"
                " writer.order"
            )
        i = self._buffered
        try:
            if self._scalar_getter is not None:
                self._packer.pack_into(self._record_bytes, i * self._packer.size, *scalars)
            for (_, flat, width), values in zip(self._array_slots, arrays, strict=True):
                start = i * width
                flat[start : start + width] = values
            for buffer, value in zip(self._string_buffers, strings, strict=True):
                if not isinstance(value, str):
                    raise TypeError(value)
                buffer[i] = value
        except Exception as error:
            self._reject(self._as_row(scalars, arrays, strings), error)
        self._stored(i)

    def _as_row(
        self, scalars: Sequence[Any], arrays: Sequence[np.ndarray], strings: Sequence[str]
    ) -> dict[str, Any]:
        """The dict of a row given by values, for the error message of a rejected one."""
        order = self._order
        row = dict(zip(order.scalars, scalars, strict=True))
        row.update(zip(order.arrays, arrays, strict=True))
        row.update(zip(order.strings, strings, strict=True))
        return row

    def _reject(self, row: Any, error: Exception) -> None:
        """Raise the schema error for a row that could not be stored."""
        # A half-stored row is harmless: it sits past the buffered count and is
        # overwritten by the next row. A rejected first row fixes no schema.
        mismatch = self._mismatch(row)
        if self.rows == 0:
            self._fields = None
        raise RolloutSchemaError(
            f"{self.folder}: rollout row {self.rows} {mismatch}; give every"
            " row the keys, shapes and types of the first row"
        ) from error

    def _stored(self, i: int) -> None:
        """Count the row just stored at buffer index `i`; write a part when the chunk is full."""
        self._buffered = i + 1
        if self._buffered == self.chunk_rows:
            self._flush()

    def _mismatch(self, row: Any) -> str:
        """Say which key of a rejected row differs from the schema (the slow path)."""
        if not isinstance(row, Mapping):
            return f"is a {type(row).__name__}, not a mapping"
        expected = {field.key for field in self._fields or []}
        missing = sorted(expected - row.keys())
        extra = sorted(map(str, row.keys() - expected))
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"lacks keys {missing[:_MAX_KEYS_SHOWN]}")
            if extra:
                parts.append(f"has new keys {extra[:_MAX_KEYS_SHOWN]}")
            return " and ".join(parts)
        for field in self._fields or []:
            value = row[field.key]
            if field.kind == "string":
                ok = isinstance(value, str)
            elif field.kind == "array":
                ok = (
                    isinstance(value, np.ndarray)
                    and value.shape == (field.width,)
                    and value.dtype == field.dtype
                )
            else:
                try:
                    struct.pack("=" + _STRUCT_CODES[field.dtype], value)
                    ok = True
                except (struct.error, TypeError, OverflowError):
                    ok = False
            if not ok:
                return (
                    f"has {field.key!r} = {_show(value)}, expected {field.describe()} as in row 0"
                )
        return "could not be stored"

    # ---- writing parts

    def _chunk_table(self) -> pa.Table:
        """The buffered rows as an Arrow table, columns in first-row order."""
        n = self._buffered
        names: list[str] = []
        arrays: list[pa.Array] = []
        for field in self._fields or []:
            if field.kind == "scalar":
                columns = [self._record[field.key][:n]]
            elif field.kind == "array":
                columns = list(self._arrays[field.key][:n].T)
            else:
                columns = [self._strings[field.key][:n]]
            for name, column in zip(field.columns, columns, strict=True):
                names.append(name)
                if field.kind == "string":
                    arrays.append(pa.array(column, type=pa.string()))
                else:
                    arrays.append(pa.array(np.ascontiguousarray(column)))
        return pa.Table.from_arrays(arrays, names=names)

    def _flush(self) -> None:
        """Write the buffered rows as the next part, then bump status.json's row count."""
        if self._buffered == 0:
            return
        part = self._parts_dir / PART_NAME.format(index=self._parts)
        _write_part(part, self._chunk_table())
        self._parts += 1
        self._rows_written += self._buffered
        self._buffered = 0
        write_status(self.folder, STATE_RUNNING, rows=self._rows_written)

    def _merge(self) -> None:
        """Stream the parts, in order, into one rollout.parquet, then remove them."""
        parts = _part_paths(self._parts_dir)
        if parts:
            with _memory_handed_back():
                self._merge_parts(parts)
        shutil.rmtree(self._parts_dir)

    def _merge_parts(self, parts: list[Path]) -> None:
        """Write the parts' rows into rollout.parquet in fixed-size row groups."""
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

        _atomic_write(self.folder / ROLLOUT_FILE, write)

    def close(self, finished: bool = True, error: str | None = None) -> None:
        """Flush the last rows; then merge and mark finished, or mark failed with `error`.

        Closing twice does nothing. If the flush or merge itself fails the run is marked
        failed with that error (parts already written stay readable) and it propagates.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._flush()
            if finished:
                self._merge()
        except BaseException as failure:
            rows = self._rows_written
            write_status(self.folder, STATE_FAILED, rows=rows, error=_one_line(failure))
            raise
        if finished:
            write_status(self.folder, STATE_FINISHED, rows=self._rows_written)
        else:
            write_status(self.folder, STATE_FAILED, rows=self._rows_written, error=error)

    def __enter__(self) -> RolloutWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close(finished=True)
            return
        message = f"{exc_type.__name__}: {_one_line(exc)}" if exc_type else _one_line(exc)
        try:
            self.close(finished=False, error=message)
        except Exception as close_error:  # keep the original exception the one raised
            exc.add_note(f"closing the rollout also failed: {_one_line(close_error)}")


def _show(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"a {value.dtype} array of shape {value.shape}"
    return f"{value!r} ({type(value).__name__})"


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
