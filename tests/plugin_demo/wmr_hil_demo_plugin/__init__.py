"""wmr-hil plugin demo: the ``demo`` link (:mod:`.link`, with its node :mod:`.node`) and the
``demo402`` drive profile (:mod:`.profile`). Nothing in wmr-hil names either."""
