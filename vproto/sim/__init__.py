"""Layer 3, the runtime: the time-domain run (:mod:`.runtime`, :mod:`.air_engine`), the compiled
kernel of force laws (:mod:`.kernel`; its element kinds, one module each with a typed parameter
record, in :mod:`.elements`), the one install path of MuJoCo's callbacks (:mod:`.mjcb`), user
callbacks (:mod:`.callbacks`)."""
