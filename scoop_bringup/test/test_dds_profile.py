"""The Fast DDS profile of a graph split across computers: what it lets through, what it refuses."""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import pytest

from scoop_bringup.dds_profile import (
    DEFAULT_MAX_PARTICIPANTS,
    MAX_PARTICIPANTS,
    main,
    peer_list,
    peers_profile,
    unicast_address,
    write_profile,
)
from scoop_bringup.errors import BringupError

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


def parse(xml: str) -> ET.Element:
    return ET.fromstring(xml.split("\n", 1)[1])  # after the <?xml ?> declaration


def addresses(root: ET.Element, path: str) -> list[str]:
    return [a.text for a in root.findall(path + "/p:locator/p:udpv4/p:address", NS)]


def test_profile_is_unicast_udp_on_the_interface_to_this_host_and_the_peers():
    root = parse(peers_profile("10.0.0.1", ["10.0.0.2", "10.0.0.3"]))
    participant = root.find("p:participant", NS)
    assert participant.get("is_default_profile") == "true"  # rmw_fastrtps takes the default profile
    rtps = participant.find("p:rtps", NS)
    # Only the one UDPv4 transport: builtin transports (shared memory among them) are off.
    assert rtps.find("p:useBuiltinTransports", NS).text == "false"
    used = [t.text for t in rtps.findall("p:userTransports/p:transport_id", NS)]
    descriptors = root.findall("p:transport_descriptors/p:transport_descriptor", NS)
    assert [d.find("p:transport_id", NS).text for d in descriptors] == used and len(used) == 1
    descriptor = descriptors[0]
    assert descriptor.find("p:type", NS).text == "UDPv4"
    assert [a.text for a in descriptor.findall("p:interfaceWhiteList/p:address", NS)] == ["10.0.0.1"]
    # Initial peers: this host first (its own participants find each other), then the peers.
    assert addresses(rtps, "p:builtin/p:initialPeersList") == ["10.0.0.1", "10.0.0.2", "10.0.0.3"]
    # A discovery unicast locator of its own replaces Fast DDS's defaults, multicast among them.
    assert addresses(rtps, "p:builtin/p:metatrafficUnicastLocatorList") == ["10.0.0.1"]
    assert rtps.find("p:builtin/p:metatrafficMulticastLocatorList", NS) is None
    assert not [e for e in root.iter() if e.tag.endswith("ulticastLocatorList") and "Unicast" not in e.tag]
    assert not [e.text for e in root.iter() if (e.text or "").startswith("239.")]
    assert int(descriptor.find("p:maxInitialPeersRange", NS).text) == DEFAULT_MAX_PARTICIPANTS


def test_no_port_is_pinned_so_each_participant_takes_its_own():
    root = parse(peers_profile("192.168.5.20", ["192.168.5.21"], max_participants=7))
    assert not [e for e in root.iter() if e.tag.endswith("}port")]
    descriptor = root.find("p:transport_descriptors/p:transport_descriptor", NS)
    assert descriptor.find("p:maxInitialPeersRange", NS).text == "7"


def test_liveness_is_that_of_the_loopback_profile():
    """A node that dies on one computer leaves the other's graph as fast as on one computer."""
    loopback = ET.parse(CONFIG / "fastdds_loopback.xml").getroot()
    peers = parse(peers_profile("10.0.0.1", ["10.0.0.2"]))
    path = "p:participant/p:rtps/p:builtin/p:discovery_config/p:{}/p:sec"
    for tag in ("leaseDuration", "leaseAnnouncement"):
        assert peers.find(path.format(tag), NS).text == loopback.find(path.format(tag), NS).text


def test_own_address_among_the_peers_and_repeated_peers_are_listed_once():
    root = parse(peers_profile("10.0.0.1", ["10.0.0.2", "10.0.0.1", "10.0.0.2"]))
    assert addresses(root, "p:participant/p:rtps/p:builtin/p:initialPeersList") == ["10.0.0.1", "10.0.0.2"]
    assert peer_list(" 10.0.0.3, 10.0.0.2,10.0.0.3 ,") == ["10.0.0.3", "10.0.0.2"]


@pytest.mark.parametrize(
    "interface, peers, kwargs, message",
    [
        ("127.0.0.1", ["10.0.0.2"], {}, "loopback"),
        ("10.0.0.1", ["127.0.0.1"], {}, "loopback"),
        ("0.0.0.0", ["10.0.0.2"], {}, "unspecified"),
        ("10.0.0.1", ["239.255.0.1"], {}, "multicast"),
        ("10.0.0.1", ["255.255.255.255"], {}, "broadcast"),
        ("arm-pc", ["10.0.0.2"], {}, "not an IPv4 address"),
        ("10.0.0.1", ["10.0.0.300"], {}, "not an IPv4 address"),
        ("10.0.0.1", [], {}, "at least one peer"),
        ("10.0.0.1", ["10.0.0.2"], {"max_participants": 0}, "outside"),
        ("10.0.0.1", ["10.0.0.2"], {"max_participants": MAX_PARTICIPANTS + 1}, "outside"),
        ("10.0.0.1", ["10.0.0.2"], {"max_participants": 2.5}, "whole number"),
        ("10.0.0.1", ["10.0.0.2"], {"lease_s": 1, "announce_s": 1}, "period < lease"),
    ],
)
def test_bad_arguments_are_refused_with_the_reason(interface, peers, kwargs, message):
    with pytest.raises(BringupError, match=message):
        peers_profile(interface, peers, **kwargs)


def test_unicast_address_normalises():
    assert unicast_address(" 10.0.0.7 ") == "10.0.0.7"
    with pytest.raises(BringupError, match="--peers needs at least one"):
        peer_list(" , ")


def test_cli_writes_or_prints_the_profile(tmp_path, capsys):
    path = tmp_path / "arm.xml"
    assert main(["--interface", "10.0.0.1", "--peers", "10.0.0.2", "-o", str(path)]) == 0
    assert path.read_text() == peers_profile("10.0.0.1", ["10.0.0.2"])
    assert main(["--interface", "10.0.0.2", "--peers", "10.0.0.1", "--max-participants", "40"]) == 0
    assert capsys.readouterr().out.endswith(peers_profile("10.0.0.2", ["10.0.0.1"], 40))
    with pytest.raises(SystemExit) as exc:
        main(["--interface", "127.0.0.1", "--peers", "10.0.0.2"])
    assert exc.value.code == 2 and "loopback" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--interface", "10.0.0.1"])  # --peers is required
    assert main(["--interface", "10.0.0.1", "--peers", "10.0.0.2", "-o", str(tmp_path / "no" / "x.xml")]) == 2


def test_write_profile_to_a_temporary_file():
    xml = peers_profile("10.0.0.1", ["10.0.0.2"])
    path = pathlib.Path(write_profile(xml))
    try:
        assert path.read_text() == xml and path.name.startswith("scoop_fastdds_peers_")
    finally:
        path.unlink()
