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
  initialAnnouncements: a participant announces itself count times, period [s] apart, when it
  is created, then every 3 s (Fast DDS's leaseDuration_announcementperiod); a participant that
  missed them finds it only at the next periodic one. Fast DDS's default is 5 times 0.1 s.
  source: measured here: the graph's processes create their participants up to about 1.5 s
  apart (imports on 2 cores), and one pair then matched 2-3 s late (quad_bringup --duration 1,
  plant_sim's 'step 0 now' line: 1.9-3.1 s of waiting in 4 of 6 runs); 30 times 0.1 s covers
  the first 3 s, until the periodic announcement.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="quad_bsmc_default_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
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
