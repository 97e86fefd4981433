"""CAN tools: the rate plan's bus load, log decoding and a live decoded dump.

  learig can budget [--json]        worst-case load of the DBC's plan (CAN FD and classic)
  learig can decode FILE [--json]   decode a CAN log (.asc, .blf, .log, ...) into signals
  learig can dump [--bus SPEC]      live frames from a bus, decoded

``budget`` exits 1 when the CAN FD plan is above the 50 % design limit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from learig.drivers.budget import LOAD_LIMIT_PCT, BusLoad, classic_load, fd_load
from learig.drivers.bus import BusMonitor, open_bus
from learig.drivers.database import load_database
from learig.drivers.logdecode import FrameDecoder, decode_messages, read_log, write_decoded


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``budget``, ``decode`` and ``dump`` sub-commands."""
    sub = parser.add_subparsers(dest="can_command", metavar="TOOL")
    sub.required = True
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--dbc", help="DBC file (default: the shipped learig_rig.dbc)")
    common.add_argument("--json", action="store_true", help="machine-readable output")

    b = sub.add_parser("budget", parents=[common], help="worst-case bus load of the rate plan")
    b.add_argument("--nominal-bitrate", type=int, help="arbitration bit rate, bit/s "
                   "(default: the DBC's Baudrate)")
    b.add_argument("--data-bitrate", type=int, help="CAN FD data bit rate, bit/s "
                   "(default: the DBC's BaudrateCANFD)")
    b.add_argument("--classic-bitrate", type=int, help="classic CAN bit rate for the "
                   "comparison, bit/s (default: the nominal bit rate)")
    b.set_defaults(_can=_budget)

    d = sub.add_parser("decode", parents=[common], help="decode a CAN log file into signals")
    d.add_argument("file", help="log file: .asc, .blf, .log (candump -l), .csv, .trc, .mf4")
    d.add_argument("--message", action="append", help="only this message (repeatable)")
    d.set_defaults(_can=_decode)

    m = sub.add_parser("dump", parents=[common], help="live decoded frames from a bus")
    m.add_argument("--bus", help="virtual[:CH], socketcan:IFACE or udp_multicast[:GROUP] "
                   "(default: python-can's configuration, else virtual)")
    m.add_argument("--message", action="append", help="only this message (repeatable)")
    m.add_argument("--count", type=int, help="stop after this many frames")
    m.add_argument("--duration", type=float, help="stop after this many seconds")
    m.set_defaults(_can=_dump)


def run(args: argparse.Namespace) -> int:
    """Run the chosen tool; returns the exit status."""
    return int(args._can(args))


def _budget(args: argparse.Namespace) -> int:
    rdb = load_database(args.dbc)
    fd = fd_load(rdb, args.nominal_bitrate, args.data_bitrate)
    classic = classic_load(rdb, args.classic_bitrate or fd.nominal_bitrate)
    if args.json:
        out = fd.as_json()
        out["dbc"] = rdb.source
        out["classic"] = classic.as_json()
        print(json.dumps(out, indent=2))
    else:
        print(f"DBC: {rdb.source}")
        _print_table(fd, f"CAN FD, {fd.nominal_bitrate / 1e6:g} Mbit/s nominal, "
                         f"{fd.data_bitrate / 1e6:g} Mbit/s data (BRS)")
        print()
        _print_table(classic, f"classic CAN at {classic.nominal_bitrate / 1e6:g} Mbit/s, "
                              "same signals in 8-byte frames (lower bound)")
        print()
        verdict = "fits" if fd.fits else "DOES NOT FIT"
        print(f"plan: CAN FD worst case {fd.worst_case_load_pct:.1f} % "
              f"(limit {LOAD_LIMIT_PCT:g} %): {verdict}")
    return 0 if fd.fits else 1


def _print_table(load: BusLoad, title: str) -> None:
    print(title)
    print(f"  {'id':>5}  {'message':<12} {'cycle ms':>8} {'bytes':>5} {'frames':>6} "
          f"{'bits':>5} {'time us':>8} {'load %':>7}")
    for m in load.messages:
        print(f"  0x{m.id:03X}  {m.name:<12} {m.cycle_time_ms:>8g} {m.length:>5} {m.frames:>6} "
              f"{m.bits:>5} {m.frame_time_us:>8.1f} {m.load_pct:>7.2f}")
    print(f"  {'total':<20} {'':>8} {'':>5} {'':>6} {'':>5} {'':>8} "
          f"{load.worst_case_load_pct:>7.2f}")


def _decode(args: argparse.Namespace) -> int:
    rdb = load_database(args.dbc)
    frames = decode_messages(rdb, read_log(args.file), args.message)
    n = write_decoded(frames, sys.stdout, as_json=args.json)
    print(f"{n} frames decoded", file=sys.stderr)
    return 0


def _dump(args: argparse.Namespace) -> int:
    rdb = load_database(args.dbc)
    wanted = {rdb[n].frame_id for n in args.message} if args.message else None
    dec = FrameDecoder(rdb)
    n = 0
    t_end = None if args.duration is None else time.monotonic() + args.duration
    with open_bus(args.bus) as bus:
        mon = BusMonitor(bus)
        try:
            while args.count is None or n < args.count:
                if t_end is not None and time.monotonic() >= t_end:
                    break
                msg = bus.recv(timeout=0.1)
                if msg is None:
                    mon.poll_state()
                    continue
                if not mon.accept(msg):
                    print(f"{msg.timestamp:.6f} ERROR FRAME", flush=True)
                    continue
                if wanted is not None and msg.arbitration_id not in wanted:
                    continue
                f = dec.decode(msg)
                print(json.dumps(f.as_json()) if args.json else f.as_text(), flush=True)
                n += 1
        except KeyboardInterrupt:
            pass
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry (``python -m learig.rig.commands.can``), same as ``learig can``."""
    from learig.errors import LearigError

    parser = argparse.ArgumentParser(prog="learig can", description=__doc__)
    configure(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except LearigError as err:
        print(f"learig can: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
