"""Built-in plants. The default is :class:`lim.core.plants.lng_carrier.LngCarrier`."""
