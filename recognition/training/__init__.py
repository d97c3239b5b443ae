"""Training the networks: the loop and its config (:mod:`.loop`, :mod:`.job`), one job per
network (:mod:`.geonet_job`, :mod:`.refine_job`, :mod:`.trajectory_job`), the cached
datasets (:mod:`.dataset`) and the run configs (``configs/*.toml``).
"""
