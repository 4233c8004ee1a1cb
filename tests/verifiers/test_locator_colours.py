"""Colour words grounded in their RGB (LocatorConfig.colour_grounding), and the default that leaves them hashed."""

import zlib

import numpy as np
import pytest
import torch

from rover_drake.paths import checkpoints_dir
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.modeling_locator import LocatorVerifier, colour_table, word_ids

SEEN, UNSEEN = ("red", "green", "blue", "yellow"), ("orange", "purple", "cyan")


def _embedding(model, word):
    ids = torch.tensor([word_ids(word, model.config)])
    with torch.no_grad():
        return model.loc.embed_words(ids)[0, 0]


def test_off_is_the_hash_and_the_shipped_locator_is_unchanged():
    cfg = LocatorConfig.from_scenario()
    assert cfg.colour_grounding == "off"
    ids = word_ids("put the orange cylinder in the blue square", cfg)
    assert ids[2] == 1 + zlib.crc32(b"orange") % (cfg.word_buckets - 1)
    assert max(ids) < cfg.word_buckets
    shipped = LocatorVerifier.from_pretrained(checkpoints_dir() / "locator")  # strict: the same tensors
    assert shipped.config.colour_grounding == "off" and shipped.loc.colour_map is None
    w = torch.tensor([word_ids("put the red block in the blue square", shipped.config)])
    torch.testing.assert_close(shipped.loc.embed_words(w), shipped.loc.emb(w), atol=0, rtol=0)


@pytest.mark.parametrize("mode", ["replace", "add"])
def test_an_unseen_colour_lands_beside_its_rgb_neighbours(mode):
    torch.manual_seed(0)
    model = LocatorVerifier(LocatorConfig.from_scenario(colour_grounding=mode)).eval()
    cfg = model.config
    rgb, index = colour_table()
    ids = word_ids("move the cyan cylinder to the red square", cfg)
    assert ids[2] == cfg.word_buckets + index["cyan"] and ids[0] < cfg.word_buckets  # only colour words move
    emb = {c: _embedding(model, c) for c in SEEN + UNSEEN}
    for colour in UNSEEN:
        by_rgb = sorted(SEEN, key=lambda s: np.linalg.norm(rgb[index[colour]] - rgb[index[s]]))
        by_emb = sorted(SEEN, key=lambda s: float((emb[colour] - emb[s]).norm()))
        if mode == "replace":  # the map alone: the seen colours nearest in RGB are nearest in the embedding
            # (purple is as near red as blue in RGB: the nearest two, in either order)
            near = 1 if colour != "purple" else 2
            assert set(by_emb[:near]) == set(by_rgb[:near]), (colour, by_emb, by_rgb)
            assert {"orange": ["yellow"], "cyan": ["blue"], "purple": ["blue", "red"]}[colour] == sorted(by_rgb[:near])
        # the colour part of the embedding is the map of the RGB, whatever the hash bucket holds
        col = model.loc.colour_map(torch.tensor(rgb[index[colour]], dtype=torch.float32) - 0.5).detach()
        base = model.loc.emb.weight[1 + zlib.crc32(colour.encode()) % (cfg.word_buckets - 1)].detach()
        torch.testing.assert_close(emb[colour], col if mode == "replace" else col + base, atol=1e-6, rtol=0)
    # a hashed word's embedding is its bucket's, as with grounding off
    torch.testing.assert_close(_embedding(model, "cylinder"),
                               model.loc.emb.weight[1 + zlib.crc32(b"cylinder") % (cfg.word_buckets - 1)].detach())


def test_grounded_colours_reach_the_keypoints_and_survive_a_round_trip(tmp_path):
    torch.manual_seed(0)
    model = LocatorVerifier(LocatorConfig.from_scenario(tasks=["pick_place"], width=16, head_width=32,
                                                        colour_grounding="replace")).eval()
    with torch.no_grad():
        model.loc.colour_map.weight.mul_(3.0)
    img = np.random.default_rng(0).integers(0, 255, (2, 128, 128, 3), dtype=np.uint8)
    state = np.zeros((2, 8), np.float32)
    texts = ["move the orange cylinder to the blue square", "move the cyan cylinder to the blue square"]
    pts, _ = model.estimate(img[[0, 0]], texts, state, np.zeros(2, int))
    assert np.abs(pts[0] - pts[1]).max() > 1e-5  # the colour word moves the points
    model.save_pretrained(tmp_path / "loc")
    again = LocatorVerifier.from_pretrained(tmp_path / "loc")
    assert again.config.colour_grounding == "replace"
    np.testing.assert_array_equal(again.estimate(img[[0, 0]], texts, state, np.zeros(2, int))[0], pts)


def test_a_bad_grounding_is_refused_by_name():
    with pytest.raises(ValueError, match=r"colour_grounding must be one of \('off', 'add', 'replace'\), got 'rgb'"):
        LocatorConfig.from_scenario(colour_grounding="rgb")
