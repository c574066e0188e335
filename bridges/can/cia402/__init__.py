"""Drive profile ``cia402``: CANopen CiA 402 drives in cyclic synchronous torque mode.

- :mod:`.objects`: CiA 301 / 402 facts and pure functions (no bus, no canopen);
- :mod:`.config`: the ``[cia402]`` section (plus the shared ``[wheels]``, ``[pose]``, ``[sim]``);
- :mod:`.profile`: :class:`~.profile.Cia402Profile`, the controller end (canopen's SDO
  client), with its bring-up in :mod:`.bringup`;
- :mod:`.sim`: the simulated drives (canopen's ``LocalNode``) on the shared bench.

Imports: the shared CAN modules (``..realdrive``, ``..senders``, ``..bench``,
``..drives_config``, ``..pose``...), ``canopen`` and ``wmr_hil``; never another profile's folder.
"""
