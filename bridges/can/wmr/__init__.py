"""Drive profile ``wmr``: the project's own protocol (``configs/can/wmr.dbc``).

- :mod:`.protocol`: the DBC with node ids remapped, its struct codecs, the schedule;
- :mod:`.profile`: :class:`~.profile.WmrProfile`, the controller end;
- :mod:`.node`: :class:`~.node.CanDriveNode`, the simulated two-wheel drive node;
- :mod:`.cli`: the node as its own process (``wmr-hil bridge can``).

Imports: the shared CAN modules (``..frames``, ``..codec``, ``..busload``, ``..port``,
``..profile``, ``..senders``, ``..faultbus``, ``..plants``, ``..serving``, ``..cli``,
``..settings``) and ``wmr_hil``; never another profile's folder.
"""
