"""Layer 5, outputs: matplotlib figures (:mod:`.plots`, :mod:`.air_engine_plots`), rerun recordings
(:mod:`.recording`, :mod:`.air_engine_recording`) and the reports of ``vproto run``."""
