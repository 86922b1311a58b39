<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Default Fast DDS profile of scoop graphs: discovery and traffic on the loopback
  interface only, over UDP, with no shared-memory transport.

  Why not ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: with it, rmw_fastrtps (Jazzy) adds
  the shared-memory transport and ignores this profile; a node killed by a signal then
  leaves its segments in /dev/shm. With the range left at SUBNET and this profile the
  effect is the same (only this machine takes part) and nothing is left behind.

  Liveness: a participant's lease is 4 s, announced every second (Fast DDS's defaults are
  20 s and 3 s), so a node that dies without saying goodbye (kill -9, a crash) drops out
  of every other node's graph within about 4 s and its clients see its servers go. Four
  announcements per lease leave room for a loaded machine (a missed lease would drop a
  live node's endpoints until its next announcement).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="scoop_loopback_udp" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>4</sec></leaseDuration>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
      <userTransports>
        <transport_id>loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
