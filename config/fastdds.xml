<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the package's processes (quad_sim.graph and quad_sim.ros_common set
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the user set it).
  heartbeatPeriod [s]: a reliable writer announces what it has this often, and only then does
  a reader ask again for a sample it missed. Fast DDS's default is 3 s. source: measured here:
  on a loaded 2-core machine a shared-memory port overflowed, the recorder's /disturbance and
  /rotor_speeds ran up to 350 steps behind, and a plant that stopped within its 5 s flush left
  254 of 1000 disturbance messages unsent; 0.1 s makes a missed sample come again within a
  tenth of a second for ten heartbeats per second per writer.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="quad_bsmc_default_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
