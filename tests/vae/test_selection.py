"""The selection rule of PROTOCOL.md section 5, on sweeps whose shipped run is known by construction."""

from __future__ import annotations

import math

import pytest

from splatfield.vae.selection import RunScore, SelectionError, meets_bars, select_shipped

# A beta sweep as it tends to look: fidelity falls and robustness rises with beta.
SWEEP = [
    RunScore("b3e-5", 48.0, 3.0, 14.0),   # best fidelity, fails both bars
    RunScore("b1e-4", 46.0, 1.2, 6.5),    # passes 0.1, fails 0.3
    RunScore("b3e-4", 44.0, 1.0, 5.9),    # the first to pass both: shipped
    RunScore("b1e-3", 41.0, 0.4, 2.0),
    RunScore("b3e-3", 38.0, 0.1, 0.5),
]


def test_highest_fidelity_under_both_bars_is_shipped():
    sel = select_shipped(SWEEP)
    assert sel.run.name == "b3e-4" and sel.qualified
    assert sel.qualifying == ("b3e-4", "b1e-3", "b3e-3")
    assert "highest V fidelity" in sel.note


def test_the_answer_does_not_depend_on_the_order_of_the_runs():
    assert select_shipped(list(reversed(SWEEP))).run.name == "b3e-4"


def test_bars_are_strict():
    # exactly at a threshold is not "less than" it
    assert not meets_bars(RunScore("a", 40.0, 1.5, 1.0))
    assert not meets_bars(RunScore("b", 40.0, 1.0, 6.0))
    assert meets_bars(RunScore("c", 40.0, 1.4999, 5.9999))
    sel = select_shipped([RunScore("at-bar", 45.0, 1.5, 5.0), RunScore("under", 40.0, 1.0, 5.0)])
    assert sel.run.name == "under"


def test_no_run_qualifies_ships_the_most_robust_and_flags_it():
    runs = [RunScore("a", 48.0, 3.0, 14.0), RunScore("b", 46.0, 2.0, 9.0), RunScore("c", 44.0, 1.9, 9.0)]
    sel = select_shipped(runs)
    # b and c tie at sigma 0.3; c loses less at 0.1
    assert sel.run.name == "c" and not sel.qualified and sel.qualifying == ()
    assert "NO run met" in sel.note


def test_most_robust_tie_on_both_losses_goes_to_higher_fidelity():
    sel = select_shipped([RunScore("low", 40.0, 2.0, 9.0), RunScore("high", 42.0, 2.0, 9.0)])
    assert sel.run.name == "high"


def test_thresholds_can_be_changed():
    sel = select_shipped(SWEEP, max_loss_01=1.3, max_loss_03=7.0)
    assert sel.run.name == "b1e-4"


def test_non_finite_runs_never_qualify():
    runs = [RunScore("failed", math.nan, 0.0, 0.0), RunScore("ok", 30.0, 0.5, 1.0)]
    assert select_shipped(runs).run.name == "ok"
    with pytest.raises(SelectionError, match="no run has finite scores"):
        select_shipped([RunScore("failed", math.nan, 0.0, 0.0)])


@pytest.mark.parametrize("runs, kwargs, match", [
    ([], {}, "at least one run"),
    ([RunScore("a", 1, 0, 0), RunScore("a", 2, 0, 0)], {}, "unique"),
    ([RunScore("a", 1, 0, 0)], {"max_loss_03": math.inf}, "finite"),
])
def test_bad_input_is_a_typed_error(runs, kwargs, match):
    with pytest.raises(SelectionError, match=match):
        select_shipped(runs, **kwargs)
