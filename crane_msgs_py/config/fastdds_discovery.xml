<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default participant profile of the crane suite: discovery only, nothing else.
  scripts/_env.sh and test/conftest.py point FASTRTPS_DEFAULT_PROFILES_FILE here unless it
  is already set; for `ros2 run`, export it yourself (docs/decisions.md, "Discovery").

  Why: when several processes start together, a participant often missed the others'
  first announcements and found them only at their next periodic one, 3 s later (measured:
  of three nodes started at once, the first was seen after 0.7-0.9 s, the others after
  3.5-3.9 s). Twenty announcements 100 ms apart instead of Fast DDS's five cover a start-up
  of 2 s; the period after them stays 3 s. Locators, transports and the discovery range
  (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, set by the same files) are left to rmw.
-->
<profiles xmlns="http://www.eprosima.com">
  <participant profile_name="crane_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
