<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile for the real-time stack: config/dds/fastdds_udp_only.xml with the
     participant's announcements every 30 s instead of Fast DDS's 3 s. Opt in with
     FASTRTPS_DEFAULT_PROFILES_FILE=config/dds/fastdds_realtime.xml before bin/env.sh or
     bin/sccdc (they keep a profile that is set).

     Why: each announcement is read by every other participant's reception thread, which in
     a pinned process runs at the loop's FIFO priority minus one beside the shared-memory
     thread that delivers the state. bench/trace_rt.py (1 kHz, 10^5 cycles, 2026-12-23 14:00
     UTC) found the state reaching the control process 0.8 ms late every 3 000 samples with
     the default, and every 30 000 with announcements every 30 s (8 and 2 late; latency p99
     0.477 and 0.463 ms; that run's lease was 200 s, which does not enter the loop).
     What it costs: a participant that dies without saying so (SIGKILL) stays in the ROS
     graph, its publishers counted, for leaseDuration (100 s here, 20 s by default); one
     that shuts down announces it and leaves at once. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>sccdc_udp4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="sccdc_realtime" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>100</sec></leaseDuration>
          <leaseAnnouncement><sec>30</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
      <userTransports>
        <transport_id>sccdc_udp4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
