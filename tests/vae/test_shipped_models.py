"""The shipped models, end to end: each one reconstructs two small fixed scenes to the PSNR recorded here.

A regression guard for what ships: an accidental change to a file in ``splatfield/vae/pretrained/`` or to
the codec (sampling, network, inversion, SH handling) moves these numbers, and the test fails. The
recorded PSNRs are outputs of this code, measured on purpose (see ``RECORDED``); they are not references
of quality (``benchmarks/bench_zeroshot.py`` holds the quality bars on the full scenes).

Re-record after an intended change with ``python tests/vae/test_shipped_models.py`` (prints the table).
"""

from __future__ import annotations

import functools

import numba
import pytest
import torch

import splatfield as sf
from splatfield import vae
from splatfield.compare import compare_scenes
from splatfield.example import example_scene

TOLERANCE_DB = 0.5
VIEWS, WIDTH, HEIGHT = 4, 128, 96
SUBSET_SIZES = {"example": 1060, "fruit_drops": 945}

# Mean PSNR (dB, over the VIEWS orbit views of compare_scenes) of the reconstruction against the scene
# it came from, measured by this file's `measure` (run as a script) on the development machine: x86-64
# Xeon (it has bfloat16 units, so "auto" would have picked bfloat16: the test forces float32), torch
# 2.13.0, numba 0.68.1, numpy 2.4.6; identical to the printed 3 decimals with 1 and 2 threads. For scale:
# bfloat16 moves these by at most 0.11 dB, multiplying every weight by 1 + 0.01 N(0, 1) by 0.7-2.4 dB.
# MEASURED_WITH: the weight digests in the model ids (first 12 hex digits of each file's sha256), only
# used to tell, on a failure, a changed file from a changed codec.
RECORDED = {
    ("param-sh0", "example"): 53.151,
    ("param-sh0", "fruit_drops"): 38.086,
    ("param-sh3", "example"): 31.013,
    ("param-sh3", "fruit_drops"): 33.331,
    ("sfvae-sh0", "example"): 48.507,
    ("sfvae-sh0", "fruit_drops"): 32.068,
    ("sfvae-sh3", "example"): 30.618,
    ("sfvae-sh3", "fruit_drops"): 35.016,
}
MEASURED_WITH = {
    "param-sh0": "40ba2c8fc4a5",
    "param-sh3": "b8241385459a",
    "sfvae-sh0": "e4c201d33b79",
    "sfvae-sh3": "1463cdf5a8b5",
}


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch and one numba thread: these small scenes gain little from two, and on a shared 2-core
    machine two threads per kernel made this file 8x slower (65 s against 8.5 s, measured under load)."""
    before = numba.get_num_threads(), torch.get_num_threads()
    numba.set_num_threads(1)  # numba first: starting its pool resets the OpenMP count torch uses
    torch.set_num_threads(1)
    yield
    numba.set_num_threads(before[0])
    torch.set_num_threads(before[1])


@functools.cache
def example_subset() -> sf.Splats:
    """Every 40th splat of the procedural demo scene (1,060 splats, SH degree 3): needs no shared data."""
    return example_scene(sh_degree=3, seed=0)[::40]


@functools.cache
def fruit_drops_subset(path) -> sf.Splats:
    """Every 5th splat, in file order, of the shared fruit_drops_sh3.ply (945 splats, real SH bands 1-3)."""
    return sf.load(path)[::5]


def measure(name: str, scene: sf.Splats) -> tuple[float, str, sf.Splats, sf.Splats]:
    """(mean PSNR, model id, scene as the model sees it, reconstruction) for shipped model ``name``.

    An SH-0 model is given the scene truncated to degree 0 (what its encoder keeps of any scene), and that
    truncated scene is the one rendered as the original, so the PSNR measures the codec's error only.
    """
    codec = vae.load(name, precision="float32")
    scene = scene.with_sh_degree(codec.sh_degree)
    recon = codec.decode(codec.encode(scene))
    cameras = sf.orbit_cameras(scene, VIEWS, WIDTH, HEIGHT)
    return compare_scenes(scene, recon, cameras).psnr, codec.model_id, scene, recon


@pytest.fixture
def scene(request, shared_scene):
    """The scene named by the test's ``scene_name``; the shared one skips the test where it is absent."""
    if request.getfixturevalue("scene_name") == "example":
        return example_subset()
    return fruit_drops_subset(shared_scene("fruit_drops_sh3.ply"))


def test_every_shipped_model_is_recorded():
    assert vae.available_models() == list(vae.SHIPPED_NAMES)
    assert {name for name, _ in RECORDED} == set(vae.SHIPPED_NAMES) == set(MEASURED_WITH)


@pytest.mark.parametrize(("name", "scene_name"), sorted(RECORDED))
def test_shipped_model_reconstructs_to_recorded_psnr(name, scene_name, scene):
    assert len(scene) == SUBSET_SIZES[scene_name]  # the fixed input itself is unchanged
    psnr, model_id, seen, recon = measure(name, scene)
    assert len(recon) == len(seen) and recon.sh_degree == seen.sh_degree == vae.load(name).sh_degree
    fields = ("means", "quats", "log_scales", "opacity_logits", "sh")
    assert all(torch.isfinite(getattr(recon, f)).all() for f in fields)
    digest = model_id.rpartition("@")[2]
    cause = ("the shipped file is the one measured, so the codec changed" if digest == MEASURED_WITH[name]
             else f"the shipped file changed (weights {digest}, measured with {MEASURED_WITH[name]})")
    assert psnr == pytest.approx(RECORDED[name, scene_name], abs=TOLERANCE_DB), (
        f"{name} on {scene_name}: {psnr:.3f} dB, recorded {RECORDED[name, scene_name]:.3f} dB; {cause}")


if __name__ == "__main__":
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from conftest import data_dir

    subsets = {"example": example_subset(),
               "fruit_drops": fruit_drops_subset(data_dir() / "scenes" / "fruit_drops_sh3.ply")}
    digests = {}
    for name, scene_name in sorted(RECORDED):
        psnr, model_id, _, _ = measure(name, subsets[scene_name])
        digests[name] = model_id.rpartition("@")[2]
        print(f'    ("{name}", "{scene_name}"): {psnr:.3f},')
    for name, digest in digests.items():
        print(f'    "{name}": "{digest}",')
