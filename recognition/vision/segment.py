"""Photo -> part instance masks: GeoNet stage 1, grouping, then stage 2 refinement.

The product is a :class:`~recognition.masks.MaskSet` in the same convention as the masks a
user gives to ``autosweep run --masks``, so everything after this point is the same path.
Each instance keeps its confidence (``Segmentation.scores``).

Layer rules of the convention are enforced on the way out: bodies do not overlap (a pixel
claimed by two goes to the more probable), and a profile's pixels belong to the body it
overlaps most (a body mask includes its visible profile).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from autosweep_cad.errors import NothingFoundError
from recognition.masks import SPECK_FRACTION, Box, Instance, MaskClass, MaskSet, largest_piece
from recognition.vision.looks import look_boxes, of_look
from recognition.vision.objectness import Objectness, proposal_features, shipped_objectness
from recognition.vision.scales import FINE_BELOW, FINE_MIN_SCORE, FINE_SIDE, across_scales

__all__ = ["MAX_MASK_SIDE", "Proposals", "Segmentation", "Segmenter"]

#: Masks are refined at most at this longer side and scaled up to the photo beyond it
#: (stage 1 sees 256 px; the modeling stage works at 512 px).
MAX_MASK_SIDE = 512
#: Instances less confident than this are dropped. Chosen on the validation scenes
#: (`python bench/calibrate_score.py`), never on real photos.
MIN_SCORE = 0.1
#: Pass 2 runs when the object's box (grown by ZOOM_MARGIN on each side) is below this
#: share of the photo's longer side; its crop is at least MIN_ZOOM_SHARE of it. Chosen on
#: held-out synthetic scenes (`python bench/calibrate_zoom.py`), never on real photos.
ZOOM_BELOW = 0.85
ZOOM_MARGIN = 0.15
MIN_ZOOM_SHARE = 0.25
#: Whether stage 1's coarse look and its second look average their heads with the
#: mirrored photo's (test-time flipping). Off: on the objectness calibration's held-out
#: synthetic scenes it raised the mean IoU and AP@0.7 of both sets, but the objectness
#: model fitted again on its proposals kept hardly any background out (threshold 0.1)
#: and false parts per photo doubled (0.27 -> 0.56 photographic, 0.10 -> 0.16 default);
#: at the shipped threshold the photographic mean IoU fell (docs/recognition.md).
MIRROR = False
#: The least score of an instance (kept by the objectness test) that seeds a look at its
#: group of objects when the joint box is too large for the second look
#: (recognition.vision.looks); None: no such looks. Chosen on held-out synthetic scenes
#: at 640 px (`python bench/calibrate_looks.py`), never on real photos; off again with the
#: objectness model fitted at 256 and 640 px: every seed score still adds false parts.
LOOKS: float | None = None
#: A box prompt is segmented in a crop grown by this share of the box's longer side on
#: each side (clipped to the photo): the network sees the object's edges against some
#: background, as in the scenes it was trained on, and the same margin on all four sides
#: keeps a thin box from losing its context across.
BOX_MARGIN = 0.15
#: A box prompt's object is there when its most confident body scores at least this: a
#: crop of background texture enlarged to the network's input can look like parts to it
#: (a checkered floor's squares as cuboids), scoring more than MIN_SCORE. Chosen on the
#: validation scenes (`python bench/calibrate_box.py`: best balanced accuracy, 92.7% of
#: the boxes around objects kept, 91.3% of those on background refused), never on real photos.
BOX_MIN_SCORE = 0.15


@dataclass(frozen=True)
class Proposals:
    """One photo's refined instances before the objectness test and the layer rules."""

    #: (class, score, refined probability at the working resolution)
    probs: list[tuple[MaskClass, float, np.ndarray]]
    #: the photo at the working resolution (H, W, 3) uint8, and its edge and contour maps
    work: np.ndarray
    maps: dict[str, np.ndarray] | None
    #: the photo's (H, W)
    shape: tuple[int, int]
    seconds: dict[str, float]


@dataclass(frozen=True)
class Segmentation:
    masks: MaskSet
    #: instance name -> confidence in [0, 1]
    scores: dict[str, float]
    seconds: dict[str, float] = field(default_factory=dict)


def _resize_to(image: np.ndarray, side: int) -> tuple[np.ndarray, float]:
    import cv2

    h, w = image.shape[:2]
    s = side / max(h, w)
    if abs(s - 1) < 1e-9:
        return image, 1.0
    return cv2.resize(
        image, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    ), s


