"""segment.render_labels and the overlay: label images of labelled scenes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _segment_scenes import blobs, front_camera, one_gaussian

import splatfield as sf
from splatfield.segment import contributions, render_labels
from splatfield.segment.overlay import label_colours, overlay


def test_two_gaussians_side_by_side_and_background():
    s = sf.Splats.concat([one_gaussian(-0.4, 0.12), one_gaussian(0.4, 0.12)])
    cam = front_camera(64, 48)
    image, share = render_labels(s, cam, torch.tensor([7, 3]), return_share=True)
    assert image.shape == (48, 64) and image.dtype == torch.int64
    assert image[24, :32].unique().tolist() == [-1, 7] and image[24, 32:].unique().tolist() == [-1, 3]
    assert int(image[0, 0]) == -1 and int(image[24, 32]) == -1  # nothing there
    alpha = sf.render(s, cam).alpha
    # a lone Gaussian's pixel is its label where its alpha beats the transmittance left: alpha > 1/2
    assert torch.equal(image >= 0, alpha > 0.5)
    won = image >= 0
    assert torch.allclose(share[won], alpha[won].double(), atol=1e-6)
    assert torch.equal(render_labels(s.with_extras(label=torch.tensor([7, 3])), cam), image)


def test_front_gaussian_wins_and_unknown_counts_as_background():
    near = one_gaussian(0.0, 0.12).replace(means=torch.tensor([[0.0, 0.0, -0.5]]))
    far = one_gaussian(0.0, 0.4)
    s = sf.Splats.concat([near, far])
    cam = front_camera(64, 48)
    image = render_labels(s, cam, torch.tensor([1, 2]))
    assert int(image[24, 32]) == 1  # the centre: the near one covers it
    assert (image == 2).any()  # the far one's rim shows around it
    hidden = render_labels(s, cam, torch.tensor([-1, 2]))
    assert int(hidden[24, 32]) == -1  # unknown in front: background wins
    assert not (hidden == 1).any()


def test_label_images_lift_back_to_the_labels():
    s, truth = blobs(150, seed=4)
    cams = sf.orbit_cameras(s, 4, 48, 36)
    maps = [np.maximum(render_labels(s, c, truth).numpy(), 0) for c in cams]
    votes = contributions(s, cams, maps)
    best = torch.from_numpy(votes.labels)[votes.weights.argmax(1)]
    seen = votes.total > 0.5
    assert float((best[seen] == truth[seen]).double().mean()) > 0.97


def test_labels_must_fit():
    s = one_gaussian()
    with pytest.raises(ValueError, match="labels"):
        render_labels(s, front_camera())
    with pytest.raises(ValueError, match="integers"):
        render_labels(s, front_camera(), torch.tensor([0.5]))


def test_overlay_tints_labelled_pixels_only():
    rgb = np.full((4, 6, 3), 0.5)
    lab = np.full((4, 6), -1)
    lab[1:3, 1:3] = 0
    out = overlay(rgb, lab, opacity=1.0)
    assert out.dtype == np.uint8 and out.shape == (4, 6, 3)
    assert out[0, 5].tolist() == [128, 128, 128]  # background untouched
    colours = label_colours(lab)
    assert colours[0, 0].tolist() == [0, 0, 0] and colours[1, 1].tolist() == [230, 26, 26]  # PALETTE[0]
    assert out[1, 1].tolist() == [255, 255, 255]  # boundary pixels are drawn white
    with pytest.raises(ValueError, match="size"):
        overlay(rgb, lab[:2])
