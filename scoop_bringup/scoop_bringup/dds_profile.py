"""Fast DDS profiles for a graph split across computers: unicast UDP to known peers, no multicast.

The default profile of a graph (``config/fastdds_loopback.xml``) keeps every participant on
127.0.0.1, so nodes on a second computer never see it. :func:`peers_profile` writes the profile
of one host of a split graph (the arm PC, the perception PC): every participant

- sends and listens on UDP over one local interface address only (the transport's
  ``interfaceWhiteList``; Fast DDS 2.14 also reads the newer ``interfaces/allowlist``, 2.x
  before 2.14 only this one), with no shared-memory transport (builtin transports off);
- listens for discovery on a unicast locator of that address only: a user-defined
  ``metatrafficUnicastLocatorList`` replaces Fast DDS's default discovery locators, the
  multicast group 239.255.0.1 among them, so no multicast is sent or joined;
- announces itself to the initial peers: this host's address and every peer's, each at the
  discovery ports of participant ids 0 .. ``max_participants - 1`` (``maxInitialPeersRange``).

Why ``max_participants`` matters: Fast DDS gives the participants of one host and domain the
discovery port ``7410 + 250 * domain + 2 * id``, ``id`` counting up from 0 as ports are taken
(one participant per node process, one per CLI). A participant only announces itself to the
ports of its initial peers, so a participant whose id is past the range is still found by the
ones inside it, but two past it never find each other. A host of a split graph runs up to
about ten of our participants; the default range of 32 leaves room for the vendor stacks
started with the same profile (the UR driver's processes, realsense-ros) and an operator's
tools. Fast DDS itself sends to 4 ports per peer when nothing is said: measured with two
network namespaces of 12 participants each, 16 of the 24 then saw only 9 nodes, while with
32 every one saw all 24. Ids above 119 would leave the domain's 250 ports.

Liveness is that of the loopback profile (a 4 s lease announced every second), so a node
that dies on one computer leaves the other's graph within about 4 s.

Pure module: XML text from arguments, no rclpy.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence

from scoop_bringup.errors import BringupError

PROFILES_NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"
TRANSPORT_ID = "scoop_peers_udp"
PROFILE_NAME = "scoop_peers_udp"
DEFAULT_MAX_PARTICIPANTS = 32
MAX_PARTICIPANTS = 120  # participant ids 0..119 keep 7410 + 250 d + 2 id inside the domain's ports
LEASE_S = 4  # s: as fastdds_loopback.xml
ANNOUNCE_S = 1  # s


def unicast_address(text: str, what: str = "address") -> str:
    """``text`` as a dotted IPv4 unicast address; BringupError (with the reason) if it is not one.

    Loopback (127.x: it would keep the graph on one computer), multicast, broadcast and
    0.0.0.0 are refused.
    """
    try:
        address = ipaddress.IPv4Address(text.strip())
    except ValueError:
        raise BringupError(f"{what} {text!r} is not an IPv4 address (like 10.0.0.2)") from None
    reasons = {
        "loopback": address.is_loopback,
        "multicast": address.is_multicast,
        "unspecified": address.is_unspecified,
        "broadcast": address == ipaddress.IPv4Address("255.255.255.255"),
    }
    bad = [name for name, hit in reasons.items() if hit]
    if bad:
        raise BringupError(
            f"{what} {address} is a {bad[0]} address; give this computer's address on the network "
            "that joins the hosts (like 10.0.0.1)"
        )
    return str(address)


def peer_list(text: str) -> list[str]:
    """``--peers 10.0.0.2,10.0.0.3``: the addresses, in order, each once; BringupError if one is bad."""
    items = [t for t in (s.strip() for s in text.split(",")) if t]
    if not items:
        raise BringupError("--peers needs at least one address (comma-separated, like 10.0.0.2,10.0.0.3)")
    out: list[str] = []
    for item in items:
        address = unicast_address(item, "peer")
        if address not in out:
            out.append(address)
    return out


def peers_profile(
    interface: str,
    peers: Sequence[str],
    max_participants: int = DEFAULT_MAX_PARTICIPANTS,
    lease_s: int = LEASE_S,
    announce_s: int = ANNOUNCE_S,
) -> str:
    """The Fast DDS XML profile of one host of a split graph (see the module docstring).

    ``interface``: this computer's IPv4 address on the network that joins the hosts.
    ``peers``: the other hosts' addresses (this one's may be among them; it is an initial peer
    anyway, so the participants of this host find each other). ``max_participants``:
    participants per host that must find each other, 1..MAX_PARTICIPANTS. ``lease_s`` /
    ``announce_s``: participant lease and announcement period, whole seconds, lease > period.
    Returns the XML text; BringupError on a bad argument.
    """
    local = unicast_address(interface, "interface")
    remote = [unicast_address(p, "peer") for p in peers]
    if not remote:
        raise BringupError("a split graph needs at least one peer address (the other computer's)")
    if isinstance(max_participants, bool) or not isinstance(max_participants, int):
        raise BringupError(f"max_participants must be a whole number, not {max_participants!r}")
    if not 1 <= max_participants <= MAX_PARTICIPANTS:
        raise BringupError(f"max_participants {max_participants} is outside [1, {MAX_PARTICIPANTS}]")
    if not (isinstance(lease_s, int) and isinstance(announce_s, int) and 0 < announce_s < lease_s):
        raise BringupError(
            f"lease {lease_s!r} s and announcement period {announce_s!r} s must be whole seconds, 0 < period < lease"
        )
    initial = [local, *(a for a in dict.fromkeys(remote) if a != local)]

    ET.register_namespace("", PROFILES_NS)
    root = ET.Element(f"{{{PROFILES_NS}}}profiles")

    def sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
        element = ET.SubElement(parent, f"{{{PROFILES_NS}}}{tag}", attrib)
        if text is not None:
            element.text = text
        return element

    def udp_locator(parent: ET.Element, address: str) -> None:
        sub(sub(sub(parent, "locator"), "udpv4"), "address", address)

    descriptor = sub(sub(root, "transport_descriptors"), "transport_descriptor")
    sub(descriptor, "transport_id", TRANSPORT_ID)
    sub(descriptor, "type", "UDPv4")
    sub(descriptor, "maxInitialPeersRange", str(max_participants))
    sub(sub(descriptor, "interfaceWhiteList"), "address", local)

    participant = sub(root, "participant", profile_name=PROFILE_NAME, is_default_profile="true")
    rtps = sub(participant, "rtps")
    builtin = sub(rtps, "builtin")
    discovery = sub(builtin, "discovery_config")
    sub(sub(discovery, "leaseDuration"), "sec", str(lease_s))
    sub(sub(discovery, "leaseAnnouncement"), "sec", str(announce_s))
    peers_list = sub(builtin, "initialPeersList")
    for address in initial:
        udp_locator(peers_list, address)
    udp_locator(sub(builtin, "metatrafficUnicastLocatorList"), local)  # port 0: Fast DDS's, per id
    sub(sub(rtps, "userTransports"), "transport_id", TRANSPORT_ID)
    sub(rtps, "useBuiltinTransports", "false")

    ET.indent(root, space="  ")
    header = (
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        f"<!-- scoop graph host {local}: unicast UDP on {local} only, to initial peers "
        f"{', '.join(initial)} (participant ids 0..{max_participants - 1}); no multicast, no SHM. "
        "Written by scoop_bringup.dds_profile. -->\n"
    )
    return header + ET.tostring(root, encoding="unicode") + "\n"


def write_profile(xml: str, path: str | os.PathLike | None = None) -> str:
    """Write a profile to ``path`` (None: a new file in the temporary folder); returns its path."""
    if path is None:
        fd, name = tempfile.mkstemp(prefix="scoop_fastdds_peers_", suffix=".xml")
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        return name
    try:
        with open(path, "w") as f:
            f.write(xml)
    except OSError as exc:
        raise BringupError(f"cannot write the Fast DDS profile to {path}: {exc.strerror}") from exc
    return os.fspath(path)


# -- command-line options shared by scoop_launch, scoop_mission and scoop_dds_profile ----------------
def _argparse_type(func, name: str):
    def parse(text: str):
        try:
            return func(text)
        except BringupError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name
    return parse


def _max_participants(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise BringupError(f"{text!r} is not a whole number") from None
    if not 1 <= value <= MAX_PARTICIPANTS:
        raise BringupError(f"{value} is outside [1, {MAX_PARTICIPANTS}]")
    return value


def add_network_arguments(parser: argparse.ArgumentParser, required: bool = False) -> None:
    """``--interface ADDR --peers ADDR,... [--max-participants N]``: the host's part of a split graph."""
    group = parser.add_argument_group(
        "graph across computers",
        "with --interface and --peers the nodes talk over unicast UDP on that address to the peers "
        "(a generated Fast DDS profile, no multicast) instead of the loopback-only profile",
    )
    group.add_argument(
        "--interface",
        type=_argparse_type(lambda t: unicast_address(t, "interface"), "IPv4 address"),
        required=required,
        default=None,
        metavar="ADDR",
        help="this computer's IPv4 address on the network joining the hosts (e.g. 10.0.0.1)",
    )
    group.add_argument(
        "--peers",
        type=_argparse_type(peer_list, "address list"),
        required=required,
        default=None,
        metavar="ADDR,...",
        help="the other computers' IPv4 addresses, comma-separated (e.g. 10.0.0.2)",
    )
    group.add_argument(
        "--max-participants",
        type=_argparse_type(_max_participants, "whole number"),
        default=DEFAULT_MAX_PARTICIPANTS,
        metavar="N",
        help=f"DDS participants (node processes) per host that find each other, 1..{MAX_PARTICIPANTS} "
        f"(default {DEFAULT_MAX_PARTICIPANTS})",
    )


