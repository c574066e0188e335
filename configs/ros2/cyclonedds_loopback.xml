<?xml version="1.0" encoding="UTF-8" ?>
<!-- wmr-hil: Cyclone DDS configuration that keeps all DDS traffic on the loopback
     interface: the one interface 127.0.0.1, no multicast, unicast discovery through the
     peer 127.0.0.1 (participant indices 0..32 probed). Loaded through CYCLONEDDS_URI
     (wmr_hil.bridges.ros2.env sets it) when RMW_IMPLEMENTATION=rmw_cyclonedds_cpp. Not
     exercised on the project's own machines (no rmw_cyclonedds wheel on the registry). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
