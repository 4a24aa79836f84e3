"""Layer 2b, the multibody build: MjSpec models with real bodies, joints and constraints
(:mod:`.build`, :mod:`.air_engine`), their meshes (:mod:`.meshes`), MJCF export, and linearisation
of the built model (:mod:`.linearise`)."""
