<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile every bbh node loads (FASTRTPS_DEFAULT_PROFILES_FILE, set by
  bbh_tools.node_support.use_dds_profile() and bbh_tools.graph.node_environment()).

  Only the default DataWriter times are changed (NACK suppression, heartbeat period).  No participant or transport
  setting is made here: rmw_fastrtps still applies ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  (loopback only, also inside `unshare -n`), and the ROS QoS of each topic
  (reliable, keep-last, depth) still comes from the node.

  nackSupressionDuration: after a reliable writer sends a sample to a reader, it
  starts a per-reader "NACK suppression" timer on the Fast DDS event thread
  (dds.ev).  With the default of 0 s the timer fires at once, so every publish to
  every matched reader wakes that thread: about 2400 wake-ups per second in
  bbh_hw and bbh_controller at 0.7 kHz (counted from /proc/<pid>/task/*/status),
  each one preempting the node's executor thread on the critical path.  With
  10 ms, a timer that is still pending is not re-armed, so there is at most one
  wake-up per reader per 10 ms (dds.ev: hw 2429 -> 984, controller 2316 -> 612,
  sim 1790 -> 625 per second).  The cost: a NACK for a lost sample is answered up
  to 10 ms later.  Over shared memory on loopback no sample was lost in the
  lock-step runs, and the recorder's 10000-deep reliable queues cover 10 ms many
  times over.

  heartbeatPeriod: 100 ms instead of Fast DDS's 3 s.  A reliable reader
  acknowledges on a heartbeat, so a writer that waits for every reader's
  acknowledgement before exiting (the simulator's and the player's
  wait_for_all_acked) waited 1.6-2.9 s for it; with 100 ms, 0.05-0.06 s
  (test_player.py's runs).  Bench graph, 3 alternating pairs at a slow hour:
  real-time factor 0.66 / 0.72 / 0.80 with 3 s against 0.70 / 0.78 / 0.75 with
  100 ms (noise), each whole run 1-2 s shorter.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="bbh_default_data_writer" is_default_profile="true">
      <times>
        <nackSupressionDuration>
          <sec>0</sec>
          <nanosec>10000000</nanosec>
        </nackSupressionDuration>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
