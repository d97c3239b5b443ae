"""The pipeline, on top of both sides: a photo (or its masks) to written CAD files
(:mod:`.run`), many photos (:mod:`.batch`), scoring against ground truth (:mod:`.evaluate`),
the pictures of a result (:mod:`.preview`) and the browser page that corrects one
(:mod:`.studio`). Only this package and the CLI import both ``recognition`` and the CAD side.
"""
