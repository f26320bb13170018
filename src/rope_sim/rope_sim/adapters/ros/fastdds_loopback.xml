<?xml version="1.0" encoding="UTF-8" ?>
<!--
  rope_sim's Fast DDS profile for loopback-only DDS (the default; ROPE_SIM_DDS=network skips it).
  rope_sim.adapters.ros_env points FASTRTPS_DEFAULT_PROFILES_FILE here before rclpy.init, with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. Shared memory carries data between local processes;
  UDP is whitelisted to 127.0.0.1, with no multicast and discovery by unicast to 127.0.0.1, so
  every socket the process reads is on 127.0.0.1. The LOCALHOST range makes rmw_fastrtps append a
  UDPv4 transport of its own (no whitelist, out of any profile's reach) after this profile's:
  ours opens the receive sockets first, and rmw's adds only send sockets (one on 0.0.0.0, one per
  external address) that no thread reads. See docs/ros.md.
-->
<dds>
  <profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>rope_sim_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>rope_sim_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <!-- as rmw_fastrtps' LOCALHOST range: announce to up to 32 participants on this host -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="rope_sim_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>rope_sim_shm</transport_id>
          <transport_id>rope_sim_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <!-- a unicast discovery locator and no multicast one: Fast DDS then opens no multicast
               socket (the port is computed from the domain id) -->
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
</dds>
