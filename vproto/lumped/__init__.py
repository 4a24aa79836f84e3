"""Layer 2a, the lumped twin: mass, stiffness and damping matrices from a description
(:mod:`.twin`), natural frequencies (:mod:`.modes`), excitation (:mod:`.excitation`), order-response
sweeps (:mod:`.sweep`), order analysis of runs (:mod:`.order_analysis`), governor tuning."""
