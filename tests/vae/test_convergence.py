"""The doubling rule of PROTOCOL.md section 3: converged when 2S gains < 0.2 dB on V and < 2% validation loss."""

from __future__ import annotations

import math

import pytest

from splatfield.vae.convergence import ConvergenceError, doubling_converged, last_val_loss


def test_small_gains_on_both_counts_are_converged():
    d = doubling_converged(40.0, 40.1, 1.0, 0.99)
    assert d.converged
    assert d.score_gain_db == pytest.approx(0.1) and d.loss_drop == pytest.approx(0.01)


@pytest.mark.parametrize("score_2s, loss_2s", [
    (40.25, 0.99),   # V score still rising
    (40.1, 0.97),    # validation loss still falling by 3%
    (40.2, 0.99),    # exactly 0.2 dB is not "less than"
    (40.1, 0.98),    # exactly 2% is not "less than"
])
def test_either_gain_at_or_above_its_threshold_is_not_converged(score_2s, loss_2s):
    assert not doubling_converged(40.0, score_2s, 1.0, loss_2s).converged


def test_a_worse_2s_run_counts_as_no_improvement():
    d = doubling_converged(40.0, 39.5, 1.0, 1.1)
    assert d.converged and d.score_gain_db == pytest.approx(-0.5) and d.loss_drop == pytest.approx(-0.1)


def test_thresholds_can_be_changed():
    assert doubling_converged(40.0, 40.25, 1.0, 0.99, max_gain_db=0.3).converged
    assert not doubling_converged(40.0, 40.1, 1.0, 0.995, max_loss_drop=0.004).converged


@pytest.mark.parametrize("args, match", [
    ((math.nan, 40.0, 1.0, 1.0), "finite"),
    ((40.0, 40.0, math.inf, 1.0), "finite"),
    ((40.0, 40.0, 0.0, 1.0), "positive"),
])
def test_unusable_values_are_a_typed_error(args, match):
    with pytest.raises(ConvergenceError, match=match):
        doubling_converged(*args)


def test_last_val_loss_reads_the_last_row(tmp_path):
    (tmp_path / "val.csv").write_text("step,loss,w2\n400,0.50,0.1\n800,0.25,0.05\n")
    assert last_val_loss(tmp_path) == 0.25
    with pytest.raises(ConvergenceError, match="not found"):
        last_val_loss(tmp_path / "missing")
    (tmp_path / "val.csv").write_text("step,loss\n")
    with pytest.raises(ConvergenceError, match="no rows"):
        last_val_loss(tmp_path)
