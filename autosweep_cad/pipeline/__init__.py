"""The pipeline, on top of both sides: a photo (or its masks) to written CAD files
(:mod:`.run`), many photos (:mod:`.batch`), scoring against ground truth (:mod:`.evaluate`)
and the pictures of a result (:mod:`.preview`). Only this package and the CLI import
both ``recognition`` and the CAD side.
"""
