"""Per-point cost of the sweep journal: the binary journal against the JSON lines it replaced (a script, not a test).

    python3 benchmarks/bench_journal.py [--points 10000] [--per-block 16] [--repeat 3]

Solves a small sweep (6 points: 5 gaits and, from a second, failing sweep, a
failure; CVODES, in this process) for real records, then journals ``--points``
records made from them (the same records under distinct point ids) both ways,
in one run, and prints what each costs a point and the ratios:

* encoding: what a worker does to a record (a dict of JSON types, as the
  sweep's tasks build it) before it hands it to the parent: for the JSON-lines
  journal (issue 18's format 2) the compact JSON of the record sealed with the
  hex SHA-256 of that JSON, one line; for the binary one
  :func:`~hipslip_casadi.sweep.journal.pack_record`;
* writing: what the parent does with a finished task's records (``--per-block``
  a task): for JSON lines one ``write`` of the joined lines, for the binary
  journal :meth:`~hipslip_casadi.sweep.journal.Journal.append` (one block
  sealed with SHA-256 and chained, one ``write``); fsync as the sweep does it
  (at most every 0.1 s);
* reading on resume: for JSON lines each line's checksum checked, the JSON
  parsed and the gait rebuilt (:func:`~hipslip_casadi.sweep.gait_from_record`,
  which checks every field's type); the previous version's reader also
  checked the point fields, a few microseconds more, left out here (so the
  ratio is, if anything, in the JSON journal's favour); for the binary one
  :func:`~hipslip_casadi.sweep.read_journal` with ``gaits=True``, everything
  it checks included;
* and the bytes a point takes on disk.

Each figure is the best of ``--repeat`` runs. Absolute times differ between
machines; the ratios are measured in the same run.
"""

import argparse
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path

from hipslip_casadi.sweep import (
    SweepSpec,
    gait_from_record,
    journal_path,
    pack_record,
    parse_axis,
    read_journal,
    run_sweep,
)
from hipslip_casadi.sweep.journal import Journal


def _json_line(rec):
    """The JSON-lines journal's line of ``rec`` (format 2): compact JSON sealed with its SHA-256, a newline."""
    body = json.dumps(rec, separators=(",", ":")).encode("utf-8")
    return body[:-1] + b',"sha256":"' + hashlib.sha256(body).hexdigest().encode() + b'"}\n'


def _read_json_lines(data, equations):
    """The JSON-lines journal read back: each line's checksum checked, parsed, its gait rebuilt."""
    seal = b',"sha256":"'
    records, gaits = {}, {}
    for raw in data.split(b"\n")[:-1]:
        cut = raw.rfind(seal)
        body = raw[:cut] + b"}"
        if hashlib.sha256(body).hexdigest().encode() != raw[cut + len(seal):-2]:
            raise ValueError("a line fails its checksum")
        rec = json.loads(body)
        records[rec["id"]] = rec
        gaits[rec["id"]] = None if rec["gait"] is None else gait_from_record(rec["gait"], equations)
    return records, gaits


def _records(tmp):
    """Real records: the journal of a 6-point sweep (every point a gait) and one failure."""
    spec = SweepSpec(tuple(parse_axis(g) for g in ("speed=2.9:3.1:3", "damping=19000,21000")))
    stop = type("Stop", (KeyboardInterrupt,), {})

    def stop_at_end(done, total, failed, elapsed):
        if done == total:
            raise stop

    try:
        run_sweep(spec, Path(tmp) / "src", progress=stop_at_end)
    except stop:
        pass
    _, records = read_journal(journal_path(Path(tmp) / "src"))
    failing = SweepSpec((parse_axis("gravity=1.2g0"), parse_axis("relative_stiffness=10")))
    failure = run_sweep(failing, Path(tmp) / "fail").records[0]
    assert failure["status"] == "failed"
    return spec, [*records.values(), failure]


def _best(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def measure(n, per_block, repeat):
    with tempfile.TemporaryDirectory() as tmp:
        spec, base = _records(tmp)
        recs = [{**base[k % len(base)], "id": k} for k in range(n)]
        out = {}
        out["encode", "json"] = _best(lambda: [_json_line(r) for r in recs], repeat)
        out["encode", "binary"] = _best(lambda: [pack_record(r) for r in recs], repeat)
        lines, packed = [_json_line(r) for r in recs], [pack_record(r) for r in recs]
        tasks = range(0, n, per_block)

        def write_json():
            path = Path(tmp) / "journal.jsonl"
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
            try:
                last = time.monotonic()
                for i in tasks:
                    os.write(fd, b"".join(lines[i:i + per_block]))
                    if time.monotonic() - last >= 0.1:
                        os.fsync(fd)
                        last = time.monotonic()
                os.fsync(fd)
            finally:
                os.close(fd)

        def write_binary():
            path = Path(tmp) / "bin" / "journal.bin"
            if path.exists():
                path.unlink()
            journal = Journal(path, spec, "bench_journal")
            try:
                for i in tasks:
                    journal.append(packed[i:i + per_block])
            finally:
                journal.close()

        out["write", "json"] = _best(write_json, repeat)
        out["write", "binary"] = _best(write_binary, repeat)
        json_data = (Path(tmp) / "journal.jsonl").read_bytes()
        bin_path = Path(tmp) / "bin" / "journal.bin"
        out["read", "json"] = _best(lambda: _read_json_lines(json_data, spec.equations), repeat)
        out["read", "binary"] = _best(lambda: read_journal(bin_path, gaits=True, equations=spec.equations), repeat)
        # the same records back, both ways
        got_json = _read_json_lines(json_data, spec.equations)[0]
        got_binary = read_journal(bin_path)[1]
        assert got_binary == {r["id"]: r for r in recs} == {k: {**v, "type": "point"} for k, v in got_json.items()}
        sizes = {"json": len(json_data), "binary": bin_path.stat().st_size}
    return out, sizes


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000, help="records journaled (default 10,000)")
    ap.add_argument("--per-block", type=int, default=16, help="records a task (one write; default 16)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each, the best kept (default 3)")
    args = ap.parse_args()
    if not (args.points >= 1 and args.per_block >= 1 and args.repeat >= 1):
        ap.error("--points, --per-block and --repeat must be at least 1")
    out, sizes = measure(args.points, args.per_block, args.repeat)
    n = args.points
    print(f"journal of {n} points, {args.per_block} a write (best of {args.repeat}); microseconds a point:")
    print(f"  {'':24s} {'JSON lines':>11s} {'binary':>9s} {'JSON / binary':>14s}")
    total = {"json": 0.0, "binary": 0.0}
    for part, label in (("encode", "encode (worker)"), ("write", "write (parent)"), ("read", "read on resume")):
        j, b = out[part, "json"], out[part, "binary"]
        total["json"] += j
        total["binary"] += b
        print(f"  {label:24s} {1e6 * j / n:11.1f} {1e6 * b / n:9.1f} {j / b:14.2f}")
    print(f"  {'all three':24s} {1e6 * total['json'] / n:11.1f} {1e6 * total['binary'] / n:9.1f} "
          f"{total['json'] / total['binary']:14.2f}")
    print(f"  {'bytes a point on disk':24s} {sizes['json'] / n:11.0f} {sizes['binary'] / n:9.0f} "
          f"{sizes['json'] / sizes['binary']:14.2f}")


if __name__ == "__main__":
    main()