class Segmenter:
    """GeoNet with its refinement, loaded once and called per photo.

    ``geonet`` / ``refine``: checkpoint paths (default: the shipped weights, checked
    against their checksums); ``refine=False`` skips stage 2. ``min_score``: the least
    confidence of an instance kept; ``box_min_score``: of a box prompt's best body;
    ``objectness``: the model that drops instances on the background (default: the
    shipped one, :mod:`recognition.vision.objectness`, when there is a refinement;
    False: keep them all). ``zoom_below``: the share of the photo's longer side below
    which the object's box gets a second, enlarged look (:data:`ZOOM_BELOW`).
    ``fine_side``: the longer side of the fine pass for small objects (None: no fine
    pass), ``fine_below`` and ``fine_min_score``: the instances it gives
    (:mod:`recognition.vision.scales`). ``mirror``: stage 1's coarse look and its second
    look also on the mirrored photo (:data:`MIRROR`). ``looks``: the least score of an
    instance kept by the objectness test that seeds a look at its group of objects when
    the joint box is too large for the second look (None: no such looks; :data:`LOOKS`,
    :mod:`recognition.vision.looks`).
    """

    def __init__(
        self,
        geonet: Path | None = None,
        refine: Path | Literal[False] | None = None,
        *,
        threads: int | None = None,
        min_score: float = MIN_SCORE,
        box_min_score: float = BOX_MIN_SCORE,
        objectness: Objectness | Literal[False] | None = None,
        zoom_below: float = ZOOM_BELOW,
        fine_side: int | None = FINE_SIDE,
        fine_below: float = FINE_BELOW,
        fine_min_score: float = FINE_MIN_SCORE,
        mirror: bool = MIRROR,
        looks: float | None = LOOKS,
    ):
        import torch

        from recognition.vision.geonet import FORMAT as GEONET_FORMAT
        from recognition.vision.geonet import GeoNet, GeoNetConfig
        from recognition.vision.refine import FORMAT as REFINE_FORMAT
        from recognition.vision.refine import RefineConfig, RefineNet
        from recognition.vision.weights import load_checkpoint, shipped

        if threads:
            torch.set_num_threads(threads)
        self.min_score = min_score
        self.box_min_score = box_min_score
        self.zoom_below = zoom_below
        self.fine_side, self.fine_below, self.fine_min_score = fine_side, fine_below, fine_min_score
        self.mirror = mirror
        self.looks = looks
        # The objectness model weighs refined masks; without the refinement it is left out.
        default = shipped_objectness() if refine is not False else None
        self.objectness = None if objectness is False else objectness or default
        data = load_checkpoint(geonet or shipped("geonet.pt"), GEONET_FORMAT)
        self.net = GeoNet(GeoNetConfig.from_dict(data["config"]))
        self.net.load_state_dict(data["state_dict"])
        self.net.eval()
        self.refiner = None
        if refine is not False:
            data = load_checkpoint(refine or shipped("refine.pt"), REFINE_FORMAT)
            self.refiner = RefineNet(RefineConfig.from_dict(data["config"]))
            self.refiner.load_state_dict(data["state_dict"])
            self.refiner.eval()

    def heads(self, image: np.ndarray, side: int | None = None, *, mirror: bool = False):
        """Stage 1 on a photo (H, W, 3) uint8: the head logits at the network's size
        (longer side ``input_size``), or at ``side``. ``mirror``: averaged with the heads
        of the mirrored photo, mirrored back (:func:`_mirror_average`)."""
        if mirror:
            flipped = self.heads(np.ascontiguousarray(image[:, ::-1]), side)
            return _mirror_average(self.heads(image, side), flipped)
        import torch

        side = side or self.net.cfg.input_size
        small, _ = _resize_to(image, side)
        h, w = small.shape[:2]
        # Pad to a multiple of 32 with mid gray (what the network saw least of: no edges).
        ph, pw = -(-h // 32) * 32, -(-w // 32) * 32
        pad = np.full((ph, pw, 3), 128, np.uint8)
        pad[:h, :w] = small
        x = torch.from_numpy(pad).permute(2, 0, 1)[None].float() / 255
        with torch.no_grad():
            out = self.net(x)
        return {k: v[..., :h, :w] for k, v in out.items()}

    def _zoom_box(self, out: dict, shape: tuple[int, int]) -> tuple[int, int, int] | None:
        """Square box (x0, y0, side) in photo pixels around what pass 1 found, when the
        object is small enough in the frame that a second look at it gains resolution."""
        import torch

        fg = (torch.softmax(out["body"][0], 0)[1:].sum(0) >= 0.5).numpy()
        ys, xs = np.nonzero(fg)
        if len(xs) < 8:
            return None
        nh, nw = fg.shape
        h, w = shape
        sy, sx = h / nh, w / nw
        x0, x1 = xs.min() * sx, (xs.max() + 1) * sx
        y0, y1 = ys.min() * sy, (ys.max() + 1) * sy
        side = max(x1 - x0, y1 - y0) * (1 + 2 * ZOOM_MARGIN)
        if side >= self.zoom_below * max(h, w):
            return None
        side = max(side, MIN_ZOOM_SHARE * max(h, w))
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        return int(round(cx - side / 2)), int(round(cy - side / 2)), int(round(side))

    def _look(
        self, image: np.ndarray, crop_w: tuple[float, float, float], ws: float, work_shape: tuple[int, int]
    ) -> list[tuple[MaskClass, float, np.ndarray]]:
        """Stage 1 on the square crop ``crop_w`` ``(x0, y0, side)`` (working pixels; the
        working image is the photo scaled by ``ws``), scaled to the network's input: its
        instances on the working image."""
        import cv2

        from recognition.vision.instances import heads_to_instances

        x0, y0, side = (round(v / ws) for v in crop_w)
        m = np.array([[1, 0, -x0], [0, 1, -y0]], np.float32)
        crop = cv2.warpAffine(image, m, (side, side), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_REPLICATE)
        out = self.heads(crop, mirror=self.mirror)
        return _on_work(heads_to_instances(out), work_shape, self.min_score, (x0 * ws, y0 * ws, side * ws))

    def proposals(self, image: np.ndarray, *, fine: bool = True) -> Proposals:
        """Stage 1 (with its second look at a small object, and unless ``fine`` is False
        its fine pass for small objects and, with ``looks``, its looks at objects apart)
        and the refinement: every instance above ``min_score`` as ``(class, score,
        refined probability)`` at the working resolution, before the objectness test and
        the layer rules."""
        from recognition.vision.refine import image_maps

        t0 = time.perf_counter()
        h, w = image.shape[:2]
        work, ws = _resize_to(image, min(MAX_MASK_SIDE, max(h, w)))
        stage1, joint = self._stage1(image, ws, work.shape[:2], fine)
        t1 = time.perf_counter()
        maps = image_maps(work) if self.refiner is not None or self.objectness is not None else None
        probs = self._refined(stage1, maps)
        found = Proposals(probs, work, maps, (h, w), {"segment": t1 - t0, "refine": time.perf_counter() - t1})
        if fine and not joint and self.looks is not None:
            found = replace(found, probs=self._looked(image, found, ws))
        return found

    def _stage1(
        self, image: np.ndarray, ws: float, work_shape: tuple[int, int], fine: bool
    ) -> tuple[list[tuple[MaskClass, float, np.ndarray]], bool]:
        """Stage 1's instances on the working image (the photo scaled by ``ws``), and
        whether they came from the second look at everything it found."""
        from recognition.vision.instances import heads_to_instances

        out = self.heads(image, mirror=self.mirror)
        # Pass 2: a small object is looked at again, cropped and enlarged to the
        # network's full input (what a detector's second stage does with its boxes).
        box = self._zoom_box(out, image.shape[:2])
        if box is None:
            found = _on_work(heads_to_instances(out), work_shape, self.min_score)
        else:
            x0, y0, side = box
            found = self._look(image, (x0 * ws, y0 * ws, side * ws), ws, work_shape)
        if fine and self.fine_side:
            # The fine pass: small objects anywhere, each scale trusted for the sizes it
            # sees well (recognition.vision.scales).
            small = heads_to_instances(self.heads(image, self.fine_side))
            found = across_scales(found, _on_work(small, work_shape, self.fine_min_score), self.fine_below)
        return found, box is not None

    def _refined(self, found: list, maps: dict | None) -> list[tuple[MaskClass, float, np.ndarray]]:
        from recognition.vision.refine import refine_mask

        if self.refiner is None:
            return list(found)
        assert maps is not None  # made whenever there is a refiner
        return [(cls, score, refine_mask(self.refiner, p, maps)) for cls, score, p in found]

    def _looked(self, image: np.ndarray, found: Proposals, ws: float) -> list[tuple[MaskClass, float, np.ndarray]]:
        """The refined instances of ``found`` with those of a look at each group of
        objects apart (:mod:`recognition.vision.looks`): groups of the instances the
        objectness test keeps, as the instances of their looks (a distractor looked at
        closely is only more pieces of background). Its times are added to ``found``'s."""
        t0 = time.perf_counter()
        seeds = self._on_objects(found)
        assert self.looks is not None  # called only with looks
        side = self.net.cfg.input_size * ws  # a look never enlarges the photo
        seen = []
        for look in look_boxes(
            seeds, ZOOM_MARGIN, self.zoom_below, MIN_ZOOM_SHARE, min_side=side, min_score=self.looks
        ):
            seen += [c for c in self._look(image, look.crop, ws, found.work.shape[:2]) if of_look(c[2], look)]
        t1 = time.perf_counter()
        seen = self._refined(seen, found.maps)
        found.seconds["segment"] += t1 - t0
        found.seconds["refine"] += time.perf_counter() - t1
        # A look's instances replace those they are, whatever their size.
        return across_scales(found.probs, seen, math.inf)

    def __call__(self, image: np.ndarray) -> Segmentation:
        found = self.proposals(image)
        t0 = time.perf_counter()
        probs = self._on_objects(found)
        return self.finish(found, probs, {"objectness": time.perf_counter() - t0})

    def _on_objects(self, found: Proposals) -> list[tuple[MaskClass, float, np.ndarray]]:
        """The instances of ``found`` that the objectness test keeps (all, without one)."""
        if self.objectness is None or not found.probs:
            return list(found.probs)
        assert found.maps is not None  # made whenever there is an objectness model
        feats = proposal_features(found.probs, found.work, found.maps)
        return [
            p for p, f in zip(found.probs, feats, strict=True) if f and self.objectness(f) >= self.objectness.threshold
        ]

    @staticmethod
    def finish(found: Proposals, probs: list, seconds: dict[str, float] | None = None) -> Segmentation:
        """The masks of the kept ``probs`` of ``found``: the layer rules applied, scaled to
        the photo and numbered. Raises NothingFoundError when no body is left."""
        t0 = time.perf_counter()
        masks, scores = _finish(probs, found.work.shape[:2], found.shape)
        if not any(i.cls.is_body for i in masks.instances):
            raise NothingFoundError("photo", "no part found")
        return Segmentation(masks, scores, {**found.seconds, **(seconds or {}), "masks": time.perf_counter() - t0})

    def in_box(self, image: np.ndarray, box: Box) -> Segmentation:
        """The object inside ``box`` (photo pixels, inside the photo) of a photo (H, W, 3)
        uint8, without the objectness test: full-size masks of the instances that lie
        mostly inside it, clipped to it (:meth:`MaskSet.within`). Raises
        NothingFoundError when no body is left, or when none scores ``box_min_score``.

        The crop around the box is segmented as a photo of its own, so the network sees
        the object at its full input size whatever its size in the photo; its masks go
        back where the crop came from, so the modeling stage sees the whole photo and its
        camera (the principal point stays the photo's centre)."""
        h, w = image.shape[:2]
        pad = round(BOX_MARGIN * max(box.width, box.height))
        x0, y0 = max(0, box.x0 - pad), max(0, box.y0 - pad)
        x1, y1 = min(w, box.x1 + pad), min(h, box.y1 + pad)
        # The box is the user's word on where the object is: the objectness test, which
        # looks for background in a whole photo, is left out (BOX_MIN_SCORE was chosen
        # on such crops without it, and a crop's parts come out smaller and less sure:
        # the sample mug's handle scores 0.38 in its box against 0.71 in the photo). The
        # fine pass and the looks at objects apart are left out for the same reason: the
        # crop already frames the object at the network's size, and BOX_MIN_SCORE was
        # chosen without them.
        found = self.proposals(np.ascontiguousarray(image[y0:y1, x0:x1]), fine=False)
        seg = self.finish(found, found.probs)
        pasted = []
        for inst in seg.masks.instances:
            full = np.zeros((h, w), dtype=bool)
            full[y0:y1, x0:x1] = inst.mask
            pasted.append(Instance(inst.cls, inst.number, full, inst.source))
        masks, names = MaskSet(w, h, tuple(pasted), seg.masks.warnings).within(box)
        scores = {names[k]: s for k, s in seg.scores.items() if k in names}
        if max((scores[i.name] for i in masks.bodies), default=-1.0) < self.box_min_score:
            raise NothingFoundError("photo", "no part found")
        return Segmentation(masks, scores, seg.seconds)


def _mirror_average(out: dict, flipped: dict) -> dict:
    """The heads ``out`` of a photo averaged with ``flipped``, the heads of its mirror
    image: class and centre probabilities averaged (and given back as logits), offsets
    averaged with the mirror's x components negated (a vote to the left in the mirror is
    one to the right here)."""
    import torch

    avg = {}
    for k, v in out.items():
        m = torch.flip(flipped[k], dims=[-1])
        if k == "center":
            q = ((torch.sigmoid(v) + torch.sigmoid(m)) / 2).clamp(1e-6, 1 - 1e-6)
            avg[k] = torch.log(q / (1 - q))
        elif k == "offset":
            m = m.clone()
            m[:, 0::2] = -m[:, 0::2]
            avg[k] = (v + m) / 2
        else:  # class logits: softmax(log p) = p
            avg[k] = torch.log((torch.softmax(v, 1) + torch.softmax(m, 1)) / 2)
    return avg


def _on_work(
    found: list, shape: tuple[int, int], min_score: float, crop: tuple[float, float, float] | None = None
) -> list[tuple[MaskClass, float, np.ndarray]]:
    """The grouped instances ``(class, mask, score, prob)`` of a network grid scoring at
    least ``min_score``, as ``(class, score, prob)`` on the working image of ``shape``:
    the grid spans the whole photo, or the square crop ``(x0, y0, side)`` of it, in
    working pixels."""
    import cv2

    wh, ww = shape
    out = []
    for cls, _mask, score, prob in found:
        if score < min_score:
            continue
        if crop is None:
            p = cv2.resize(prob, (ww, wh), interpolation=cv2.INTER_LINEAR)
        else:
            # (pixel centres: x_work + 0.5 = x0 + (u + 0.5) * side / gw)
            x0, y0, side = crop
            gh, gw = prob.shape
            sx, sy = side / gw, side / gh
            to_work = np.array([[sx, 0, x0 + 0.5 * sx - 0.5], [0, sy, y0 + 0.5 * sy - 0.5]], np.float32)
            p = cv2.warpAffine(
                prob, to_work, (ww, wh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
            )
        out.append((cls, score, p))
    return out


def _finish(
    probs: list[tuple[MaskClass, float, np.ndarray]], work_shape: tuple[int, int], shape: tuple[int, int]
) -> tuple[MaskSet, dict[str, float]]:
    """Apply the layer rules, scale to the photo, number the instances."""
    import cv2

    min_area = max(12, SPECK_FRACTION * work_shape[0] * work_shape[1])
    bodies = [(c, s, p) for c, s, p in probs if c.is_body]
    profiles = [(c, s, p) for c, s, p in probs if not c.is_body]
    body_masks = []
    if bodies:
        stack = np.stack([p for _, _, p in bodies])
        owner = stack.argmax(0)
        inside = stack.max(0) >= 0.5
        body_masks = [inside & (owner == k) for k in range(len(bodies))]
    prof_masks = []
    for c, s, p in profiles:
        m = p >= 0.5
        if m.sum() < min_area:
            continue
        if body_masks:
            k = int(np.argmax([(m & b).sum() for b in body_masks]))
            body_masks[k] |= m
            # A profile that another body's pixels cover is not visible there.
            for j, b in enumerate(body_masks):
                if j != k:
                    b &= ~m
        prof_masks.append((c, s, m))
    out: list[tuple[MaskClass, float, np.ndarray]] = [
        (c, s, m) for (c, s, _), m in zip(bodies, body_masks, strict=True) if m.sum() >= min_area
    ]
    out += prof_masks
    instances: list[Instance] = []
    scores: dict[str, float] = {}
    counters: dict[MaskClass, int] = {}
    h, w = shape
    for c, s, m in out:
        if m.shape != (h, w):
            m = cv2.resize(m.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) >= 0.5
        # One region per instance, as masks are read: a predicted instance in pieces is
        # occluded or has stray pixels, and the modeling stage fits the main piece of both.
        m = largest_piece(m)
        k = counters.get(c, 0)
        counters[c] = k + 1
        inst = Instance(c, k, m, "geonet")
        instances.append(inst)
        scores[inst.name] = round(float(s), 4)
    return MaskSet(width=w, height=h, instances=tuple(instances)), scores
