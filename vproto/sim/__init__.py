"""Layer 3, the runtime: the time-domain run (:mod:`.runtime`, :mod:`.air_engine`), the compiled
kernel of force laws (:mod:`.kernel`), user callbacks (:mod:`.callbacks`)."""
