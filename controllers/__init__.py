"""Controllers: what MuJoCo does not model, injected at each step.

Each controller is a pure physics core (plain functions of angle, speed and
parameters, testable without MuJoCo) plus, for time-domain runs, a thin
adapter that reads the MuJoCo state and writes generalised forces.  The
frequency-domain sweep uses the same cores, so both engines see the same
physics.  Installed as ``vproto.controllers``.
"""
