<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for the bench's processes (set by scripts/env.sh through
  FASTRTPS_DEFAULT_PROFILES_FILE; the ROS QoS settings still apply on top).
  Measured on the development machine, see docs/reliability.md, "DDS timing".

  Participant announcements every 0.25 s, not 3 s: a process that starts (or restarts)
  reaches the running ones at once, but each of them answers only with its next
  periodic announcement. A restarted controller waited up to 3 s for the reference's
  publisher while the driver already took its commands; a new subscriber saw a running
  publisher 0.0-2.8 s after its node was created (8 starts) with the default, and
  0.0-0.25 s with this setting.

  Reliable writers' heartbeat every 0.2 s, not 3 s: a writer repairs a lost sample only
  when its reader answers the writer's next heartbeat. A sample dropped on a full
  shared-memory queue of a busy reader (the recorder takes ~15 topics at the control
  rate) then arrives up to 3 s late, and a sparse topic (the experiment events) has no
  later sample to reveal the loss sooner. The period also sets how the realtime loop's
  late answers fall: at 1 kHz with the recorder they bunch at the heartbeat's phase, and
  fewer come with a shorter period (bench_graph.py, 60 s runs alternated in one
  invocation, SCHED_FIFO, docs/real-bench.md "Fourth round"): answered in time 99.38 %
  with 3 s, 99.32-99.71 % with 0.5 s, 99.88-99.96 % with 0.1 s, 99.92-99.97 % with 0.2 s.

  The participant's asynchronous sender thread (dds.asyn.*) under normal scheduling,
  even in a process started under SCHED_FIFO (the realtime bench: every other thread
  inherits the policy). Under SCHED_FIFO this thread was seen spinning at 94 % of a
  core in both plant_sim and hw_driver after a run aborted, for 14 minutes, which left
  the rest of a two-core machine 5 % of the CPU (the kernel's realtime throttle); the
  same failure is reported upstream for Fast DDS in realtime processes.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="sea_bench_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>250000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
        <builtin_controllers_sender_thread>
          <scheduling_policy>0</scheduling_policy>
          <priority>0</priority>
        </builtin_controllers_sender_thread>
      </rtps>
    </participant>
    <data_writer profile_name="sea_bench_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>200000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
