"""Plants for closed loop: one protocol (:mod:`fuzzytune.plants.base`) and its adapters.

``make_plant(SPEC)`` (:mod:`fuzzytune.plants.specs`) builds one from a command-line spec:
``tank`` (the water tank, python-control), ``gymnasium:ENV-ID``, ``control:MODULE:FUNCTION``
(a python-control system factory), ``fmu:PATH.fmu`` (co-simulation through FMPy) or
``python:MODULE:FUNCTION`` (any callable returning a plant). docs/data.md.
"""

from fuzzytune.plants.base import METRICS, Episode, Plant, run_episode
from fuzzytune.plants.specs import make_plant

__all__ = ["METRICS", "Episode", "Plant", "make_plant", "run_episode"]
