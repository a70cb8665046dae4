"""The simulated plant: stepper, rollers, nip contact, sheet models, device models.

``Plant(config, seed)`` is the entry point (:mod:`mts_core.plant.plant`); parameters come from
:func:`mts_core.plant.config.load_plant_config`.
"""

from mts_core.plant.config import PlantConfig, load_plant_config
from mts_core.plant.plant import Plant, PlantSample, PlantTruth

__all__ = ["Plant", "PlantConfig", "PlantSample", "PlantTruth", "load_plant_config"]
