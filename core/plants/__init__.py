"""Built-in plants: the LNG carrier (the default) and the differential-drive robot.

They are found by name like any plant (:data:`lim.core.plant.loading.BUILT_IN`,
:func:`lim.core.plant.load_plant`) and use only what a plant package may use: the plant
interface and, for the carrier's linearised reference model, the LIM types.
"""
