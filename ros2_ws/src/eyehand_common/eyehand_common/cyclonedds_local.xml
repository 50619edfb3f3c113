<?xml version="1.0" encoding="UTF-8"?>
<!-- eyehand's default Cyclone DDS configuration for a graph on one machine:
     loopback only, unicast discovery (loopback carries no multicast on many
     hosts). Replaced by your own CYCLONEDDS_URI, or disabled with
     EYEHAND_DDS_LOCAL=0 (Cyclone's defaults, for graphs across hosts). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <!-- loopback carries 64 kB datagrams: an image goes in a few fragments, not hundreds -->
      <MaxMessageSize>65500B</MaxMessageSize>
      <FragmentSize>62000B</FragmentSize>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
    <Internal>
      <SocketReceiveBufferSize min="default" max="8MB"/>
      <!-- let a reliable writer keep several images unacknowledged before it throttles -->
      <Watermarks>
        <WhcHigh>8MB</WhcHigh>
      </Watermarks>
    </Internal>
  </Domain>
</CycloneDDS>
