"""Built-in plants, by name (``--plant NAME``; :func:`lim.core.plant.load_plant`).

The default is :class:`lim.core.plants.lng_carrier.LngCarrier`.
"""

BUILT_IN = {
    "lng_carrier": "lim.core.plants.lng_carrier:LngCarrier",
    "robot": "lim.core.plants.robot:DiffDriveRobot",
}
"""Name -> ``module:factory`` of each built-in plant."""

DEFAULT = "lng_carrier"
"""The plant used when none is named (and for ``--plant default``)."""
