#!/usr/bin/env python3
"""Times `unbolt ingest` against the Python reference (tools/ingest_reference.py) with 1
and 2 processes on one run directory, and prints a Markdown table (the Rust
ingest is compared with the two-process reference on 3000 episodes at 256 px).

Each round runs every variant once, in rotation, so that a change in the machine's load
hits all of them alike; the table gives the median and the range over the rounds. Before
each run its output is deleted and `sync` is called (neither is timed), and raw/ is read
once beforehand, so every run starts with a warm page cache for its input and no
write-back of the previous run's output pending.

Wall, user and system time and the peak RSS come from GNU time (`/usr/bin/time -f`).
GNU time's peak RSS is that of the largest single process (wait4's ru_maxrss), so for
the reference with workers the sum over the process tree, sampled every 20 ms with
psutil, is given as well.

  usage: tools/bench_ingest_reference.py RUN_DIR [--bin UNBOLT] [--rounds 5] [--jobs 1 2]
         [--wait-idle SECONDS] [--compare]
         --compare: also check the tables equal after the first round;
         --wait-idle: on a shared machine, wait for a quiet moment before each run

  e.g.   unbolt --run-dir /tmp/ingest-3000 simulate --episodes 3000 --resolution-px 256
         tools/bench_ingest_reference.py /tmp/ingest-3000 --rounds 5 --compare

Run it with a Python that has mcap, mcap-ros2-support, pyarrow, numpy (and psutil for
the process-tree RSS).
"""
import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

TOOLS = Path(__file__).resolve().parent


def tree_rss_peak(pid, stop, out):
    """Samples the summed RSS of `pid` and its descendants until `stop` is set."""
    try:
        import psutil
    except ImportError:
        out.append(None)
        return
    peak = 0
    try:
        root = psutil.Process(pid)
    except psutil.Error:
        out.append(None)
        return
    while not stop.is_set():
        total = 0
        try:
            procs = [root] + root.children(recursive=True)
        except psutil.Error:
            break
        for p in procs:
            try:
                total += p.memory_info().rss
            except psutil.Error:
                pass
        peak = max(peak, total)
        stop.wait(0.02)
    out.append(peak)


def timed(cmd):
    """Runs cmd under GNU time; returns wall s, user s, sys s, max RSS MiB, tree RSS MiB,
    and the CPUs' worth of work other processes did meanwhile."""
    busy0 = cpu_busy_s()
    with tempfile.NamedTemporaryFile("r", suffix=".time") as f:
        proc = subprocess.Popen(["/usr/bin/time", "-o", f.name, "-f", "%e %U %S %M", *cmd],
                                stdout=subprocess.DEVNULL)
        stop, tree = threading.Event(), []
        sampler = threading.Thread(target=tree_rss_peak, args=(proc.pid, stop, tree))
        sampler.start()
        rc = proc.wait()
        stop.set()
        sampler.join()
        if rc != 0:
            sys.exit(f"bench: {' '.join(cmd)} failed with exit status {rc}")
        wall, user, system, rss_kb = f.read().split()[-4:]
    wall, user, system = float(wall), float(user), float(system)
    others = max(0.0, (cpu_busy_s() - busy0 - user - system) / wall)
    tree_mib = tree[0] / 2**20 if tree and tree[0] else None
    return wall, user, system, int(rss_kb) / 1024, tree_mib, others


def cpu_busy_s():
    """CPU seconds the whole machine has been busy (all CPUs, from /proc/stat)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    busy = sum(fields[:8]) - fields[3] - fields[4]  # all but idle and iowait
    return busy / os.sysconf("SC_CLK_TCK")


def busy_cores(interval=0.5):
    """CPUs' worth of work the machine did over `interval`."""
    t0, b0 = time.monotonic(), cpu_busy_s()
    time.sleep(interval)
    return (cpu_busy_s() - b0) / (time.monotonic() - t0)


def wait_until_idle(limit_s, threshold=0.25):
    """Waits up to limit_s for the machine to be (nearly) idle; returns the busy cores seen
    last."""
    deadline = time.monotonic() + limit_s
    while True:
        busy = busy_cores()
        if busy <= threshold or time.monotonic() >= deadline:
            return busy


