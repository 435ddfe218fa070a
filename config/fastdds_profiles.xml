<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS default profiles for every rclpy process of gnc_replay (gnc_replay.rosenv sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the user set it). ROS QoS (reliability,
  history, depth, durability) still comes from the nodes; only timing the ROS QoS has no
  word for is set here.

  heartbeatPeriod: a reliable writer that has sent its whole window under flow control
  (max rate: the player waits for acks) sends nothing more until it hears of a lost sample,
  and it hears only after its next periodic HEARTBEAT. Fast DDS's default period is 3 s
  (WriterTimes::heartbeat_period). Measured (`gnc-replay run` with one process per node,
  Rev 273, 5 runs each): 3 s gave 6.0 to 6.4 s and one run of 8.3 s (a stall of that kind);
  0.1 s gave 5.7 to 5.9 s in every run. The cost is one small HEARTBEAT per writer per 0.1 s
  while it has unacknowledged samples.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="gnc_replay_default_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
