"""Keypoint dataset reader: rows per second and peak memory for a large CSV.

    python benchmarks/bench_datasets.py              # 10^6 rows (~400 MB of text)
    python benchmarks/bench_datasets.py --rows 200000 --keep /tmp/big.csv

Writes a synthetic dataset in the project's format (17 keypoints, 5 % of them
missing, an extra column, as ``diverid synth`` writes), then reads it with
:func:`perception.datasets.read_keypoint_csv` in a fresh Python process and
prints the rows/s and that process's peak resident memory (what the reader
costs, imports included). Issue 12 asks for 10^6 rows in under 15 s and 1.5 GB.
Never part of the test run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

READER = """
import json, resource, sys, time
from perception.datasets import read_keypoint_csv
start = time.perf_counter()
data = read_keypoint_csv(sys.argv[1])
seconds = time.perf_counter() - start
print(json.dumps({"rows": len(data), "seconds": seconds,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def write_dataset(path: Path, rows: int, seed: int = 0) -> None:
    """``rows`` rows: a block of 10,000 written by the project's writer, repeated."""
    from perception.datasets import KeypointDataset, write_keypoint_csv

    block = min(rows, 10_000)
    rng = np.random.default_rng(seed)
    kps = np.concatenate([rng.uniform(0, 1920, (block, 17, 2)), rng.uniform(0.1, 1, (block, 17, 1))], -1)
    kps[rng.random((block, 17)) < 0.05] = (np.nan, np.nan, 0.0)
    subjects = np.array([f"diver_{i}" for i in range(1, 5)] + [f"swimmer_{i}" for i in range(1, 5)])
    pick = rng.integers(0, len(subjects), block)
    data = KeypointDataset(kps, subjects[pick], np.where(pick < 4, "diver", "swimmer"),
                           np.full(block, "train1-720p-1-2.5m"), np.arange(block), np.full(block, 1280.0),
                           np.full(block, 720.0), extra={"ansur_subject_id": rng.integers(10000, 30000, block)})
    write_keypoint_csv(path, data)
    header, body = path.read_bytes().split(b"\n", 1)
    with path.open("wb") as fh:
        fh.write(header + b"\n")
        for _ in range(rows // block):
            fh.write(body)
        rest = rows % block
        if rest:
            fh.write(b"".join(body.splitlines(keepends=True)[:rest]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--keep", type=Path, help="write the CSV here (default: a temporary file, deleted)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.keep or Path(tmp) / "big.csv"
        start = time.perf_counter()
        write_dataset(path, args.rows)
        size_mb = os.path.getsize(path) / 1e6
        print(f"wrote {args.rows:,} rows ({size_mb:,.0f} MB) in {time.perf_counter() - start:.1f} s")
        proc = subprocess.run([sys.executable, "-c", READER, str(path)], capture_output=True, text=True,
                              cwd=REPO, check=True)
        figures = json.loads(proc.stdout)
    rate = figures["rows"] / figures["seconds"]
    print(f"read_keypoint_csv: {figures['rows']:,} rows in {figures['seconds']:.1f} s = {rate:,.0f} rows/s "
          f"({size_mb / figures['seconds']:,.0f} MB/s), peak memory {figures['peak_mb']:,.0f} MB "
          f"(target for 10^6 rows: < 15 s, < 1,500 MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
