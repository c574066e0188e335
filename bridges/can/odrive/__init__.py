"""Drive profile ``odrive``: ODrive axes speaking CAN Simple (firmware 0.5 or 0.6).

- :mod:`.proto`: ids, layouts and pure codecs (checked against the packaged DBCs);
- :mod:`.config`: the ``[odrive]`` section (plus the shared ``[wheels]``, ``[pose]``, ``[sim]``);
- :mod:`.profile`: :class:`~.profile.OdriveProfile`, the controller end;
- :mod:`.sim`: the simulated axes on the shared bench.

Imports: the shared CAN modules (``..realdrive``, ``..senders``, ``..bench``,
``..drives_config``, ``..pose``...) and ``wmr_hil``; never another profile's folder.
"""
