"""Benchmark: flight-log I/O against the bare library calls it wraps.

A 100 000-row log with 20 channels (about 16 MB of float64): write and read through
``orn.write_log`` / ``orn.read_log`` (validation included) for each format, against the
bare peer call on the same data (pandas CSV, pyarrow Parquet, h5py, scipy.io), and a
multi-rate resample. Ratio = ours / peer (lower is better).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_time, result

N_ROWS, N_CH = 100_000, 20



def run() -> dict:
    import h5py
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq
    import scipy.io

    import ornithopter as orn
    from ornithopter.log import FlightLog

    rng = np.random.default_rng(0)
    t = np.arange(N_ROWS) * 0.002
    data = {f"ch{k}": rng.normal(size=N_ROWS) for k in range(N_CH)}
    log = FlightLog.from_arrays(t, data, units={k: "m" for k in data})
    frame = pd.DataFrame({"t": t, **data})
    results = []
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        peers = {
            "csv": (lambda p: frame.to_csv(p, index=False, float_format=None),
                    lambda p: pd.read_csv(p, dtype=np.float64), "pandas to_csv/read_csv"),
            "parquet": (lambda p: pq.write_table(pa.Table.from_pandas(frame), p,
                                                 compression="zstd"),
                        lambda p: pq.read_table(p).to_pandas(), "pyarrow write/read_table"),
            "h5": (lambda p: _h5_write(h5py, p, t, data),
                   lambda p: _h5_read(h5py, p), "h5py datasets"),
            "mat": (lambda p: scipy.io.savemat(p, {"t": t, **data}, do_compression=True),
                    lambda p: scipy.io.loadmat(p), "scipy.io savemat/loadmat"),
        }
        for ext, (pw, pr, peer) in peers.items():
            ours = root / f"ours.{ext}"
            theirs = root / f"peer.{ext}"
            tw = best_time(lambda ours=ours: orn.write_log(log, ours), repeat=3)
            tpw = best_time(lambda pw=pw, theirs=theirs: pw(theirs), repeat=3)
            tr = best_time(lambda ours=ours: orn.read_log(ours), repeat=3)
            tpr = best_time(lambda pr=pr, theirs=theirs: pr(theirs), repeat=3)
            results.append(result(f"write {ext} {N_ROWS}x{N_CH}", tw, "s", peer=peer,
                                  ratio=tw / tpw, target="<= 3x peer"))
            results.append(result(f"read {ext} {N_ROWS}x{N_CH}", tr, "s", peer=peer, ratio=tr / tpr,
                                  target="<= 3x peer"))
    # multi-rate: half the channels sampled on even rows only
    mr = {k: (v if i % 2 else np.where(np.arange(N_ROWS) % 2 == 0, v, np.nan))
          for i, (k, v) in enumerate(data.items())}
    mlog = FlightLog.from_arrays(t, mr, units={k: "m" for k in mr})
    tres = best_time(lambda: mlog.resample(rate=250.0), repeat=3)
    results.append(result(f"resample multi-rate {N_ROWS}x{N_CH} to 250 Hz", tres, "s",
                          target="< 0.5 s"))
    return {"name": "logio", "results": results,
            "notes": "best of 3; ours includes unit handling, validation and atomic rename"}


def _h5_write(h5py, p, t, data):
    with h5py.File(p, "w") as fh:
        fh["t"] = t
        for k, v in data.items():
            fh[k] = v


def _h5_read(h5py, p):
    with h5py.File(p, "r") as fh:
        return {k: fh[k][()] for k in fh}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
