"""The plant a store's trials came from: its declaration, and its code where it can be
loaded (for held steps against the plant)."""

from __future__ import annotations

from lim.core.base.errors import BadInput
from lim.core.base.ports import PlantStore
from lim.core.plant.info import PlantInfo
from lim.core.plant.loading import load_plant


def plant_info_of(store: PlantStore, plant_hash: str | None, plant_name: str | None = None,
                  n_inputs: int = 2) -> PlantInfo:
    """The declaration the store keeps for ``plant_hash``.

    Trials stored by an older lim (or a script) may have none: trials of the built-in plant
    (by name) get its declaration, any other a generic one (inputs ``u0..``).
    """
    info = store.plants.info(plant_hash)
    if info is not None:
        return info
    default = load_plant(None)
    if plant_name in (None, default.name):
        return default.info()
    return PlantInfo.generic(plant_name or "unknown", n_inputs, parameter_hash=plant_hash or "")


def plant_of(store: PlantStore, plant_hash: str | None):
    """The plant (its code) whose trials these are, for held steps; ``None`` when there is
    none to load: no stored reference and not the built-in plant, or a plant whose
    parameters no longer hash the same (changed since the trials were simulated).

    Raises
    ------
    BadInput
        The stored reference names a plant that cannot be loaded now (its module not
        importable from here, its factory failing), naming the cause: a user who forgot
        the plant's package or ``PYTHONPATH`` is told so, not that the trials were measured.
    """
    ref = {p["hash"]: p["ref"] for p in store.plants.list()}.get(plant_hash)
    if ref is not None and ref not in ("default", None):
        plant = load_plant(ref)  # its failure, as it is, is the answer
        if plant_hash is None or plant.parameter_hash() == plant_hash:
            return plant
        return None
    try:
        plant = load_plant(None)
    except BadInput:
        return None
    return plant if plant_hash is None or plant.parameter_hash() == plant_hash else None
