"""Layer 1, the description: frozen, typed machine descriptions (:mod:`.machine`, :mod:`.air_engine`),
their model files (:mod:`.files`), gas tables (:mod:`.pressure`, :mod:`.compressor`,
:mod:`.combustion`), motors, kinematics.  Imports nothing heavier than numpy and pint."""
