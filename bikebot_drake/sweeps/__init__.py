"""What every sweep shares: the config-keyed result store (:mod:`.store`)
and the Dask engine that runs the items (:mod:`.engine`)."""
