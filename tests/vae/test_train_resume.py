"""A training run killed at any moment and resumed ends with the weights and logs of an uninterrupted run.

A real `vae train` process is killed with SIGKILL inside a checkpoint write, resumed and killed again
while training, then resumed to the end; Ctrl-C arrives in the middle of a step. Each resumed run is
compared bit for bit with an uninterrupted one of the same config. Processes run single-threaded
(OMP_NUM_THREADS=1) so their float sums are reproducible; in-process runs are compared with each other.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from splatfield.vae.data import SplatStream
from splatfield.vae.train import TrainConfig, train

# ~600 parameters, 32 steps of 32 Gaussians (~25 ms each): half a second of training after step 12,
# so a kill sent when that checkpoint appears lands mid-run.
CONFIG = dict(latent_dim=4, n_points=96, encoder_widths=[8, 8], decoder_width=8, batch_size=32, val_size=4,
              val_every=16, ckpt_every=4, keep_checkpoints=2, log_every=1, warmup_steps=2, steps=32,
              loss="chamfer")
# In-process runs need no kill margin: fewer, smaller steps.
SHORT = {**CONFIG, "batch_size": 8, "steps": 8}
STEPS = CONFIG["steps"]


def _env() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1"}


def _train_cmd(config: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "splatfield", "vae", "train", "--config", str(config), "--out", str(out)]


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _committed_step(out: Path) -> int:
    return json.loads((out / "latest.json").read_text())["step"]


def assert_same_run(out: Path, reference: Path) -> None:
    """Final weights bit-identical, the same log and validation rows (wall-clock times aside)."""
    got, want = load_file(out / "model.safetensors"), load_file(reference / "model.safetensors")
    assert got.keys() == want.keys()
    assert [k for k in want if not torch.equal(got[k], want[k])] == []
    log, want_log = _rows(out / "log.csv"), _rows(reference / "log.csv")
    assert [int(r["step"]) for r in log] == list(range(1, len(want_log) + 1))  # no row lost or repeated
    assert [{k: v for k, v in r.items() if k != "elapsed_s"} for r in log] == \
           [{k: v for k, v in r.items() if k != "elapsed_s"} for r in want_log]
    # the clock goes on across the resumption instead of restarting
    elapsed = [float(r["elapsed_s"]) for r in log]
    assert elapsed == sorted(elapsed)
    assert _rows(out / "val.csv") == _rows(reference / "val.csv")
    # only the newest checkpoints remain, and nothing of an interrupted write
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [f"step-{s:07d}" for s in (STEPS - 4, STEPS)]


@pytest.fixture(scope="module")
def config_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("config") / "tiny.json"
    path.write_text(json.dumps(CONFIG))
    return path


@pytest.fixture(scope="module")
def reference(config_file, tmp_path_factory) -> Path:
    """The uninterrupted run."""
    out = tmp_path_factory.mktemp("reference") / "run"
    subprocess.run(_train_cmd(config_file, out), env=_env(), check=True, capture_output=True)
    return out


# Runs `python -m splatfield.vae.train` in a process that SIGKILLs itself half way through writing the
# training state of the step-12 checkpoint, leaving the partial files a kill inside a write leaves.
KILLED_IN_CHECKPOINT = """
import contextlib, os, signal, sys
from pathlib import Path
import splatfield.vae.train as T

real_atomic_write = T.atomic_write

