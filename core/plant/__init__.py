"""Plants: the interface a plant implements (:class:`Plant`), what it declares as plain data
(:class:`PlantInfo` and its parts), how one is found by name and checked
(:func:`load_plant`, installed plants by name through the entry-point group ``lim.plants``),
the conformance battery a plant author runs (:func:`check_plant`), and the plant a store's
trials came from.

A plant author imports from here: ``from lim.core.plant import Plant, Variable,
OperatingPoint, ChannelInfo, CombinedInfo``.
"""

from lim.core.plant.conformance import CheckResult, ConformanceReport, check_plant
from lim.core.plant.info import (
    DEFAULT_STEP_TIMES_S,
    ChannelInfo,
    CombinedInfo,
    InputInfo,
    OutputInfo,
    PlantInfo,
)
from lim.core.plant.interface import OperatingPoint, Plant, Variable
from lim.core.plant.loading import (
    built_in_plants,
    check_declaration,
    installed_plants,
    load_plant,
    plant_failure,
    plant_ref,
    ref_with,
)

__all__ = [
    "DEFAULT_STEP_TIMES_S", "ChannelInfo", "CheckResult", "CombinedInfo", "ConformanceReport",
    "InputInfo", "OperatingPoint", "OutputInfo", "Plant", "PlantInfo", "Variable",
    "built_in_plants", "check_declaration", "check_plant", "installed_plants", "load_plant",
    "plant_failure", "plant_ref", "ref_with",
]
