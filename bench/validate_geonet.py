"""Score a GeoNet checkpoint on a training config's validation set, as training does.

    python bench/validate_geonet.py CHECKPOINT [--config recognition/training/configs/geonet_photo.toml]

The same evaluation the training loop runs at each ``eval_every`` (stage 1 alone, every
instance the heads give, the config's ``eval_images`` first validation scenes), so a
checkpoint that was not trained by that config (the previous release's, say) can be put
beside the run's curve. Prints mean mask IoU, AP@0.5, AP@0.7 and false parts per photo.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    import torch

    from recognition.training.geonet_job import GeoNetJob
    from recognition.training.job import load_config
    from recognition.vision.weights import load_checkpoint

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--config", type=Path, default=ROOT / "recognition/training/configs/geonet_photo.toml")
    args = ap.parse_args()
    torch.set_num_threads(1)
    job = GeoNetJob(load_config(args.config))
    job.net.load_state_dict(load_checkpoint(args.checkpoint, job.FORMAT)["state_dict"])
    e = job.evaluate()
    print(
        f"{args.checkpoint}: mean IoU {e['iou_mean']:.3f}, AP@0.5 {e['ap50_mean']:.3f}, "
        f"AP@0.7 {e['ap70_mean']:.3f}, false parts per photo {e['false_parts_per_photo']:.2f}"
    )


if __name__ == "__main__":
    main()
