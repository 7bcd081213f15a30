<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of the sccdc stack: UDPv4 only, no shared-memory transport.
     A process killed with SIGKILL leaves its shared-memory ports in /dev/shm, and later
     participants of the same domain were seen to hang at creation on them. bin/env.sh
     points FASTRTPS_DEFAULT_PROFILES_FILE here unless one is set. -->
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
