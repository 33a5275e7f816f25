<?xml version="1.0" encoding="UTF-8" ?>
<!--
  dicycle's default Fast DDS profile: nothing beyond this machine (docs/network.md).
  Every participant discovers its peers over UDP on 127.0.0.1 only, by unicast (no multicast),
  and binds no socket on any other interface. Its data goes through shared memory: the default
  unicast locators are left to the two transports, so each participant announces an SHM
  locator beside its UDP one on 127.0.0.1, and Fast DDS sends over SHM to a participant of this
  machine (docs/performance.md: fewer UDP datagrams and less CPU per period). A SIGKILLed
  process leaves its segment in /dev/shm; dicycle_common.shm_clean removes such zombies when a
  graph starts.
  scripts/network.py points FASTRTPS_DEFAULT_PROFILES_FILE (Fast DDS 2.x, Jazzy) and
  FASTDDS_DEFAULT_PROFILES_FILE (3.x) here unless the run is opened with network "open".
-->
<dds>
  <profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>dicycle_loopback</transport_id>
        <type>UDPv4</type>
        <!-- unicast discovery probes this many participant ports on 127.0.0.1 -->
        <maxInitialPeersRange>64</maxInitialPeersRange>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>dicycle_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="dicycle_local" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>dicycle_loopback</transport_id>
          <transport_id>dicycle_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <!-- a killed process's endpoints are dropped after 5 s (default 20 s), so a ghost
               reader cannot hold a writer's acknowledgements or count at a start gate for long -->
          <discovery_config>
            <leaseDuration><sec>5</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
    <!-- every writer sends a heartbeat each 50 ms (Fast DDS's default is 3 s): the plant's final
         wait for acknowledgements, and a reader's NACK of a lost sample, take milliseconds -->
    <data_writer profile_name="dicycle_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
