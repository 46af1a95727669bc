"""The ground link checked from outside: every packet a flight process sends, decoded by an
independent decoder (space-packet-parser) from the shipped XTCE alone, against what
``adcs hk --json`` gives of the same records.

    python -m tools.ground_check --ticks 10000 [--json F]

flies ``adcs run`` on ``sim://`` (simulated clock) with its telemetry on a UDP link to this
program and its housekeeping in a store; commands DT and then PS through the telecommand
link on the way; then decodes every packet received (housekeeping, ADS, events,
verification reports), compares the housekeeping and ADS packets field by field with
``adcs hk --json`` (engineering values within the calibration's resolution), and prints
the counts, the decoding errors and the largest differences.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import socket
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

from flightsw.ground import packets as pk
from flightsw.ground import xtce_text

# What `adcs hk --json` rounds to (flightsw.telemetry.engineering), and the spline's error.
RESOLUTION = {
    "field_ut": 0.0005,
    "sun_current_ma": 0.00005,
    "coil_current_ma": 0.005,
    "temperature_c": 0.005 + pk.SPLINE_TOLERANCE_C,
    "q": pk.Q_SCALE / 2,
    "rate_deg_s": pk.RATE_SCALE_DEG_S / 2,
}


def decoder():
    from space_packet_parser.xtce import definitions

    return definitions.XtcePacketDefinition.from_xtce(
        io.StringIO(xtce_text()), root_container_name="ccsds_pus_tm"
    )


def decode(d, packet: bytes) -> dict:
    """One packet's parameters; a packet longer or shorter than its XTCE is an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return dict(d.parse_bytes(packet).items())


def split_packets(data: bytes) -> list[bytes]:
    """A file of packets (``adcs hk --packets``) cut at their CCSDS lengths."""
    out, at = [], 0
    while at < len(data):
        n = int.from_bytes(data[at + 4 : at + 6], "big") + 7
        out.append(data[at : at + n])
        at += n
    return out


class Differences:
    """The largest difference seen per quantity, and the fields that disagree."""

    def __init__(self) -> None:
        self.largest = dict.fromkeys(RESOLUTION, 0.0)
        self.problems: list[str] = []

    def near(self, quantity: str, decoded: float, expected: float, where: str) -> None:
        d = abs(decoded - expected)
        self.largest[quantity] = max(self.largest[quantity], d)
        if d > RESOLUTION[quantity] + 1e-9:
            self.problems.append(f"{where}: {decoded} against {expected}")

    def equal(self, decoded, expected, where: str) -> None:
        if decoded != expected:
            self.problems.append(f"{where}: {decoded!r} against {expected!r}")


def compare_hk(hk: dict, j: dict, diff: Differences) -> None:
    """A decoded housekeeping packet against the record's ``adcs hk --json`` object."""
    at = f"tick {j['tick']}"
    diff.equal(hk["tick"], j["tick"], f"{at} tick")
    diff.equal(hk["obc_mode"], j["mode"], f"{at} obc_mode")
    diff.equal(hk["pic_mode"], j["pic_mode"] or "NONE", f"{at} pic_mode")
    diff.equal(hk["error"], j["error"] or 0, f"{at} error")
    diff.equal(hk["missed_deadlines"], j["validity"].get("missed_deadlines", 0), f"{at} missed")
    diff.equal(hk["overruns"], j["validity"].get("overruns", 0), f"{at} overruns")
    diff.equal(hk["bus_transactions"], j["bus"].get("transactions", 0), f"{at} bus")
    if not math.isclose(hk["lateness"], j["lateness"], rel_tol=1e-6, abs_tol=1e-7):
        diff.problems.append(f"{at} lateness: {hk['lateness']} against {j['lateness']}")
    diff.equal(bool(hk["samples_valid"]), j["samples"] is not None, f"{at} samples_valid")
    if j["samples"] is None:
        return
    e = j["engineering"]
    for i, axis in enumerate("xyz"):
        diff.near("field_ut", hk[f"field_scb_{axis}"], e["field_body_ut"][i], f"{at} B{axis}")
        diff.near(
            "coil_current_ma", hk[f"coil_current_{axis}"], e["coil_current_ma"][i], f"{at} I{axis}"
        )
    for i in range(6):
        n = i + 1
        diff.near("sun_current_ma", hk[f"sun_current_{n}"], e["sun_current_ma"][i], f"{at} sun{n}")
        t = hk[f"temperature_{n}"]
        if e["temperature_c"][i] is None:  # no thermistor answers: off the curve's range
            if -60 < t < 100:
                diff.problems.append(f"{at} T{n}: {t} where hk --json has none")
        else:
            diff.near("temperature_c", t, e["temperature_c"][i], f"{at} T{n}")


