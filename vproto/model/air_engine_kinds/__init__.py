"""The air engine's element kinds: its parts as elements of the protocol (:mod:`vproto.model.element`).

:func:`.engine.air_engine_machine` lists them in a :class:`~vproto.model.machine.Machine`
with two nodes, the crank (crankshaft and flywheel) and the camshaft, joined by the 1:1 timing gears (a
``[[gear]]`` of ratio −1, an external mesh).  The common MuJoCo build, the compiled kernel and the
runtime take them as they take every kind, with no branch on the machine:

- :mod:`.air_cylinder`: the slider crank as real bodies, the cylinder gas as six activations;
- :mod:`.air_valve`: a cam, its follower with the pushrod, the rocker and the balanced valve, real bodies on
  their springs, the contacts in the kernel;
- :mod:`.crank_load`: the load law and the friction on the crank;
- :mod:`.starter`: the starting torque, on for the first ``duration`` seconds.

Each holds the air engine's own records of its part (``[geometry]``, ``[gas]``, ``[valve.*]``, ...), so
the kernel's force laws read the very values the air engine's description checked; they are not tables
of a crank-train model file (the registry, :mod:`vproto.model.kinds`, does not list them).
"""
