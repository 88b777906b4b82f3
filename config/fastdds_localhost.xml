<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile that keeps DDS on this machine: UDP only on the loopback interface
  (127.0.0.1) plus shared memory; Fast DDS's built-in transports (UDP on every interface,
  bound to 0.0.0.0) are off.  Point the environment at it before starting any node:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds_localhost.xml   # Fast DDS 2.x (Jazzy)
    export FASTDDS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds_localhost.xml    # Fast DDS 3.x
  Every process that should talk to the nodes needs it too (they meet on loopback only).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="flexride_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm</transport_id>
          <transport_id>udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
