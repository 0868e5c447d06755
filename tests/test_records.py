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
from emorl.experiments.folders import PARTS_DIR, ROLLOUT_FILE, STATUS_FILE
from emorl.experiments.records import (
    Column,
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

MOODS = ("happiness", "sadness", "fear", "anger")
IR_SENSORS = 8
CHUNK = 10
RUNS = 2
"""Runs per writer: every test writes a batch, each run into its own folder."""
SCHEMA = [
    Column("step", "int64"),
    Column("time", "float64"),
    Column("energy", "float64"),
    Column("decision", "bool"),
    Column("dominant", "string", categories=MOODS),
    Column("ir", "float64", tuple(str(i) for i in range(IR_SENSORS))),
    Column("lamps", "bool", ("0", "1", "2")),
]


def make_values(step: int) -> dict:
    """One control step of every run: each kind of value the simulator records."""
    rng = np.random.default_rng(step)
    return {
        "step": step,
        "time": step * 0.02,
        "energy": rng.uniform(size=RUNS),
        "decision": np.array([step % 5 == 0, step % 3 == 0]),
        "dominant": np.array([step % len(MOODS), (step + 1) % len(MOODS)]),
        "ir": rng.uniform(size=(RUNS, IR_SENSORS)),
        "lamps": np.array([[step % 2 == 0, True, False], [False, step % 2 == 1, True]]),
    }


def folders(tmp_path: Path, name: str = "run") -> list[Path]:
    return [create_run_folder(tmp_path / f"{name}{i}") for i in range(RUNS)]


def write_rows(paths: list[Path], n: int, chunk_rows: int = CHUNK) -> RolloutWriter:
    """Append n rows and leave the writer open, as a crashed run would."""
    writer = RolloutWriter(paths, [SCHEMA] * len(paths), chunk_rows)
    for step in range(n):
        writer.append(make_values(step))
    return writer


def finished_runs(tmp_path: Path, n: int, name: str = "run") -> list[Path]:
    paths = folders(tmp_path, name)
    write_rows(paths, n).close_all()
    return paths


def assert_rows_match(table: pa.Table, run: int, steps: range) -> None:
    expected = [make_values(step) for step in steps]
    assert table.num_rows == len(expected)
    np.testing.assert_array_equal(table.column("step").to_numpy(), list(steps))
    np.testing.assert_array_equal(table.column("time").to_numpy(), [v["time"] for v in expected])
    for key in ("energy", "decision"):
        np.testing.assert_array_equal(table.column(key).to_numpy(), [v[key][run] for v in expected])
    moods = [MOODS[v["dominant"][run]] for v in expected]
    assert table.column("dominant").to_pylist() == moods
    for key in ("ir", "lamps"):
        np.testing.assert_array_equal(column_block(table, key), [v[key][run] for v in expected])


def progress(status: dict) -> dict:
    """How far a run got, without which process wrote it (pid, host, start)."""
    return {key: status[key] for key in ("state", "error", "rows")}


def test_round_trip_keeps_values_and_dtypes(tmp_path):
    paths = finished_runs(tmp_path, 25)
    for run, folder in enumerate(paths):
        table = load_rollout(folder)
        assert_rows_match(table, run, range(25))
        assert table.schema == records.arrow_schema(SCHEMA)
        assert records.schema_problem(table.schema, SCHEMA) is None
    schema = load_rollout(paths[0]).schema
    assert schema.field("step").type == pa.int64()
    assert schema.field("dominant").type == pa.string()
    assert schema.field("decision").type == pa.bool_()
    assert schema.field("ir_7").type == pa.float64()
    assert schema.field("lamps_2").type == pa.bool_()
    assert column_block(load_rollout(paths[1]), "ir").shape == (25, IR_SENSORS)


def test_a_rollout_unlike_the_declared_schema_is_named():
    table = pa.table({"step": pa.array([1.5]), "time": pa.array([0.0])})
    assert records.schema_problem(table.schema, SCHEMA[:2]) == (
        "has column 'step' of type double, expected int64"
    )
    assert "lacks columns ['energy'" in records.schema_problem(table.schema, SCHEMA)


def test_unclosed_writer_leaves_complete_chunks(tmp_path):
    paths = folders(tmp_path)
    write_rows(paths, 35)  # never closed: the last 5 rows were still in memory

    for run, folder in enumerate(paths):
        assert_rows_match(load_rollout(folder), run, range(30))
        status = read_status(folder)
        assert status["state"] == "running"
        assert status["rows"] == 30
        assert not run_is_finished(folder)


def test_killed_process_leaves_complete_chunks(tmp_path):
    child = textwrap.dedent(
        f"""
        import os, sys
        from pathlib import Path
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_records import folders, write_rows

        write_rows(folders(Path(sys.argv[1])), 35)
        os._exit(1)
        """
    )
    repo_root = Path(emorl.__file__).resolve().parents[1]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(repo_root), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-c", child, str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 1, done.stderr

    for run in range(RUNS):
        folder = tmp_path / f"run{run}"
        assert_rows_match(load_rollout(folder), run, range(30))
        assert read_status(folder)["state"] == "running"
        assert not run_is_finished(folder)
        assert not any(name.endswith(".tmp") for name in os.listdir(folder / PARTS_DIR))


def test_a_failed_run_keeps_its_rows_and_its_companion_goes_on(tmp_path):
    paths = folders(tmp_path)
    writer = write_rows(paths, 15)
    writer.close(0, finished=False, error="physics blew up")
    for step in range(15, 22):
        writer.append(make_values(step))
    writer.close_all()

    status = read_status(paths[0])
    assert progress(status) == {"state": "failed", "error": "physics blew up", "rows": 15}
    assert not (paths[0] / ROLLOUT_FILE).exists()
    assert_rows_match(load_rollout(paths[0]), 0, range(15))
    assert not run_is_finished(paths[0])
    assert progress(read_status(paths[1])) == {"state": "finished", "error": None, "rows": 22}
    assert_rows_match(load_rollout(paths[1]), 1, range(22))


def test_failing_every_run_marks_them_failed_and_keeps_rows(tmp_path):
    paths = folders(tmp_path)
    write_rows(paths, 15).close_all(finished=False, error="RuntimeError: stop")
    for run, folder in enumerate(paths):
        assert progress(read_status(folder)) == {
            "state": "failed",
            "error": "RuntimeError: stop",
            "rows": 15,
        }
        assert_rows_match(load_rollout(folder), run, range(15))


def test_finished_run_has_one_merged_rollout(tmp_path):
    for run, folder in enumerate(finished_runs(tmp_path, 35)):
        assert (folder / ROLLOUT_FILE).is_file()
        assert not (folder / PARTS_DIR).exists()
        assert progress(read_status(folder)) == {"state": "finished", "error": None, "rows": 35}
        assert run_is_finished(folder)
        assert_rows_match(load_rollout(folder), run, range(35))


def test_same_rows_give_byte_identical_rollouts(tmp_path):
    first, second = finished_runs(tmp_path, 35, "a"), finished_runs(tmp_path, 35, "b")
    for a, b in zip(first, second, strict=True):
        assert (a / ROLLOUT_FILE).read_bytes() == (b / ROLLOUT_FILE).read_bytes()


def test_merge_writes_fixed_size_row_groups(tmp_path, monkeypatch):
    monkeypatch.setattr(records, "MERGED_ROW_GROUP_ROWS", 16)
    folder = finished_runs(tmp_path, 35)[0]

    metadata = pq.ParquetFile(folder / ROLLOUT_FILE).metadata
    sizes = [metadata.row_group(i).num_rows for i in range(metadata.num_row_groups)]
    assert sizes == [16, 16, 3]
    assert_rows_match(load_rollout(folder), 0, range(35))


def test_failed_flush_is_retried_without_losing_or_doubling_rows(tmp_path, monkeypatch):
    paths = folders(tmp_path)
    writer = write_rows(paths, 9)
    write_part = records._write_part

    def disk_full_for_the_second(path, table):
        if path.parts[-3] == paths[1].name:
            raise OSError(28, "No space left on device")
        write_part(path, table)

    monkeypatch.setattr(records, "_write_part", disk_full_for_the_second)
    with pytest.raises(OSError, match="No space left"):
        writer.append(make_values(9))  # the 10th row fills the chunk; the second run's fails
    monkeypatch.setattr(records, "_write_part", write_part)
    for step in range(10, 12):
        writer.append(make_values(step))
    writer.close_all()

    for run, folder in enumerate(paths):
        assert_rows_match(load_rollout(folder), run, range(12))


def test_a_row_without_the_schema_columns_is_refused(tmp_path):
    writer = RolloutWriter(folders(tmp_path), [SCHEMA] * RUNS, CHUNK)
    values = make_values(0)
    del values["energy"]
    with pytest.raises(ValueError, match=r"lacks \['energy'\]"):
        writer.append({**values, "extra": 1.0})


def test_create_run_folder_refuses_existing_folder(tmp_path):
    folder = finished_runs(tmp_path, 12)[0]
    before = {path: path.read_bytes() for path in folder.rglob("*") if path.is_file()}

    with pytest.raises(RunFolderError, match="already exists; pass --overwrite") as error:
        create_run_folder(folder)

    assert str(folder) in str(error.value)
    assert {path: path.read_bytes() for path in folder.rglob("*") if path.is_file()} == before


def test_create_run_folder_overwrites_a_run_folder(tmp_path):
    folder = finished_runs(tmp_path, 12)[0]
    write_json(folder / "summary.json", {"food_eaten": 3})

    create_run_folder(folder, overwrite=True)

    assert sorted(os.listdir(folder)) == [STATUS_FILE]
    assert progress(read_status(folder)) == {"state": "running", "error": None, "rows": 0}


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


def test_writer_refuses_a_folder_with_a_rollout(tmp_path):
    folder = finished_runs(tmp_path, 5)[0]
    with pytest.raises(RunFolderError, match="marked finished"):
        RolloutWriter([folder], [SCHEMA], CHUNK)

    crashed = folders(tmp_path, "crashed")
    write_rows(crashed, 12)
    with pytest.raises(RunFolderError, match="already holds a rollout"):
        RolloutWriter(crashed, [SCHEMA] * RUNS, CHUNK)


def test_append_after_close_is_refused(tmp_path):
    writer = write_rows(folders(tmp_path), 3)
    writer.close_all()
    writer.close_all()  # closing twice is harmless
    with pytest.raises(RunFolderError, match="closed"):
        writer.append(make_values(3))


def test_truncated_part_is_reported(tmp_path):
    paths = folders(tmp_path)
    write_rows(paths, 35)
    folder = paths[0]
    part = folder / PARTS_DIR / "part-00002.parquet"
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])

    with pytest.raises(RunFolderError, match="truncated or corrupt") as error:
        load_rollout(folder)
    assert str(part) in str(error.value)


