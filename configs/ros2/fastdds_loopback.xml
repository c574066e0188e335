<?xml version="1.0" encoding="UTF-8" ?>
<!-- wmr-hil: Fast DDS (2.x, ROS 2 Jazzy) participant profile that keeps all DDS traffic on
     the loopback interface. UDPv4 only (the built-in UDP and shared-memory transports are
     off), every socket on 127.0.0.1, no multicast: participants find each other through the
     initial peer 127.0.0.1 (unicast discovery on the well-known ports of the domain).
     Loaded through FASTRTPS_DEFAULT_PROFILES_FILE (wmr_hil.bridges.ros2.env sets it). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>wmr_hil_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="wmr_hil_loopback" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>wmr_hil_udp_loopback</transport_id>
      </userTransports>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
