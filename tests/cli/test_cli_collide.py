"""`splatfield collide`: the library's answer printed, options passed through, bad input as one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import splatfield as sf
from splatfield.cli import main
from splatfield.edit import collide


def _balls(path: Path, centres, sigma: float, opacity_logit: float = 4.0) -> Path:
    """Isotropic Gaussians of std ``sigma`` at ``centres``: their k-sigma extents are balls of radius k sigma."""
    centres = np.asarray(centres, float)
    n = len(centres)
    sf.save(sf.Splats.from_numpy(means=centres, quats=np.tile([1.0, 0, 0, 0], (n, 1)),
                                 log_scales=np.full((n, 3), math.log(sigma)),
                                 opacity_logits=np.full(n, opacity_logit), sh=np.zeros((n, 1, 3))), path)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("collide")
    grid = np.stack(np.meshgrid(*[np.linspace(0, 1, 4)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return {
        "a": _balls(d / "a.ply", grid, 0.05),
        "apart": _balls(d / "apart.ply", grid + [1.5, 0, 0], 0.05),  # faces 1.5 - 1 - 2 * 0.1 = 0.3 apart
        "into": _balls(d / "into.ply", grid + [1.0, 0, 0], 0.05),  # the facing layers of balls coincide
        "faint": _balls(d / "faint.ply", grid + [1.0, 0, 0], 0.05, opacity_logit=-4.0),
    }


def _json(capsys, argv: list[str]) -> dict:
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_json_reports_a_known_gap(files, capsys):
    out = _json(capsys, ["collide", str(files["a"]), str(files["apart"]), "--json"])
    assert out["intersect"] is False and out["contacts"] == 0 and out["verdict"] == "disjoint"
    assert out["margin"] == pytest.approx(0.3, abs=1e-6)
    np.testing.assert_allclose(out["direction"], [1, 0, 0], atol=1e-4)
    assert out["a"] == str(files["a"]) and out["k"] == 2.0 and out["min_opacity"] == 0.1


def test_json_matches_the_library_and_passes_options(files, capsys):
    out = _json(capsys, ["collide", str(files["a"]), str(files["into"]), "--json", "--k", "3"])
    lib = collide(sf.load(files["a"]), sf.load(files["into"]), k=3)
    assert out["intersect"] is True and out["contacts"] == lib.contacts == 16  # the 16 facing pairs
    assert out["margin"] == pytest.approx(lib.margin) and out["margin"] == pytest.approx(-0.3, abs=1e-6)
    assert out["contacts_a"] == out["contacts_b"] == 16 and out["k"] == 3.0


def test_table_output(files, capsys):
    assert main(["collide", str(files["a"]), str(files["into"])]) == 0
    text = capsys.readouterr().out
    assert "overlapping" in text and "penetration depth" in text and "16 pairs" in text


def test_faint_side_is_a_one_line_usage_error(files, capsys):
    assert main(["collide", str(files["a"]), str(files["faint"])]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("usage error:") and "no splat with opacity above" in err and "\n" not in err
    # counted once the threshold is lowered below their opacity (0.018)
    assert _json(capsys, ["collide", str(files["a"]), str(files["faint"]), "--json",
                          "--min-opacity", "0.01"])["contacts"] == 16


@pytest.mark.parametrize("args", [["--k", "0"], ["--k", "nan"], ["--min-opacity", "1.5"], ["--tolerance", "-1"]])
def test_bad_options_are_usage_errors(files, capsys, args):
    assert main(["collide", str(files["a"]), str(files["apart"]), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("usage error:") and "\n" not in err


def test_missing_file_is_an_error(files, tmp_path, capsys):
    assert main(["collide", str(files["a"]), str(tmp_path / "none.ply")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "none.ply" in err and "\n" not in err
