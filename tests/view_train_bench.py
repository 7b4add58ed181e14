#!/usr/bin/python3
"""view_train_bench.py - what the live viewer costs training: the same `clnerf train`
run (fixed steps) without --view, with --view and no page, and with --view and a page
open in headless Chromium (refreshing with the current weights, and orbited every few
seconds as a user would), interleaved so that a changing machine load hits each alike.

  python3 tests/view_train_bench.py --bin CLNERF --config configs/lego_400_ngp.txt \
      --iters 150 --repeat 2 --out DIR

Prints one line per run and a JSON summary (it/s per mode, slowdown against no --view,
the viewer's own share of the training time)."""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time


def run_one(a, mode, k):
    out = os.path.join(a.out, "run_%s_%d" % (mode, k))
    shutil.rmtree(out, ignore_errors=True)
    cmd = [a.bin, "train", "--config", a.config, "--out", out, "--iters", str(a.iters)] + a.extra
    if mode != "none":
        cmd += ["--view", "--port", "0"]
    log = open(os.path.join(a.out, "train_%s_%d.log" % (mode, k)), "w")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    driver, lines, t_orbit = None, [], 0
    url = None
    while True:
        line = p.stdout.readline()
        if not line:
            break
        log.write(line)
        lines.append(line)
        m = re.match(r"view: (http://\S+)", line)
        if m and mode == "page" and driver is None:
            url = m.group(1)
            from selenium import webdriver
            from selenium.webdriver.chrome.options import Options
            from selenium.webdriver.chrome.service import Service
            o = Options()
            o.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
            for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                        "--window-size=1280,800"):
                o.add_argument(arg)
            driver = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"),
                                      options=o)
            driver.get(url)
        if driver is not None and time.time() - t_orbit > 5:
            try:  # a user turning the view now and then
                if driver.execute_script("return !!(window.clnerfView && window.clnerfView.ready)"):
                    driver.execute_script("window.clnerfView.orbit(40, 0)")
            except Exception:
                pass
            t_orbit = time.time()
    p.wait()
    frames = None
    if driver is not None:
        try:
            frames = driver.execute_script("return window.clnerfView.frames")
        except Exception:
            pass
        driver.quit()
    log.close()
    text = "".join(lines)
    m = re.search(r"trained steps (\d+)\.\.(\d+) in ([\d.]+) s \(([\d.]+) it/s\)", text)
    if p.returncode != 0 or not m:
        print("FAIL: %s run %d exited %d:\n%s" % (mode, k, p.returncode, text[-2000:]))
        sys.exit(1)
    v = re.search(r"view: (\d+) frames rendered \((\d+) dropped as stale\) in ([\d.]+) s, ([\d.]+)% of the", text)
    r = {"mode": mode, "steps": int(m.group(2)) - int(m.group(1)), "seconds": float(m.group(3)),
         "it_s": float(m.group(4)), "page_frames": frames,
         "viewer_frames": int(v.group(1)) if v else None, "viewer_share_pct": float(v.group(4)) if v else None}
    with open("/proc/loadavg") as f:
        r["loadavg"] = f.read().split()[0]
    print(json.dumps(r), flush=True)
    return r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--iters", type=int, default=150)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", required=True)
    ap.add_argument("extra", nargs="*", help="more train options (after --)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    runs = []
    for k in range(a.repeat):
        for mode in (("none", "page", "nopage") if k % 2 == 0 else ("page", "nopage", "none")):
            runs.append(run_one(a, mode, k))
    summ = {}
    for mode in ("none", "nopage", "page"):
        rs = [r for r in runs if r["mode"] == mode]
        summ[mode] = {"seconds": sum(r["seconds"] for r in rs) / len(rs), "it_s": sum(r["it_s"] for r in rs) / len(rs)}
    for mode in ("nopage", "page"):
        summ[mode]["slowdown_pct"] = 100.0 * (summ[mode]["seconds"] / summ["none"]["seconds"] - 1)
    shares = [r["viewer_share_pct"] for r in runs if r["mode"] == "page"]
    summ["page"]["viewer_share_pct"] = sum(shares) / len(shares)
    print("SUMMARY " + json.dumps(summ))


if __name__ == "__main__":
    main()
