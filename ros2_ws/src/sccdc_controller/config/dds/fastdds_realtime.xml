<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile for the real-time stack: the participant's announcements every 30 s
     instead of Fast DDS's 3 s. Opt in with FASTRTPS_DEFAULT_PROFILES_FILE=config/dds/fastdds_realtime.xml
     before bin/env.sh or bin/sccdc (they keep a profile that is set). It names no
     transport: under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps adds its own
     (shared memory and UDPv4), and a UDPv4 transport of the profile beside them would double
     every announcement's sends (bench/announce_sends.py).

     Why: under LOCALHOST each announcement is sent to the discovery ports of 32 participant
     ids on 127.0.0.1, and the sending holds up the participant's other sends and the CPU the
     loop runs on. bench/trace_rt.py (1 kHz, 10^5 cycles, 2026-12-23 14:00 UTC) found the
     state reaching the control process 0.8 ms late every 3 000 samples with the default, and
     every 30 000 with announcements every 30 s (8 and 2 late; latency p99 0.477 and
     0.463 ms; that run's lease was 200 s, which does not enter the loop).
     What it costs: a participant that dies without saying so (SIGKILL) stays in the ROS
     graph, its publishers counted, for leaseDuration (100 s here, 20 s by default); one
     that shuts down announces it and leaves at once. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="sccdc_realtime" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>100</sec></leaseDuration>
          <leaseAnnouncement><sec>30</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