class HalfThenKilled:
    def __init__(self, f):
        self.f = f
    def write(self, data):
        self.f.write(data[: len(data) // 2])
        self.f.flush()
        os.kill(os.getpid(), signal.SIGKILL)

@contextlib.contextmanager
def atomic_write(path, *args, **kwargs):
    path = Path(path)
    with real_atomic_write(path, *args, **kwargs) as f:
        killed = path.name == T.STATE_FILE and path.parent.name == ".step-0000012.partial"
        yield HalfThenKilled(f) if killed else f

T.atomic_write = atomic_write
T.main(sys.argv[1:])
"""


def test_sigkill_in_a_checkpoint_write_then_in_training_then_resume_is_bit_identical(config_file, reference,
                                                                                     tmp_path):
    out = tmp_path / "run"
    ckpts = out / "checkpoints"
    # 1. killed inside the step-12 checkpoint: step 8 stays committed, beside the partial checkpoint
    cmd = [sys.executable, "-c", KILLED_IN_CHECKPOINT, str(config_file), str(out), "--no-progress"]
    proc = subprocess.run(cmd, env=_env(), capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    assert _committed_step(out) == 8
    assert sorted(p.name for p in ckpts.iterdir()) == [".step-0000012.partial", "step-0000004", "step-0000008"]
    partial = ckpts / ".step-0000012.partial"
    [cut] = partial.glob(".train_state.safetensors.*.tmp")
    assert cut.stat().st_size > 0 and not (partial / "train_state.safetensors").exists()
    assert (partial / "model.safetensors").exists()
    assert [int(r["step"]) for r in _rows(out / "log.csv")] == list(range(1, 13))
    # What other kills leave behind: the first bytes of a log row (a kill mid-append; "1" of "13,..." reads
    # as a second step 1), and a complete checkpoint folder that latest.json never named (a kill between
    # its rename and the commit; here holding step-4 weights, which a resume must not pick up).
    with (out / "log.csv").open("a") as f:
        f.write("1")
    (ckpts / "step-0000004").rename(ckpts / "step-0000016")

    # 2. resumed, and SIGKILLed from outside once it has committed a checkpoint of its own, as it trains on
    proc = subprocess.Popen(_train_cmd(config_file, out), env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while _committed_step(out) == 8 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, err.decode()
    assert 12 <= _committed_step(out) < STEPS and not (out / "model.safetensors").exists()  # killed mid-run

    # 3. resumed to the end
    subprocess.run(_train_cmd(config_file, out), env=_env(), check=True, capture_output=True)
    assert_same_run(out, reference)


@pytest.fixture(scope="module")
def in_process_reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("in-process") / "run"
    train(TrainConfig(**SHORT), out, progress=False)
    return out


@pytest.mark.parametrize(("presses", "committed"), [(1, 6), (2, 4)], ids=["once", "twice"])
def test_ctrl_c_mid_step_then_resume_is_bit_identical(in_process_reference, tmp_path, monkeypatch, presses,
                                                      committed):
    """Ctrl-C right after step 6 drew its batch: once, the step finishes and is checkpointed (step 6); twice,
    training stops at once and the last periodic checkpoint (step 4) stays in charge. Either way the data
    stream has moved past step 6's batch, and the resumed run must not see that."""
    config = TrainConfig(**SHORT)
    draws = []
    real_next = SplatStream.__next__

    def next_then_ctrl_c(stream: SplatStream):
        draws.append(1)
        if len(draws) == 6 and presses == 2:
            os.kill(os.getpid(), signal.SIGINT)
        batch = real_next(stream)  # runs Python code, so the first press is handled before the second
        if len(draws) == 6:
            os.kill(os.getpid(), signal.SIGINT)
        return batch

    handler = signal.getsignal(signal.SIGINT)
    monkeypatch.setattr(SplatStream, "__next__", next_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path, progress=False)
    assert len(draws) == 6 and _committed_step(tmp_path) == committed
    assert signal.getsignal(signal.SIGINT) is handler  # put back
    monkeypatch.undo()

    train(config, tmp_path, progress=False)
    got, want = load_file(tmp_path / "model.safetensors"), load_file(in_process_reference / "model.safetensors")
    assert [k for k in want if not torch.equal(got[k], want[k])] == []
    losses = [r["loss"] for r in _rows(tmp_path / "log.csv")]
    assert losses == [r["loss"] for r in _rows(in_process_reference / "log.csv")] and len(losses) == SHORT["steps"]
    assert _rows(tmp_path / "val.csv") == _rows(in_process_reference / "val.csv")