def profile_from_args(args: argparse.Namespace) -> str | None:
    """The profile XML the network options ask for; None without them. BringupError if only one is given."""
    interface, peers = getattr(args, "interface", None), getattr(args, "peers", None)
    if interface is None and peers is None:
        return None
    if interface is None or peers is None:
        raise BringupError("--interface and --peers go together: this computer's address and the others'")
    return peers_profile(interface, peers, args.max_participants)


def main(argv: list[str] | None = None) -> int:
    """``scoop_dds_profile --interface ADDR --peers ADDR,... [-o FILE]``: print or write a profile.

    For the processes that ``scoop_launch --interface/--peers`` does not start (the vendor
    stacks, ros2 tools): ``export FASTRTPS_DEFAULT_PROFILES_FILE=FILE`` before starting them.
    """
    import sys

    parser = argparse.ArgumentParser(
        prog="scoop_dds_profile",
        description="Write the Fast DDS profile of one host of a graph split across computers "
        "(unicast UDP on --interface to --peers, no multicast, no shared memory).",
    )
    add_network_arguments(parser, required=True)
    parser.add_argument("-o", "--output", default=None, help="file to write (default: print it)")
    args = parser.parse_args(argv)
    try:
        xml = profile_from_args(args)
        assert xml is not None
        if args.output is None:
            sys.stdout.write(xml)
        else:
            print(f"[dds] wrote {write_profile(xml, args.output)}")
    except BringupError as exc:
        print(f"scoop_dds_profile: {exc}", file=sys.stderr)
        return 2
    return 0
