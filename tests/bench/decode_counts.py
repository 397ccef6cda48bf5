"""Benchmark (not a test): instructions per sentence of the decoder and the intake, by sentence type.

    .venv/bin/python tests/bench/decode_counts.py [--tree TREE] [--passes 200]

Counts with valgrind's callgrind (the same on a loaded machine as on an idle one), TREE's code
(default: this tree), for sentences as the simulator sends them (sim/sensors.py, captured from a
lockstep run of the long mission): ``NmeaDecoder.decode`` alone, and ``Intake.receive`` (decode
included), each called through a C function of its own (sys.call_tracing, operator.call) whose
inclusive count callgrind reports, after a warm-up that lets the interpreter specialise the code.
The last row weighs the types by their rates in lockstep (HDT 1 Hz, THS 10 Hz, ROT 5 Hz, GGA,
RMC and GST 2 Hz: 2.2 sentences a 0.1 s tick), the figure tests/bench/tick_breakdown.py's decode
and intake groups come to. One valgrind run per type, about half a minute each on an idle machine.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

SENTENCES = {
    "GGA": ("dgps", 2.0, [
        b"$GPGGA,100009.00,5335.75381,N,01933.77986,E,2,09,0.9,97.7,M,29.0,M,1.0,0000*7D\r\n",
        b"$GPGGA,100009.50,5335.75404,N,01933.77955,E,2,09,0.9,100.2,M,29.0,M,1.0,0000*46\r\n",
        b"$GPGGA,100010.00,5335.75444,N,01933.77997,E,2,09,0.9,101.3,M,29.0,M,1.0,0000*41\r\n"]),
    "RMC": ("dgps", 2.0, [
        b"$GPRMC,100009.00,A,5335.75381,N,01933.77986,E,1.695,2.10,010616,,,D,*40\r\n",
        b"$GPRMC,100009.50,A,5335.75404,N,01933.77955,E,1.937,358.48,010616,,,D,*47\r\n",
        b"$GPRMC,100010.00,A,5335.75444,N,01933.77997,E,1.820,359.39,010616,,,D,*40\r\n"]),
    "GST": ("dgps", 2.0, [
        b"$GPGST,100009.00,1.000,0.500,0.500,0.0,0.500,0.500,1.000*5F\r\n",
        b"$GPGST,100009.50,1.000,0.500,0.500,0.0,0.500,0.500,1.000*5A\r\n",
        b"$GPGST,100010.00,1.000,0.500,0.500,0.0,0.500,0.500,1.000*57\r\n"]),
    "HDT": ("gyro", 1.0, [b"$HEHDT,0.09,T*16\r\n", b"$HEHDT,0.08,T*17\r\n",
                          b"$HEHDT,359.94,T*1D\r\n"]),
    "THS": ("gyro", 10.0, [b"$HETHS,0.04,A*19\r\n", b"$HETHS,0.11,A*1D\r\n",
                           b"$HETHS,0.12,A*1E\r\n"]),
    "ROT": ("gyro", 5.0, [b"$HEROT,2.56,A*1A\r\n", b"$HEROT,0.58,A*16\r\n",
                          b"$HEROT,1.29,A*11\r\n"]),
}
"""Per type: the source port, the rate in lockstep (Hz) and three sentences of a lockstep run."""

TICK_S = 0.1

COUNTED = r"""
import operator, sys
tree, source, passes = sys.argv[1], sys.argv[2], int(sys.argv[3])
lines = [line.encode("latin-1") for line in sys.argv[4:]]
sys.path[:0] = [tree]
from drivers.nmea import NmeaDecoder
from hil.run.intake import Intake
decoder, intake = NmeaDecoder(), Intake()
def decode_all(count):
    decode = decoder.decode
    for k in range(count):
        for line in lines:
            decode(line, 0.1 * k)
def receive_all(count):
    receive = intake.receive
    for k in range(count):
        for line in lines:
            receive(source, 0.1 * k, line)
decode_all(50)   # the interpreter specialises the code on its first calls
receive_all(50)
sys.call_tracing(decode_all, (passes,))
operator.call(receive_all, passes)
"""
SYMBOLS = {"decode": "sys_call_tracing", "receive": "_operator_call"}


def counts(tree: str, source: str, lines: list[bytes], passes: int, tmp: str) -> dict[str, float]:
    """Instructions per sentence of decode and of receive (decode included)."""
    out = str(Path(tmp, "callgrind.out"))
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable,
                    "-c", COUNTED, tree, source, str(passes),
                    *(line.decode("latin-1") for line in lines)],
                   capture_output=True, check=True)
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", out],
                          capture_output=True, text=True, check=True).stdout
    found = dict.fromkeys(SYMBOLS, 0)
    for row in text.splitlines():
        count, _, rest = row.strip().partition(" ")
        for name, symbol in SYMBOLS.items():
            if f":{symbol} [" in rest:
                found[name] = max(found[name], int(count.replace(",", "")))
    return {name: n / (passes * len(lines)) for name, n in found.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", default=str(Path(__file__).resolve().parents[2]))
    parser.add_argument("--passes", type=int, default=200)
    args = parser.parse_args()
    print(f"tree {args.tree}: instructions a sentence (callgrind), {args.passes} passes")
    print("| sentence | decode | intake (receive less decode) | receive |")
    print("|---|---:|---:|---:|")
    tick = {"decode": 0.0, "receive": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        for kind, (source, rate_hz, lines) in SENTENCES.items():
            found = counts(args.tree, source, lines, args.passes, tmp)
            for name in tick:
                tick[name] += found[name] * rate_hz * TICK_S
            print(f"| {kind} | {found['decode']:,.0f} | {found['receive'] - found['decode']:,.0f} "
                  f"| {found['receive']:,.0f} |")
    print(f"| **a tick** | {tick['decode']:,.0f} | {tick['receive'] - tick['decode']:,.0f} "
          f"| {tick['receive']:,.0f} |")


if __name__ == "__main__":
    main()
