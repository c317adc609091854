"""The manifest: appended per task, latest record wins, torn lines ignored; reruns skip finished tasks."""

from __future__ import annotations

from splatfield.batch import MANIFEST_NAME, Record, Task, pending_tasks, read_manifest
from splatfield.batch.manifest import ManifestWriter


def _record(name, status="done"):
    return Record(f"in/{name}", f"out/{name}", status, None if status == "done" else "bad", 0.5, 10)


def test_latest_record_wins_and_a_torn_line_is_ignored(tmp_path):
    with ManifestWriter(tmp_path) as m:
        m.append(_record("a", "failed"))
        m.append(_record("b"))
        m.append(_record("a"))
    with open(tmp_path / MANIFEST_NAME, "a") as f:
        f.write('{"input": "in/c", "outp')  # a crash mid-line
    records = read_manifest(tmp_path)
    assert set(records) == {"in/a", "in/b"} and records["in/a"].done
    with ManifestWriter(tmp_path) as m:  # appending after the torn line starts a fresh line
        m.append(_record("c"))
    assert set(read_manifest(tmp_path)) == {"in/a", "in/b", "in/c"}


def test_pending_tasks_skip_done_tasks_whose_output_exists(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.json").write_text("{}")
    tasks = [Task(f"in/{n}", str(out / f"{n}.json")) for n in ("a", "b", "c")]
    with ManifestWriter(out) as m:
        m.append(Record("in/a", str(out / "a.json"), "done", None, 1.0, 2))
        m.append(Record("in/b", str(out / "b.json"), "done", None, 1.0, 2))  # but its output was deleted
        m.append(Record("in/c", str(out / "c.json"), "failed", "boom", 1.0, 0))
    run, skip = pending_tasks(tasks, out)
    assert [t.input for t in skip] == ["in/a"] and [t.input for t in run] == ["in/b", "in/c"]
