"""Layer 4, studies: crank-train studies (:mod:`.crank`), start-up/shut-down scenarios
(:mod:`.scenarios`), air-engine studies (:mod:`.air_engine`) and the case runner (:mod:`.doe`)."""
