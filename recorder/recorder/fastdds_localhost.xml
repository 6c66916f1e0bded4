<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of the railmpc recorder (used only by the recorder process, only when
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and no FASTRTPS_DEFAULT_PROFILES_FILE is set; see record_node).
  A larger shared-memory port queue (Fast DDS default: 512 messages, ~70 ms of the graph's traffic) lets
  the recorder ride out scheduling stalls of a loaded machine without dropping samples. The transports are
  otherwise Fast DDS's built-in pair (SHM + UDPv4), so ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST keeps
  discovery on this machine exactly as without the profile. UDP is not bound to 127.0.0.1: the recorder
  then misses whole participants (in 3 of 8 runs measured), since they announce only non-loopback addresses.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>railmpc_recorder_shm</transport_id>
        <type>SHM</type>
        <port_queue_capacity>16384</port_queue_capacity>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>railmpc_recorder_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="railmpc_recorder" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>railmpc_recorder_shm</transport_id>
          <transport_id>railmpc_recorder_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
