"""The simulated plant: stepper, rollers, nip contact, sheet models, device models.

``Plant(config, seed)`` is the entry point (:mod:`mts_core.plant.plant`); parameters come from
:func:`mts_core.plant.config.load_plant_config`, the 95 % intervals of a fitted plant's
``uncertainty:`` section from :func:`~mts_core.plant.config.load_uncertainty`.
"""

from mts_core.plant.config import PlantConfig, load_plant_config, load_uncertainty
from mts_core.plant.plant import Plant, PlantSample, PlantTruth

__all__ = ["Plant", "PlantConfig", "PlantSample", "PlantTruth", "load_plant_config", "load_uncertainty"]
