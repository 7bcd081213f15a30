<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of the sccdc stack: UDPv4 only, no shared-memory transport. bin/env.sh
     points FASTRTPS_DEFAULT_PROFILES_FILE here unless one is set, where
     ROS_AUTOMATIC_DISCOVERY_RANGE is SUBNET or SYSTEM_DEFAULT (two hosts). Under LOCALHOST,
     bin/env.sh's default, it names none: rmw_fastrtps (Jazzy) adds shared memory and a UDPv4
     transport of its own to a profile's, so this one's UDPv4 would only double every
     announcement's sends (bench/announce_sends.py). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>sccdc_udp4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="sccdc_udp_only" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>sccdc_udp4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