def fmt(values, unit="", digits=2):
    values = [v for v in values if v is not None]
    if not values:
        return "–"
    med = statistics.median(values)
    if len(values) == 1:
        return f"{med:.{digits}f}{unit}"
    return f"{med:.{digits}f}{unit} ({min(values):.{digits}f}–{max(values):.{digits}f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--bin", default=os.environ.get("UNBOLT_BIN", "target/release/unbolt"),
                    help="the unbolt binary (default $UNBOLT_BIN or target/release/unbolt)")
    ap.add_argument("--python", default=sys.executable, help="Python for the reference")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2],
                    help="process counts of the reference (default 1 2)")
    ap.add_argument("--wait-idle", type=float, default=0, metavar="SECONDS",
                    help="before each run wait up to this long for the other processes to "
                         "use under a quarter of a CPU (default 0: no wait)")
    ap.add_argument("--compare", action="store_true",
                    help="check the reference's tables against the Rust ones after round 1")
    args = ap.parse_args()
    run = Path(args.run_dir)
    raw = run / "raw"
    files = sorted(raw.glob("*.mcap"))
    if not files:
        sys.exit(f"bench: no MCAP files in {raw}")
    raw_bytes = sum(f.stat().st_size for f in files)
    for f in files:  # warm the page cache
        with open(f, "rb") as fh:
            while fh.read(1 << 24):
                pass

    variants = [("rust", "`unbolt ingest`", run / "dataset",
                 [args.bin, "-q", "--run-dir", str(run), "--force", "ingest"])]
    for j in args.jobs:
        out = run / f"ref-dataset-j{j}"
        variants.append((f"py{j}", f"Python reference, {j} process{'es' if j > 1 else ''}",
                         out, [args.python, str(TOOLS / "ingest_reference.py"), "-q",
                               str(run), str(out), "--jobs", str(j)]))
    results = {key: [] for key, *_ in variants}
    busy = []  # CPUs other processes kept busy just before each run
    for r in range(args.rounds):
        for key, _, out, cmd in variants:
            shutil.rmtree(out, ignore_errors=True)
            subprocess.run(["sync"], check=True)
            busy.append(wait_until_idle(args.wait_idle))
            results[key].append(timed(cmd))
            wall, user, system, rss, tree, others = results[key][-1]
            print(f"round {r + 1} {key}: wall {wall:.2f} s, cpu {user + system:.2f} s, "
                  f"rss {rss:.0f} MiB, tree {tree or 0:.0f} MiB; other processes: "
                  f"{busy[-1]:.2f} CPUs before, {others:.2f} during", file=sys.stderr)
        if r == 0 and args.compare:
            for key, _, out, _ in variants[1:]:
                subprocess.run([args.python, str(TOOLS / "compare_ingest.py"),
                                str(run / "dataset"), str(out)], check=True)

    rust_wall = statistics.median(row[0] for row in results["rust"])
    print(f"\ningest of {run} ({len(files)} files, {raw_bytes / 2**20:.0f} MiB of MCAP), "
          f"{args.rounds} rounds, median (min–max); other processes kept "
          f"{min(busy):.2f}–{max(busy):.2f} of {os.cpu_count()} CPUs busy just before "
          f"the runs (load average now {os.getloadavg()[0]:.2f})\n")
    print("| variant | wall (s) | CPU user+sys (s) | peak RSS, largest process (MiB) "
          "| peak RSS, process tree (MiB) | its wall / Rust's (medians) "
          "| other processes during the runs (CPUs) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for key, name, _, _ in variants:
        rows = results[key]
        walls = [row[0] for row in rows]
        ratio = statistics.median(walls) / rust_wall
        print(f"| {name} | {fmt(walls)} | {fmt([row[1] + row[2] for row in rows])} "
              f"| {fmt([row[3] for row in rows], digits=0)} "
              f"| {fmt([row[4] for row in rows], digits=0)} | {ratio:.2f}× "
              f"| {fmt([row[5] for row in rows])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