def compare_ads(ads: dict, j: dict, diff: Differences) -> None:
    """A decoded ADS packet against the record's ``adcs hk --json`` object."""
    at, v = f"tick {j['tick']}", j["validity"]
    diff.equal(ads["ads_tick"], j["tick"], f"{at} ads_tick")
    diff.equal(ads["attitude_valid"], j["q"] is not None, f"{at} attitude_valid")
    if j["q"] is not None:
        for i in range(4):
            diff.near("q", ads[f"q{i + 1}"], j["q"][i], f"{at} q{i + 1}")
    if j["w"] is not None:
        for i, axis in enumerate("xyz"):
            w = math.degrees(j["w"][i])
            diff.near("rate_deg_s", ads[f"rate_{axis}"], w, f"{at} w{axis}")
    diff.equal(ads["source"], v.get("source", "none"), f"{at} source")
    diff.equal(ads["operation"], v.get("operation", "primary"), f"{at} operation")
    for name, key in pk.ADS_FLAGS:
        diff.equal(ads[name], bool(v.get(key)), f"{at} {name}")
    if not math.isclose(ads["albedo_scale"], v.get("albedo_scale", 1.0), abs_tol=1e-6):
        diff.problems.append(f"{at} albedo_scale: {ads['albedo_scale']}")


def compare_packets(d, packets: list[bytes], records: list[dict]) -> tuple[dict, Differences]:
    """Decode every packet; compare housekeeping and ADS packets with the records (by
    tick). Returns the packets decoded per container and the differences."""
    by_tick = {j["tick"]: j for j in records}
    kinds: dict[str, int] = {}
    diff = Differences()
    errors = 0
    for packet in packets:
        try:
            values = decode(d, packet)
        except Exception as exc:
            errors += 1
            diff.problems.append(f"decoding error: {type(exc).__name__}: {exc}")
            continue
        apid = values["ccsds_apid"]
        if apid == pk.APID_HK:
            kind = "hk"
            compare_hk(values, by_tick[values["tick"]], diff)
        elif apid == pk.APID_ADS:
            kind = "ads"
            compare_ads(values, by_tick[values["ads_tick"]], diff)
        elif apid == pk.APID_EVENT:
            kind = f"event {values['event_id']}"
        else:
            kind = "verification " + ("failure" if "tc_failure_code" in values else "success")
        kinds[kind] = kinds.get(kind, 0) + 1
    kinds["decoding errors"] = errors
    return kinds, diff


def fly(ticks: int, workdir: Path) -> tuple[list[bytes], list[dict], dict]:
    """``adcs run`` on sim:// for ``ticks`` simulated seconds with its telemetry to a UDP
    socket here and two mode commands on its telecommand link; the packets received and
    ``adcs hk --json`` of its store."""
    from flightsw.app import FlightProcess, RunOptions
    from flightsw.ground.service import telecommand

    ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ground.bind(("127.0.0.1", 0))
    ground.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    ground.settimeout(0.5)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        tc_port = s.getsockname()[1]
    received: list[bytes] = []
    stop = threading.Event()

    def receive() -> None:
        while not stop.is_set():
            try:
                received.append(ground.recv(65536))
            except TimeoutError:
                continue

    reader = threading.Thread(target=receive, daemon=True)
    reader.start()
    db = workdir / "hk.db"
    process = FlightProcess(
        RunOptions(
            bus="sim://",
            db=str(db),
            state_dir=str(workdir / "state"),
            simulated_clock=True,
            quiet=True,
            tm=f"udp://127.0.0.1:{ground.getsockname()[1]}",
            tc=f"udp://127.0.0.1:{tc_port}",
        )
    )
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    commands = {ticks // 5: ("DT", 1), ticks // 2: ("PS", 2)}
    from flightsw.scheduler import Tick

    try:
        for k in range(ticks):
            if k in commands:
                mode, seq = commands[k]
                sender.sendto(telecommand("mode", {"mode": mode}, seq), ("127.0.0.1", tc_port))
                deadline = time.monotonic() + 5
                while process.ground.counts["tc_completed"] < seq and time.monotonic() < deadline:
                    time.sleep(0.01)
            process.clock.sleep_until(float(k))
            process.tick(Tick(k, float(k), process.clock.now()))
    finally:
        process.close()  # flushes the telemetry queue
        sender.close()
    health = process.health()["ground"]
    time.sleep(1.0)
    stop.set()
    reader.join()
    from flightsw.hkstore import HousekeepingReader
    from flightsw.telemetry import engineering

    rows = HousekeepingReader(db).query(limit=ticks + 10)
    records = [r.to_json() | {"engineering": engineering(r.samples)} for r in rows]
    return received, records, health


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.ground_check", description=__doc__)
    ap.add_argument("--ticks", type=int, default=10_000, help="simulated seconds to fly")
    ap.add_argument("--json", metavar="F", help="write the figures as JSON")
    args = ap.parse_args(argv)
    import logging

    logging.getLogger("adcs").setLevel(logging.ERROR)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        packets, records, health = fly(args.ticks, Path(tmp))
    kinds, diff = compare_packets(decoder(), packets, records)
    out = {
        "ticks": args.ticks,
        "records": len(records),
        "packets_sent": health["tm"]["sent"],
        "packets_received": len(packets),
        "packets_dropped_by_the_queue": health["tm"]["dropped"],
        "decoded": kinds,
        "telecommands": {k: v for k, v in health.items() if k.startswith("tc_")},
        "disagreeing_fields": len(diff.problems),
        "first_disagreements": diff.problems[:5],
        "largest_difference": {k: float(f"{v:.3g}") for k, v in diff.largest.items()},
        "resolution": RESOLUTION,
        "wall_s": round(time.perf_counter() - started, 1),
    }
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0 if not diff.problems and kinds["decoding errors"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