def test_missing_part_is_reported(tmp_path):
    paths = folders(tmp_path)
    write_rows(paths, 35)
    folder = paths[0]
    part = folder / PARTS_DIR / "part-00001.parquet"
    part.unlink()

    with pytest.raises(RunFolderError, match="missing") as error:
        load_rollout(folder)
    assert str(part) in str(error.value)


def test_corrupt_merged_rollout_is_reported(tmp_path):
    folder = finished_runs(tmp_path, 12)[0]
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


def test_an_overwrite_clears_what_a_killed_overwrite_left_beside_the_run(tmp_path):
    run = records.create_run_folder(tmp_path / "seed-0")
    records.write_status(run, records.STATE_FINISHED)
    killed = records.create_run_folder(tmp_path / ".seed-0.new-4194999")
    status = json.loads((killed / "status.json").read_text())
    status["pid"] = 4194999  # beyond pid_max of most systems: no such process
    (killed / "status.json").write_text(json.dumps(status))
    alive = records.create_run_folder(tmp_path / ".seed-0.new-1")  # ours: still running
    written = records.prepare_run_folder(run, overwrite=True)
    assert written.name == f".seed-0.new-{os.getpid()}" and written.is_dir()
    assert not killed.exists() and alive.exists() and (run / "status.json").is_file()
