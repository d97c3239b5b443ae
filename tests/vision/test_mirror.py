"""Stage 1's test-time flipping (``Segmenter(mirror=True)``, ``segment._mirror_average``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from recognition.masks import load_photo
from recognition.vision.segment import Segmenter, _mirror_average

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "mug.jpg"


def _mirrored(out: dict) -> dict:
    """Heads as the mirror image would give them if the network were exactly symmetric."""
    flipped = {k: torch.flip(v, dims=[-1]).clone() for k, v in out.items()}
    flipped["offset"][:, 0::2] *= -1
    return flipped


def test_heads_that_agree_with_their_mirror_are_kept() -> None:
    g = torch.Generator().manual_seed(0)
    out = {
        "body": torch.randn(1, 3, 8, 12, generator=g),
        "profile": torch.randn(1, 3, 8, 12, generator=g),
        "center": torch.randn(1, 2, 8, 12, generator=g),
        "offset": torch.randn(1, 4, 8, 12, generator=g),
    }
    avg = _mirror_average(out, _mirrored(out))
    for k in ("body", "profile"):
        assert torch.allclose(torch.softmax(avg[k], 1), torch.softmax(out[k], 1), atol=1e-6)
    assert torch.allclose(torch.sigmoid(avg["center"]), torch.sigmoid(out["center"]), atol=1e-5)
    assert torch.allclose(avg["offset"], out["offset"], atol=1e-6)


def test_a_vote_to_the_left_in_the_mirror_is_one_to_the_right() -> None:
    out = {k: torch.zeros(1, c, 4, 6) for k, c in (("body", 3), ("profile", 3), ("center", 2), ("offset", 4))}
    flipped = {k: v.clone() for k, v in out.items()}
    flipped["offset"][:, 0] = -1.0  # every pixel of the mirror votes left...
    flipped["offset"][:, 1] = 0.5  # ...and down
    avg = _mirror_average(out, flipped)
    assert torch.all(avg["offset"][:, 0] == 0.5) and torch.all(avg["offset"][:, 1] == 0.25)


def test_the_mirrored_photo_gives_the_mirrored_heads() -> None:
    # At 256 px the sample needs no padding, so averaging with the mirror makes stage 1
    # exactly symmetric: the heads of the mirrored photo are the mirror of the photo's.
    photo = load_photo(SAMPLE)
    seg = Segmenter(threads=1)
    a = seg.heads(photo, mirror=True)
    b = _mirrored(seg.heads(np.ascontiguousarray(photo[:, ::-1]), mirror=True))
    plain = seg.heads(photo)
    for k in a:
        assert torch.allclose(a[k], b[k], atol=1e-4), k
    # ...which the network alone is not.
    assert not torch.allclose(torch.softmax(plain["body"], 1), torch.softmax(a["body"], 1), atol=1e-3)
