"""Bind and target options (issue 12): parsing, the non-loopback refusal, pass-through to split and fleet.

No traffic is sent anywhere: the parsers and checks are pure (an IPv4 literal is never looked up) and
the port probe binds loopback only.
"""
import argparse
import socket

import pytest

from autopilot.shell.link_options import (check_bind, insecure_host, is_loopback, link_argv, parse_bind,
                                          parse_target, probe_ports, vehicle_ports)


@pytest.mark.parametrize("text, want", [
    ("127.0.0.1:14550", ("127.0.0.1", 14550)),
    (" 127.0.0.2:1 ", ("127.0.0.2", 1)),
    ("10.0.0.7:65535", ("10.0.0.7", 65535)),
    ("localhost:14540", ("127.0.0.1", 14540)),
])
def test_target_parsed(text, want):
    assert parse_target(text, "--gcs-target") == want


@pytest.mark.parametrize("text", ["", "127.0.0.1", "127.0.0.1:", ":14550", "127.0.0.1:0", "127.0.0.1:65536",
                                  "127.0.0.1:-5", "127.0.0.1:14x", "1.2.3:14550", "999.1.1.1:14550",
                                  "bad host:14550", "127.0.0.1:14550:1", "udp://127.0.0.1:14550"])
def test_malformed_target_is_one_line(text):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        parse_target(text, "--api-target")
    msg = str(e.value)
    assert "--api-target" in msg and "\n" not in msg


def test_bind_parsed():
    assert parse_bind("127.0.0.1") == "127.0.0.1"
    assert parse_bind("0.0.0.0") == "0.0.0.0"
    with pytest.raises(argparse.ArgumentTypeError, match="--bind"):
        parse_bind("300.1.1.1")


def test_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("127.3.2.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2") and not is_loopback("nonsense")


def ns(**kw):
    return argparse.Namespace(**kw)


def test_non_loopback_bind_refused_without_key_or_insecure():
    assert check_bind(ns(bind="127.0.0.1", insecure=False)) is None
    err = check_bind(ns(bind="0.0.0.0", insecure=False))
    assert err and "0.0.0.0" in err and "--insecure" in err and "\n" not in err
    assert check_bind(ns(bind="0.0.0.0", insecure=True)) is None
    # a key counts when some link signs with it
    assert check_bind(ns(bind="0.0.0.0", insecure=False, signing_key="key.hex", signing="gcs=required")) is None
    assert check_bind(ns(bind="0.0.0.0", insecure=False, signing_passphrase="pw", signing="api=sign_only")) is None
    assert check_bind(ns(bind="0.0.0.0", insecure=False, signing_key=None, signing_passphrase=None))
    # a key with every link's policy off signs nothing: still refused
    assert check_bind(ns(bind="0.0.0.0", insecure=False, signing_passphrase="pw", signing=""))
    assert check_bind(ns(bind="0.0.0.0", insecure=False, signing_key="k", signing="gcs=off,api=off"))


def test_insecure_warning_host():
    assert insecure_host(ns(bind="127.0.0.1", insecure=True)) is None
    assert insecure_host(ns(bind="0.0.0.0", insecure=True)) == "0.0.0.0"
    assert insecure_host(ns(bind="0.0.0.0", insecure=True, signing_key="k", signing="gcs=required")) is None
    assert insecure_host(ns(bind="0.0.0.0", insecure=True, signing_key="k")) == "0.0.0.0"


def test_cli_parses_and_refuses_in_one_line(capsys):
    from sitl.__main__ import build_parser, main
    a = build_parser().parse_args(["--gcs-target", "127.0.0.1:15000", "--api-target", "127.0.0.1:15001"])
    assert (a.bind, a.insecure, a.gcs_target, a.api_target) == ("127.0.0.1", False, ("127.0.0.1", 15000),
                                                                 ("127.0.0.1", 15001))
    d = build_parser().parse_args([])
    assert (d.bind, d.gcs_target, d.api_target) == ("127.0.0.1", None, None)
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["--gcs-target", "nope"])
    assert e.value.code == 2
    err = [l for l in capsys.readouterr().err.splitlines() if l.strip()]
    assert len(err) == 1 and "--gcs-target" in err[0]
    assert main(["--bind", "0.0.0.0", "--quiet"]) == 2
    err = [l for l in capsys.readouterr().err.splitlines() if l.strip()]
    assert len(err) == 1 and "non-loopback" in err[0]


def test_autopilot_cli_one_line(capsys):
    from autopilot.__main__ import build_parser, main
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--api-target", "127.0.0.1:0"])
    err = [l for l in capsys.readouterr().err.splitlines() if l.strip()]
    assert len(err) == 1 and "--api-target" in err[0]
    assert main(["--bind", "0.0.0.0", "--quiet"]) == 2


def test_probe_names_the_taken_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.bind(("127.0.0.1", 0))
        port = held.getsockname()[1]
        assert probe_ports("127.0.0.1", [("UDP", port, "GCS link")]) == f"UDP port {port} (GCS link) already in use"
    assert probe_ports("127.0.0.1", [("UDP", port, "GCS link")]) is None
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        held.listen(1)
        port = held.getsockname()[1]
        assert "TCP port" in probe_ports("127.0.0.1", [("TCP", port, "simulator link")])
    assert vehicle_ports(3) == [("UDP", 18573, "GCS link"), ("UDP", 14583, "API link")]
    assert vehicle_ports(3, sim_only=True) == [("TCP", 4563, "simulator link")]


def test_split_passes_link_options_to_the_flight_stack():
    from sitl.split import build_parser, commands
    a = build_parser().parse_args(["--instance", "4", "--gcs-target", "127.0.0.1:15550", "--api-target",
                                   "127.0.0.1:15540", "--bind", "127.0.0.1"])
    sim, ap = commands(a)
    assert "--gcs-target" not in sim and "--api-target" not in sim
    assert ap[ap.index("--gcs-target") + 1] == "127.0.0.1:15550"
    assert ap[ap.index("--api-target") + 1] == "127.0.0.1:15540"
    assert "--bind" not in ap                               # the default is not repeated
    assert link_argv(ns(bind="0.0.0.0", insecure=True, gcs_target=None, api_target=None)) == \
        ["--bind", "0.0.0.0", "--insecure"]


def test_fleet_shifts_the_api_target_per_vehicle(tmp_path):
    from sitl.__main__ import build_parser
    from sitl.fleet import vehicle_argvs
    argv = ["--count", "3", "--instance", "5", "--no-zenoh", "--gcs-target", "127.0.0.1:15550",
            "--api-target=127.0.0.1:15540", "--bind", "127.0.0.1"]
    a = build_parser().parse_args(argv)
    out = vehicle_argvs(a, argv, str(tmp_path))
    for k, v in enumerate(out):
        assert v.count("--api-target") == 1 and v[v.index("--api-target") + 1] == f"127.0.0.1:{15540 + k}"
        assert v[v.index("--gcs-target") + 1] == "127.0.0.1:15550"
        assert v[v.index("--bind") + 1] == "127.0.0.1"
        build_parser().parse_args(v)                        # each vehicle's argv is valid


def test_zenoh_port_in_use_is_named():
    pytest.importorskip("zenoh")
    from autopilot.shell.bus import BusPortInUseError, default_endpoint, open_session
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            held.bind(("127.0.0.1", 7447 + 93))
        except OSError:
            pytest.skip("zenoh port of instance 93 taken")
        held.listen(1)
        with pytest.raises(BusPortInUseError) as e:
            open_session(93)
    assert str(e.value) == f"zenoh port {default_endpoint(93)} already in use"
