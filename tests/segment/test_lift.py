"""segment.lift / assign_labels / refine_boundaries: labels from 2D masks, with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _segment_scenes import blobs, cameras, front_camera, one_gaussian

import splatfield as sf
from splatfield.edit import apply_actions
from splatfield.segment import (
    LabelContributions,
    assign_labels,
    boundary_splats,
    contributions,
    lift,
    refine_boundaries,
    render_labels,
)


def _votes(weights, labels=(0, 1, 2), views=None, seen=None) -> LabelContributions:
    w = torch.tensor(weights, dtype=torch.float64)
    views = torch.zeros(w.shape, dtype=torch.int32) if views is None else torch.tensor(views, dtype=torch.int32)
    seen = torch.zeros(len(w), dtype=torch.int32) if seen is None else torch.tensor(seen, dtype=torch.int32)
    return LabelContributions(np.asarray(labels, np.int64), w, torch.zeros(w.shape, dtype=torch.int64), views, seen)


def _far_apart(n: int) -> torch.Tensor:
    return torch.arange(n, dtype=torch.float64)[:, None] * torch.tensor([10.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def two_blobs():
    s, truth = blobs(300)
    cams = cameras(s)
    maps = [np.maximum(render_labels(s, c, truth).numpy(), 0) for c in cams]  # background 0
    return s, truth, cams, maps


def test_two_separated_blobs_get_exactly_their_labels(two_blobs):
    s, truth, cams, maps = two_blobs
    result = lift(s, cams, maps)
    labels = result.splats.extras["label"]
    assert labels.dtype == torch.int32
    seen = labels >= 0
    assert int(seen.sum()) >= len(s) - 10  # only a few interior splats are hidden from every view
    assert torch.equal(labels[seen].long(), truth[seen])
    assert result.counts()[1] + result.counts()[2] == int(seen.sum())
    conf = result.splats.extras["label_confidence"]
    assert conf.dtype == torch.float32 and bool(((conf > 0.5) == seen).all())
    filled = lift(s, cams, maps, unseen="nearest").splats.extras["label"]
    assert torch.equal(filled.long(), truth)


def test_splats_no_view_sees_are_unknown(two_blobs):
    s, truth, cams, maps = two_blobs
    hidden = one_gaussian(0.0, 0.05).replace(means=torch.tensor([[0.0, 40.0, 0.0]]))  # far out of every view
    both = sf.Splats.concat([s, hidden])
    labels = lift(both, cams, maps).splats.extras["label"]
    assert int(labels[-1]) == -1
    assert int(lift(both, cams, maps, unseen="nearest").splats.extras["label"][-1]) in (1, 2)


def test_background_bias_moves_the_argmax():
    votes = _votes([[0.6, 0.4, 0.0], [0.0, 0.3, 0.2]])
    pos = _far_apart(2)
    assert assign_labels(votes, pos, knn=0).labels.tolist() == [0, 1]
    assert assign_labels(votes, pos, knn=0, background_bias=0.5).labels.tolist() == [1, 1]
    out = assign_labels(votes, pos, knn=0, background_bias=0.5)
    assert out.confidence.tolist() == pytest.approx([0.4 / 0.7, 0.6])
    assert assign_labels(votes, pos, knn=0, background=None, background_bias=0.5).labels.tolist() == [0, 1]


def test_minimum_contribution_and_agreement_make_unknown():
    votes = _votes([[0.0, 0.05, 0.0], [0.0, 3.0, 2.0], [0.0, 0.0, 0.0]], views=[[0, 1, 0], [0, 2, 3], [0, 0, 0]],
                   seen=[1, 5, 0])
    pos = _far_apart(3)
    assert assign_labels(votes, pos, knn=0).labels.tolist() == [1, 1, -1]
    assert assign_labels(votes, pos, knn=0, min_contribution=0.1).labels.tolist() == [-1, 1, -1]
    # splat 1: label 1 wins the votes but only 2 of its 5 views
    assert assign_labels(votes, pos, knn=0, min_agreement=0.5).labels.tolist() == [1, -1, -1]
    assert assign_labels(votes, pos, knn=0, min_agreement=0.4).labels.tolist() == [1, 1, -1]


def test_knn_majority_relabels_isolated_outliers():
    g = torch.Generator().manual_seed(0)
    pos = torch.cat([torch.randn(40, 3, generator=g) * 0.1, torch.randn(40, 3, generator=g) * 0.1 + 5.0]).double()
    truth = torch.cat([torch.ones(40), torch.full((40,), 2.0)]).long()
    weights = torch.nn.functional.one_hot(truth, 3).double()
    weights[3] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)  # two outliers vote for the other blob
    weights[50] = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    votes = _votes(weights.tolist())
    raw = assign_labels(votes, pos, knn=0).labels
    assert int(raw[3]) == 2 and int(raw[50]) == 1
    fixed = assign_labels(votes, pos, knn=8)
    assert torch.equal(fixed.labels, truth)
    assert float(fixed.confidence[3]) == pytest.approx(8 / 9)  # all 8 neighbours agree, itself not
    # the splat itself counts: its neighbourhood can never be unanimous for another label
    assert int(assign_labels(votes, pos, knn=8, knn_majority=1.0).labels[3]) == 2


def test_bad_options_are_value_errors():
    votes = _votes([[0.1, 0.2, 0.3]])
    pos = torch.zeros(1, 3)
    for kwargs in ({"unseen": "guess"}, {"background_bias": -1.0}, {"min_agreement": 2.0}, {"knn": -1},
                   {"min_contribution": -0.5}):
        with pytest.raises(ValueError):
            assign_labels(votes, pos, **kwargs)
    with pytest.raises(ValueError, match="means"):
        assign_labels(votes, torch.zeros(2, 3))


def test_a_gaussian_across_a_boundary_is_split_into_its_two_sides():
    s = one_gaussian(0.0, 0.15)
    cam = front_camera(64, 48)
    m = np.ones((48, 64), np.int64)
    m[:, 32:] = 2  # the image's left half is label 1, the right half label 2
    votes = contributions(s, [cam], [m], boundary=True)
    assert boundary_splats(votes).tolist() == [True]
    refined, parent = refine_boundaries(s, votes)
    assert len(refined) == 2 and parent.tolist() == [0, 0]
    # split along world x (image x), the halves' centres at +-sqrt(2/pi) sigma
    assert torch.allclose(refined.means[:, 1:], torch.zeros(2, 2), atol=1e-6)
    assert sorted(refined.means[:, 0].tolist()) == pytest.approx([-0.1197, 0.1197], abs=2e-4)
    assert float(sf.render(refined, cam).alpha.sum()) == pytest.approx(float(sf.render(s, cam).alpha.sum()), rel=0.1)
    result = lift(s, [cam], [m], refine=True)
    assert result.n_split == 1
    labels = result.splats.extras["label"].tolist()
    left = int(result.splats.means[:, 0].argmin())
    assert labels[left] == 1 and labels[1 - left] == 2
    unsplit = lift(s, [cam], [m]).splats
    assert len(unsplit) == 1


def test_labels_survive_ply_and_edit_keep(two_blobs, tmp_path):
    s, _, cams, maps = two_blobs
    labelled = lift(s.with_extras(tag=torch.arange(len(s), dtype=torch.int32)), cams, maps).splats
    path = tmp_path / "labelled.ply"
    sf.save(labelled, path)
    back = sf.load(path)
    assert back == labelled  # extras (label, label_confidence, tag) with their dtypes
    kept = apply_actions(back, [("keep", "label==1")])
    assert len(kept) == int((labelled.extras["label"] == 1).sum()) > 0
    assert bool((kept.extras["label"] == 1).all())
    assert kept.extras["tag"].tolist() == labelled.extras["tag"][labelled.extras["label"] == 1].tolist()


@pytest.mark.parametrize("action", [
    ("translate", "0.1,0,0"), ("rotate", "0,30,0"), ("scale", "2"), ("crop-box", "-1,-1,-1,0,1,1"),
    ("crop-sphere", "0.6,0,0,0.3"), ("delete-box", "-1,-1,-1,0,1,1"), ("keep", "label==2 or x < 0"),
    ("delete", "label_confidence < 0.9"), ("filter-nan", None), ("sh-degree", "0"), ("remove-floaters", None),
    ("morton", None),
])
def test_labels_survive_every_edit_operation(two_blobs, action):
    s, _, cams, maps = two_blobs
    tag = torch.arange(len(s), dtype=torch.int32)
    labelled = lift(s.with_extras(tag=tag), cams, maps).splats
    out = apply_actions(labelled, [action])
    assert 0 < len(out) and set(out.extras) == {"tag", "label", "label_confidence"}
    rows = out.extras["tag"].long()
    assert torch.equal(out.extras["label"], labelled.extras["label"][rows])
    assert torch.equal(out.extras["label_confidence"], labelled.extras["label_confidence"][rows])
