"""`splatfield batch`: local and Ray engines give byte-identical outputs; failures recorded; reruns resume."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

import splatfield as sf
from splatfield.batch import read_manifest
from splatfield.cli import main
from splatfield.example import random_splats


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scenes")
    for i in range(7):
        sf.save(random_splats(150 + 40 * i, 0, seed=30 + i), folder / f"scene{i}.ply")
    data = (folder / "scene0.ply").read_bytes()
    (folder / "corrupt.ply").write_bytes(data[: len(data) // 2])  # truncated
    return folder


def test_reconstruct_on_ray_and_local_is_byte_identical_and_resumes(scenes, tmp_path, capsys):
    for engine in ("local", "ray"):
        status = main(["batch", "reconstruct", str(scenes), "--out", str(tmp_path / engine), "--engine", engine,
                       "--op-args", "--model sfvae-sh0"])
        assert status == 1  # the corrupt scene failed
        records = read_manifest(tmp_path / engine)
        assert len(records) == 8
        failed = [r for r in records.values() if not r.done]
        assert [r.input for r in failed] == [str(scenes / "corrupt.ply")] and "truncated" in failed[0].error
    for i in range(7):
        local, ray = (tmp_path / e / f"scene{i}.ply" for e in ("local", "ray"))
        assert local.read_bytes() == ray.read_bytes()
        assert len(sf.load(local)) == 150 + 40 * i
    assert not (tmp_path / "local" / "corrupt.ply").exists()
    capsys.readouterr()
    assert main(["batch", "reconstruct", str(scenes), "--out", str(tmp_path / "local"),
                 "--op-args", "--model sfvae-sh0"]) == 1
    err = capsys.readouterr().err
    assert "skipping 7 scenes already done" in err and "0 done, 1 failed, 7 skipped" in err


def test_info_writes_json_and_convert_needs_an_extension(scenes, tmp_path, capsys):
    assert main(["batch", "info", str(scenes / "scene1.ply"), str(scenes / "scene2.ply"),
                 "--out", str(tmp_path / "info"), "--workers", "1"]) == 0
    summary = json.loads((tmp_path / "info" / "scene2.json").read_text())
    assert summary["count"] == 230 and summary["file"] == str(scenes / "scene2.ply")
    assert main(["batch", "convert", str(scenes / "scene1.ply"), "--out", str(tmp_path / "c")]) == 2
    assert "convert needs --ext" in capsys.readouterr().err
    assert main(["batch", "convert", str(scenes / "scene1.ply"), "--out", str(tmp_path / "c"), "--ext", "spz",
                 "--op-args", "--sh-degree 0"]) == 0
    assert len(sf.load(tmp_path / "c" / "scene1.spz")) == 190


def test_bad_op_args_fail_each_scene_with_the_commands_message(scenes, tmp_path, capsys):
    assert main(["batch", "convert", str(scenes / "scene1.ply"), "--out", str(tmp_path / "c"), "--ext", ".ply",
                 "--op-args", "--sh-degree 7"]) == 1
    (record,) = read_manifest(tmp_path / "c").values()
    assert record.status == "failed" and "--sh-degree must be 0..3" in record.error


def test_ray_engine_joins_an_existing_cluster(scenes, tmp_path, capsys):
    ray_cli = Path(sys.executable).with_name("ray")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"127.0.0.1:{port}"
    subprocess.run([str(ray_cli), "start", "--head", "--num-cpus", "2", "--port", str(port), "--node-ip-address",
                    "127.0.0.1", "--include-dashboard", "false"], check=True, capture_output=True, env=env)
    try:
        status = main(["batch", "info", str(scenes / "scene3.ply"), "--out", str(tmp_path / "out"), "--engine",
                       "ray", "--address", address])
        assert status == 0, capsys.readouterr().err
        assert json.loads((tmp_path / "out" / "scene3.json").read_text())["count"] == 270
        import ray

        assert not ray.is_initialized()  # the batch disconnected ...
        probe = subprocess.run([str(ray_cli), "status", "--address", address], capture_output=True, env=env)
        assert probe.returncode == 0  # ... and left the cluster running
    finally:
        subprocess.run([str(ray_cli), "stop", "--force"], capture_output=True, env=env)
