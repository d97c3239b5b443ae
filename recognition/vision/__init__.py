"""The networks at inference: GeoNet (:mod:`.geonet`) and its instance decoding
(:mod:`.instances`), the mask refinement (:mod:`.refine`), the trajectory LeNet
(:mod:`.trajectory_class`), the segmenter that runs them on a photo (:mod:`.segment`) and
the checkpoint format (:mod:`.weights`). Never imports :mod:`recognition.training`.
"""
