<?xml version="1.0" encoding="UTF-8" ?>
<!-- sim_node's Fast DDS participant: Fast DDS's own transports (shared memory, then UDPv4), the shared-memory
     segment 16 MiB instead of 512 KiB. A writer takes its samples' buffers from its segment, and a reader that
     has not yet taken a sample holds its buffer: 512 KiB is two 320x240 stereo images, so a subscriber kept
     from running (a loaded machine) made the next write, even of /clock, wait up to its max_blocking_time
     (physics stalls of 57-120 ms). sim_node uses this file unless FASTRTPS_DEFAULT_PROFILES_FILE,
     FASTDDS_BUILTIN_TRANSPORTS or a DEFAULT_FASTRTPS_PROFILES.xml in the working directory says otherwise. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>eyehand_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>eyehand_udpv4</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="eyehand_sim_node" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>eyehand_shm</transport_id>
          <transport_id>eyehand_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
