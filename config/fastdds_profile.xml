<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for the bench's processes (set by scripts/env.sh through
  FASTRTPS_DEFAULT_PROFILES_FILE; ROS QoS settings still apply on top).

  A reliable writer repairs a lost sample only when its reader answers the writer's
  next heartbeat. Fast DDS sends one every 3 s by default: a sample dropped on a full
  shared-memory queue of a busy reader (the recorder takes ~15 topics at the control
  rate) then arrives up to 3 s late, and a sparse topic has no later sample to reveal
  the loss sooner. The experiment events were seen missing from a killed recorder's
  bag in this way. 50 ms bounds the repair delay; it adds about 20 small messages per
  second per writer and reader pair.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="sea_bench_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
