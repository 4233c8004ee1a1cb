"""Hue rotation (colour_aug.py): a rotation of RGB about the grey axis, applied to frames and colour words alike."""

import math

import pytest
import torch

from rover_drake.verifiers.locator.colour_aug import hue_rotations, recolour_words, rotate_images
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.modeling_locator import colour_table, word_ids

BUCKETS = LocatorConfig.from_scenario(colour_grounding="replace").word_buckets


def _table():
    rgb, index = colour_table()
    return torch.tensor(rgb, dtype=torch.float32), index


def test_rotations_are_rotations_that_keep_grey_and_a_third_turn_cycles_the_channels():
    theta = torch.tensor([0.0, 0.7, 2 * math.pi / 3, -2.0])
    rot = hue_rotations(theta)
    eye = torch.eye(3).expand(4, 3, 3)
    torch.testing.assert_close(rot @ rot.transpose(1, 2), eye, atol=1e-6, rtol=0)
    torch.testing.assert_close(torch.linalg.det(rot), torch.ones(4), atol=1e-6, rtol=0)
    torch.testing.assert_close(rot[0], torch.eye(3), atol=1e-7, rtol=0)
    grey = torch.tensor([0.3, 0.3, 0.3])
    torch.testing.assert_close(rot @ grey, grey.expand(4, 3), atol=1e-6, rtol=0)
    red = torch.tensor([1.0, 0.0, 0.0])
    torch.testing.assert_close(rot[2] @ red, torch.tensor([0.0, 1.0, 0.0]), atol=1e-6, rtol=0)  # red -> green
    with pytest.raises(ValueError, match=r"theta must have shape \[B\]"):
        hue_rotations(torch.zeros(2, 1))


def test_images_rotate_pixel_by_pixel_and_stay_in_range():
    torch.manual_seed(0)
    img = torch.rand(2, 3, 5, 4)
    rot = hue_rotations(torch.tensor([0.0, 2 * math.pi / 3]))
    out = rotate_images(img.clone(), rot)
    torch.testing.assert_close(out[0], img[0], atol=1e-6, rtol=0)  # angle 0: unchanged
    torch.testing.assert_close(out[1], img[1][[2, 0, 1]], atol=1e-6, rtol=0)  # (r, g, b) -> (b, r, g)
    big = rotate_images(torch.ones(1, 3, 2, 2) * torch.tensor([1.0, 0.0, 0.0])[None, :, None, None],
                        hue_rotations(torch.tensor([1.0])))
    assert big.min() >= 0 and big.max() <= 1
    with pytest.raises(ValueError, match=r"images \[B, 3, H, W\]"):
        rotate_images(torch.rand(2, 4, 3, 3), rot)


def test_colour_words_follow_the_rotation_and_other_words_stay():
    table, index = _table()
    cfg = LocatorConfig.from_scenario(colour_grounding="replace")
    ids = torch.tensor([word_ids("put the red cube in the blue square", cfg)] * 3)
    rot = hue_rotations(torch.tensor([0.0, 2 * math.pi / 3, 4 * math.pi / 3]))
    out = recolour_words(ids, rot, table, BUCKETS)
    name = {i: n for n, i in index.items()}
    words = [[name[int(i) - BUCKETS] for i in row if i >= BUCKETS] for row in out]
    assert words == [["red", "blue"], ["lime", "red"], ["blue", "lime"]]  # (r, g, b) -> (b, r, g), twice
    colour = ids >= BUCKETS
    assert torch.equal(out[~colour], ids[~colour])
    hashed = torch.tensor([word_ids("put the cube in the square", cfg)])
    assert torch.equal(recolour_words(hashed, rot[1:2], table, BUCKETS), hashed)


def test_hue_rotation_needs_grounded_colour_words(tmp_path):
    import rover_drake.verifiers.locator.train_locator as tl

    with pytest.raises(ValueError, match="hue_rotation must be a fraction"):
        tl.LocatorTrainConfig(hue_rotation=1.5)
    with pytest.raises(ValueError, match="hue_rotation needs a locator with colour grounding"):
        tl.train_locator([tmp_path], tmp_path / "run", tl.LocatorTrainConfig(hue_rotation=0.5), progress=False)
