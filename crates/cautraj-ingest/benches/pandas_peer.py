"""A vectorised pandas extractor, the peer of the `highd_recording` criterion bench.

It does what a data scientist would write instead of our reader: per recording, read the
three highD CSVs (only the needed columns, explicit dtypes), put both driving directions in
the road frame, keep 5 Hz, find every laneId change, walk the lateral-speed threshold back
to the initiation and forward to the completion (within 8 s), and pick FO / FT / BT from
the neighbour ids at the initiation. Everything is column-wise numpy / pandas; no Python
loop over rows or vehicles.

    python3 benches/pandas_peer.py DIR [REPS]

DIR holds `01_recordingMeta.csv`, `01_tracksMeta.csv`, `01_tracks.csv`, e.g. the files
`cargo bench -p cautraj-ingest --bench bench_recording -- DIR` writes (the
recording the criterion bench reads; `-- DIR N` writes recordings 1 to N, all of which are
read per run). Prints the median time and rows per second of REPS (default 10) end-to-end
runs.
"""

import glob
import os
import statistics
import sys
import time

import numpy as np
import pandas as pd

TRACK_COLS = {
    "frame": "int64",
    "id": "int64",
    "x": "float64",
    "y": "float64",
    "width": "float64",
    "height": "float64",
    "xVelocity": "float64",
    "yVelocity": "float64",
    "xAcceleration": "float64",
    "yAcceleration": "float64",
    "precedingId": "int64",
    "followingId": "int64",
    "leftPrecedingId": "int64",
    "leftAlongsideId": "int64",
    "leftFollowingId": "int64",
    "rightPrecedingId": "int64",
    "rightAlongsideId": "int64",
    "rightFollowingId": "int64",
    "laneId": "int64",
}
THRESHOLD = 0.1  # m/s, lateral speed marking initiation / completion
WINDOW_S = 8.0  # longest walk back / forward from the crossing
RATE_HZ = 5.0


def extract(prefix):
    rmeta = pd.read_csv(prefix + "recordingMeta.csv")
    tmeta = pd.read_csv(
        prefix + "tracksMeta.csv",
        usecols=["id", "width", "height", "drivingDirection", "class"],
    )
    tr = pd.read_csv(prefix + "tracks.csv", usecols=list(TRACK_COLS), dtype=TRACK_COLS)
    rows = len(tr)
    frame_rate = float(rmeta["frameRate"].iloc[0])
    step = int(round(frame_rate / RATE_HZ))

    tr = tr[tr["frame"].to_numpy() % step == 0]
    tr = tr.sort_values(["id", "frame"], kind="stable")
    direction = tr["id"].map(tmeta.set_index("id")["drivingDirection"]).to_numpy()
    sg = np.where(direction == 2, 1.0, -1.0)
    d = -sg * (tr["y"].to_numpy() + 0.5 * tr["height"].to_numpy())
    s = sg * (tr["x"].to_numpy() + 0.5 * tr["width"].to_numpy())
    vd = -sg * tr["yVelocity"].to_numpy()
    vid = tr["id"].to_numpy()
    lane = tr["laneId"].to_numpy()
    n = len(tr)
    idx = np.arange(n)

    same = np.r_[False, vid[1:] == vid[:-1]]
    crossing = same & np.r_[False, lane[1:] != lane[:-1]]
    # first row of each vehicle, to stop the walks at the track's ends
    start = np.maximum.accumulate(np.where(~same, idx, 0))
    end = np.minimum.accumulate(np.where(np.r_[~same[1:], True], idx, n)[::-1])[::-1]

    # side of each crossing: left if d grows across it
    cx = idx[crossing]
    left = d[cx] > d[cx - 1]
    toward = np.where(left, 1.0, -1.0)

    # initiation: last row before the crossing whose lateral speed towards the target lane
    # is below the threshold; completion: first such row after it
    slow_left = vd < THRESHOLD
    slow_right = -vd < THRESHOLD
    last_slow = {
        True: np.maximum.accumulate(np.where(slow_left, idx, -1)),
        False: np.maximum.accumulate(np.where(slow_right, idx, -1)),
    }
    next_slow = {
        True: np.minimum.accumulate(np.where(slow_left, idx, n)[::-1])[::-1],
        False: np.minimum.accumulate(np.where(slow_right, idx, n)[::-1])[::-1],
    }
    ts = np.where(left, last_slow[True][cx - 1], last_slow[False][cx - 1])
    te = np.where(left, next_slow[True][cx], next_slow[False][cx])
    win = int(WINDOW_S * RATE_HZ)
    ok = (ts >= start[cx]) & (cx - ts <= win) & (te <= end[cx]) & (te - cx <= win)

    # one lane change per vehicle at a time: a second crossing within the window is a
    # double lane change
    nxt = np.r_[cx[1:], n]
    prv = np.r_[-1, cx[:-1]]
    same_next = np.r_[vid[cx[1:]] == vid[cx[:-1]], False]
    same_prev = np.r_[False, vid[cx[1:]] == vid[cx[:-1]]]
    ok &= ~(same_next & (nxt <= te)) & ~(same_prev & (prv >= ts))

    ts_safe = np.clip(ts, 0, n - 1)
    fo = tr["precedingId"].to_numpy()[ts_safe]
    ft = np.where(
        left,
        tr["leftPrecedingId"].to_numpy()[ts_safe],
        tr["rightPrecedingId"].to_numpy()[ts_safe],
    )
    bt = np.where(
        left,
        tr["leftFollowingId"].to_numpy()[ts_safe],
        tr["rightFollowingId"].to_numpy()[ts_safe],
    )
    alongside = np.where(
        left,
        tr["leftAlongsideId"].to_numpy()[ts_safe],
        tr["rightAlongsideId"].to_numpy()[ts_safe],
    )
    valid = ok & (fo > 0) & (ft > 0) & (bt > 0) & (alongside == 0)
    cases = pd.DataFrame(
        {
            "lcv": vid[cx][valid],
            "fo": fo[valid],
            "ft": ft[valid],
            "bt": bt[valid],
            "t_s": ts[valid],
            "t_c": cx[valid],
            "t_e": te[valid],
            "side": toward[valid],
            "s": s[cx][valid],
        }
    )
    return rows, len(cx), cases


def main():
    folder = sys.argv[1]
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    prefixes = sorted(
        p[: -len("tracks.csv")] for p in glob.glob(os.path.join(folder, "*_tracks.csv"))
    )
    if not prefixes:
        sys.exit(f"no *_tracks.csv in {folder}")
    extract(prefixes[0])  # warm the page cache and pandas' imports
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        rows = cand = valid = 0
        for p in prefixes:
            r, c, cases = extract(p)
            rows, cand, valid = rows + r, cand + c, valid + len(cases)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    print(
        f"pandas {pd.__version__}: {len(prefixes)} recording(s), {rows} rows, "
        f"{cand} crossings, {valid} valid; median {med * 1e3:.1f} ms "
        f"(min {min(times) * 1e3:.1f}) over {reps}: {rows / med / 1e6:.2f} M rows/s"
    )


if __name__ == "__main__":
    main()
