"""Result objects: labelled, time-first signals and analysis results with ``save``/``load``,
``to_json`` and ``plot()`` (which hands off to :mod:`vproto.output`)."""
