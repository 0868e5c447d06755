"""Run folders and rollouts, on real files: round trips, crashes, merges, bad input."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import emorl
from emorl.experiments import records
from emorl.experiments.records import (
    PARTS_DIR,
    ROLLOUT_FILE,
    STATUS_FILE,
    RolloutSchemaError,
    RolloutWriter,
    RunFolderError,
    column_block,
    create_run_folder,
    load_rollout,
    read_json,
    read_status,
    run_is_finished,
    write_json,
)

EMOTIONS = ("happiness", "sadness", "fear", "anger")
IR_SENSORS = 8
CHUNK = 10


def make_row(step: int) -> dict:
    """A control-step row with every kind of value the simulator records."""
    rng = np.random.default_rng(step)
    return {
        "time": step * 0.02,
        "step": step,
        "energy": float(rng.uniform()),
        "hunger": np.float32(rng.uniform()),
        "behaviour": np.int32(step % 3),
        "dominant": EMOTIONS[step % len(EMOTIONS)],
        "decision": step % 5 == 0,
        "ir": rng.uniform(size=IR_SENSORS),
        "q": rng.normal(size=3).astype(np.float32),
        "lamps": np.array([step % 2 == 0, True, False]),
    }


def write_rows(folder: Path, n: int, chunk_rows: int = CHUNK) -> RolloutWriter:
    """Append n rows and leave the writer open, as a crashed run would."""
    writer = RolloutWriter(folder, chunk_rows=chunk_rows)
    for step in range(n):
        writer.append(make_row(step))
    return writer


def finished_run(folder: Path, n: int) -> Path:
    create_run_folder(folder)
    with RolloutWriter(folder, chunk_rows=CHUNK) as writer:
        for step in range(n):
            writer.append(make_row(step))
    return folder


def assert_rows_match(table: pa.Table, steps: range) -> None:
    expected = [make_row(step) for step in steps]
    assert table.num_rows == len(expected)
    for key in ("time", "step", "energy", "hunger", "behaviour", "decision"):
        values = table.column(key).to_numpy()
        np.testing.assert_array_equal(values, [row[key] for row in expected])
    assert table.column("dominant").to_pylist() == [row["dominant"] for row in expected]
    for key in ("ir", "q", "lamps"):
        np.testing.assert_array_equal(column_block(table, key), [row[key] for row in expected])


def test_round_trip_keeps_values_and_dtypes(tmp_path):
    folder = finished_run(tmp_path / "run", 25)
    table = load_rollout(folder)

    assert_rows_match(table, range(25))
    schema = table.schema
    assert schema.field("time").type == pa.float64()
    assert schema.field("step").type == pa.int64()
    assert schema.field("hunger").type == pa.float32()
    assert schema.field("behaviour").type == pa.int32()
    assert schema.field("dominant").type == pa.string()
    assert schema.field("decision").type == pa.bool_()
    assert schema.field("ir_7").type == pa.float64()
    assert schema.field("q_0").type == pa.float32()
    assert schema.field("lamps_2").type == pa.bool_()
    assert table.column_names[:8] == list(make_row(0))[:7] + ["ir_0"]  # first-row order
    assert column_block(table, "ir").shape == (25, IR_SENSORS)
    assert column_block(table, "ir").dtype == np.float64


def test_unclosed_writer_leaves_complete_chunks(tmp_path):
    folder = create_run_folder(tmp_path / "run")
    write_rows(folder, 35)  # never closed: the last 5 rows were still in memory

    assert_rows_match(load_rollout(folder), range(30))
    status = read_status(folder)
    assert status["state"] == "running"
    assert status["rows"] == 30
    assert not run_is_finished(folder)


def test_killed_process_leaves_complete_chunks(tmp_path):
    folder = tmp_path / "run"
    child = textwrap.dedent(
        f"""
        import os, sys
        from pathlib import Path
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_records import make_row
        from emorl.experiments.records import RolloutWriter, create_run_folder

        folder = create_run_folder(Path(sys.argv[1]))
        writer = RolloutWriter(folder, chunk_rows={CHUNK})
        for step in range(35):
            writer.append(make_row(step))
        os._exit(1)
        """
    )
    repo_root = Path(emorl.__file__).resolve().parents[1]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(repo_root), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-c", child, str(folder)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 1, done.stderr

    assert_rows_match(load_rollout(folder), range(30))
    assert read_status(folder)["state"] == "running"
    assert not run_is_finished(folder)
    assert not any(name.endswith(".tmp") for name in os.listdir(folder / PARTS_DIR))


def test_exception_in_context_marks_failed_and_keeps_rows(tmp_path):
    folder = create_run_folder(tmp_path / "run")
    with pytest.raises(RuntimeError, match="physics blew up"), RolloutWriter(folder, CHUNK) as w:
        for step in range(15):
            w.append(make_row(step))
        raise RuntimeError("physics blew up")

    status = read_status(folder)
    assert status["state"] == "failed"
    assert status["error"] == "RuntimeError: physics blew up"
    assert status["rows"] == 15
    assert not (folder / ROLLOUT_FILE).exists()
    assert_rows_match(load_rollout(folder), range(15))
    assert not run_is_finished(folder)


def test_finished_run_has_one_merged_rollout(tmp_path):
    folder = finished_run(tmp_path / "run", 35)

    assert (folder / ROLLOUT_FILE).is_file()
    assert not (folder / PARTS_DIR).exists()
    assert read_status(folder) == {"state": "finished", "error": None, "rows": 35}
    assert run_is_finished(folder)
    assert_rows_match(load_rollout(folder), range(35))


def test_same_rows_give_byte_identical_rollouts(tmp_path):
    first = finished_run(tmp_path / "a", 35)
    second = finished_run(tmp_path / "b", 35)

    assert (first / ROLLOUT_FILE).read_bytes() == (second / ROLLOUT_FILE).read_bytes()


def test_merge_writes_fixed_size_row_groups(tmp_path, monkeypatch):
    monkeypatch.setattr(records, "MERGED_ROW_GROUP_ROWS", 16)
    folder = finished_run(tmp_path / "run", 35)

    metadata = pq.ParquetFile(folder / ROLLOUT_FILE).metadata
    sizes = [metadata.row_group(i).num_rows for i in range(metadata.num_row_groups)]
    assert sizes == [16, 16, 3]
    assert_rows_match(load_rollout(folder), range(35))


def test_create_run_folder_refuses_existing_folder(tmp_path):
    folder = finished_run(tmp_path / "run", 12)
    before = {path: path.read_bytes() for path in folder.rglob("*") if path.is_file()}

    with pytest.raises(RunFolderError, match="already exists; pass --overwrite") as error:
        create_run_folder(folder)

    assert str(folder) in str(error.value)
    assert {path: path.read_bytes() for path in folder.rglob("*") if path.is_file()} == before


def test_create_run_folder_overwrites_a_run_folder(tmp_path):
    folder = finished_run(tmp_path / "run", 12)
    write_json(folder / "summary.json", {"food_eaten": 3})

    create_run_folder(folder, overwrite=True)

    assert sorted(os.listdir(folder)) == [STATUS_FILE]
    assert read_status(folder) == {"state": "running", "error": None, "rows": 0}


def test_create_run_folder_will_not_overwrite_other_folders(tmp_path):
    folder = tmp_path / "thesis"
    folder.mkdir()
    (folder / "chapter1.tex").write_text("precious")

    with pytest.raises(RunFolderError, match="not an emorl run folder") as error:
        create_run_folder(folder, overwrite=True)

    assert str(folder) in str(error.value)
    assert (folder / "chapter1.tex").read_text() == "precious"


def test_create_run_folder_accepts_a_new_or_empty_folder(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    for folder in (tmp_path / "deep" / "new", empty):
        assert create_run_folder(folder) == folder
        assert read_status(folder)["state"] == "running"


def test_schema_change_raises_and_loses_nothing(tmp_path):
    folder = create_run_folder(tmp_path / "run")
    writer = write_rows(folder, 15)
    bad_rows = {
        "lacks keys ['energy']": {k: v for k, v in make_row(15).items() if k != "energy"},
        "has new keys ['extra']": {**make_row(15), "extra": 1.0},
        "has 'ir' = a float64 array of shape (7,)": {**make_row(15), "ir": np.zeros(7)},
        "has 'ir' = a float32 array": {**make_row(15), "ir": np.zeros(8, np.float32)},
        "has 'step' = 2.5": {**make_row(15), "step": 2.5},
        "has 'energy' = 'hungry'": {**make_row(15), "energy": "hungry"},
        "has 'dominant' = 3": {**make_row(15), "dominant": 3},
    }
    for problem, row in bad_rows.items():
        with pytest.raises(RolloutSchemaError, match="rollout row 15") as error:
            writer.append(row)
        assert problem in str(error.value)
        assert str(folder) in str(error.value)
        assert "\n" not in str(error.value)

    writer.append(make_row(15))  # the writer is still usable
    writer.close()
    assert_rows_match(load_rollout(folder), range(16))


def test_failed_flush_is_retried_without_losing_rows(tmp_path, monkeypatch):
    folder = create_run_folder(tmp_path / "run")
    writer = write_rows(folder, 9)
    write_part = records._write_part

    def disk_full(path, table):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(records, "_write_part", disk_full)
    with pytest.raises(OSError, match="No space left"):
        writer.append(make_row(9))  # the 10th row fills the chunk; writing it fails
    monkeypatch.setattr(records, "_write_part", write_part)
    for step in range(10, 12):
        writer.append(make_row(step))
    writer.close()

    assert_rows_match(load_rollout(folder), range(12))


def test_first_row_with_unstorable_values_is_refused(tmp_path):
    for i, (row, problem) in enumerate(
        [
            ({"pose": [0.0, 1.0]}, "convert lists with np.asarray"),
            ({"image": np.zeros((2, 2))}, "only non-empty 1-D arrays"),
            ({"ir": np.zeros(2), "ir_0": 1.0}, "clash"),
            ({}, "empty"),
        ]
    ):
        writer = RolloutWriter(create_run_folder(tmp_path / f"run{i}"))
        with pytest.raises(RolloutSchemaError, match=problem):
            writer.append(row)


def test_writer_refuses_a_folder_with_a_rollout(tmp_path):
    folder = finished_run(tmp_path / "run", 5)
    with pytest.raises(RunFolderError, match="marked finished"):
        RolloutWriter(folder)

    crashed = create_run_folder(tmp_path / "crashed")
    write_rows(crashed, 12)
    with pytest.raises(RunFolderError, match="already holds a rollout"):
        RolloutWriter(crashed)


def test_append_after_close_is_refused(tmp_path):
    writer = write_rows(create_run_folder(tmp_path / "run"), 3)
    writer.close()
    writer.close()  # closing twice is harmless
    with pytest.raises(RunFolderError, match="closed"):
        writer.append(make_row(3))


def test_truncated_part_is_reported(tmp_path):
    folder = create_run_folder(tmp_path / "run")
    write_rows(folder, 35)
    part = folder / PARTS_DIR / "part-00002.parquet"
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])

    with pytest.raises(RunFolderError, match="truncated or corrupt") as error:
        load_rollout(folder)
    assert str(part) in str(error.value)


def test_missing_part_is_reported(tmp_path):
    folder = create_run_folder(tmp_path / "run")
    write_rows(folder, 35)
    part = folder / PARTS_DIR / "part-00001.parquet"
    part.unlink()

    with pytest.raises(RunFolderError, match="missing") as error:
        load_rollout(folder)
    assert str(part) in str(error.value)


def test_corrupt_merged_rollout_is_reported(tmp_path):
    folder = finished_run(tmp_path / "run", 12)
    rollout = folder / ROLLOUT_FILE
    rollout.write_bytes(b"PAR1 this is not parquet PAR1")

    with pytest.raises(RunFolderError, match="truncated or corrupt") as error:
        load_rollout(folder)
    assert str(rollout) in str(error.value)
    assert "\n" not in str(error.value)


def test_loading_what_is_not_a_run_is_reported(tmp_path):
    missing = tmp_path / "nowhere"
    with pytest.raises(RunFolderError, match="does not exist") as error:
        load_rollout(missing)
    assert str(missing) in str(error.value)

    plain = tmp_path / "plain"
    plain.mkdir()
    with pytest.raises(RunFolderError, match="not an emorl run folder") as error:
        load_rollout(plain)
    assert str(plain) in str(error.value)
    assert not run_is_finished(plain)

    fresh = create_run_folder(tmp_path / "fresh")
    with pytest.raises(RunFolderError, match="no rollout yet"):
        load_rollout(fresh)


def test_write_json_is_stable_and_plain(tmp_path):
    config = {"seed": np.int64(3), "gains": np.array([0.5, 1.0]), "lr": np.float32(0.25)}
    write_json(tmp_path / "a.json", config)
    write_json(tmp_path / "b.json", dict(reversed(list(config.items()))))

    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert read_json(tmp_path / "a.json") == {"gains": [0.5, 1.0], "lr": 0.25, "seed": 3}
    write_json(tmp_path / "a.json", {"mean": float("nan"), "out": tmp_path})
    assert read_json(tmp_path / "a.json") == {"mean": None, "out": str(tmp_path)}
    assert sorted(os.listdir(tmp_path)) == ["a.json", "b.json"]  # no temp files left


def test_bad_json_and_status_are_reported(tmp_path):
    with pytest.raises(RunFolderError, match="a.json does not exist"):
        read_json(tmp_path / "a.json")
    with pytest.raises(RunFolderError, match="no JSON form"):
        write_json(tmp_path / "a.json", {"thing": object()})

    folder = create_run_folder(tmp_path / "run")
    (folder / STATUS_FILE).write_text("{ half written")
    with pytest.raises(RunFolderError, match="not valid JSON") as error:
        read_status(folder)
    assert str(folder / STATUS_FILE) in str(error.value)

    (folder / STATUS_FILE).write_text(json.dumps({"state": "dancing", "rows": 0}))
    with pytest.raises(RunFolderError, match="'dancing' is not one of"):
        run_is_finished(folder)
