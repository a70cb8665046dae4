<?xml version="1.0" encoding="UTF-8"?>
<!--
  The Fast DDS profile of mts's graph processes (rmw_fastrtps_cpp, Fast DDS 2.x), given to each
  process as FASTRTPS_DEFAULT_PROFILES_FILE unless the environment names a profile of its own
  (FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE): mts launch, the
  experiments, the tests and the launch files alike (docs/reliability.md, "Stopping").

  One setting, the reliable writers' periodic heartbeat: 100 ms instead of Fast DDS's 3 s. A
  reader acknowledges what it received when a heartbeat asks, so a writer that stops learns
  only at the next heartbeat that its last samples arrived: a node process waits for that
  before it exits (run_nodes, wait_until_delivered), and each stop took up to 3 s (`mts demo`
  spent 2.4-3.2 s of its 5 s stop there). A lost sample is re-sent after the next heartbeat
  too, so a loaded machine's recorder also catches up sooner. Heartbeats go out only while a
  writer holds unacknowledged samples; on one host they cost little.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="mts_default_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
