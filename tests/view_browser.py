#!/usr/bin/python3
"""view_browser.py - the live viewer in a real browser (headless Chromium driven by
Debian's python3-selenium): starts `clnerf view` on a trained run, opens its page,
drags to orbit, and checks that new frames arrive, that the shown image changes, that
it equals `clnerf render --path` of the camera the page reports (PSNR >= 40 dB), that depth
and opacity modes and a click on a camera frustum (its ground truth beside the render)
work, and that keyframes save as a camera path. Keeps screenshots in --out.

  python3 tests/view_browser.py --bin CLNERF --run RUN --out DIR [--measure N] [--fps SECONDS]
  python3 tests/view_browser.py --bin CLNERF --splats FILE.ply --data DIR --out DIR ...

--splats FILE.ply --data DIR views a 3D Gaussian splatting set with that scene's cameras
(`clnerf view --splats`), and the reference frame comes from `clnerf render --splats`.
--fps SECONDS orbits the camera without a rest for that long and prints the frames the page
showed a second while it moved, and their sizes (JSON on the MEASURE line).

--measure N also makes N separate camera moves, each followed by a rest, and prints
the first-frame and refine latencies the page measured (JSON on the last line).
Exit status: 0 passed, 1 a check failed, 77 a dependency is missing (the caller decides
whether that is a skip)."""
import argparse
import base64
import json
import math
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import time
import zlib


def fail(msg):
    print("FAIL: " + msg, flush=True)
    sys.exit(1)


def note(msg):
    print(msg, flush=True)


# --- a minimal PNG reader (8-bit RGB/RGBA/grey, not interlaced): no PIL needed ----------
def read_png(path):
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(path + ": not a PNG")
    pos, idat, w = 8, b"", 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 8 or interlace or ctype not in (0, 2, 6):
                raise ValueError(path + ": unsupported PNG (depth %d, type %d)" % (depth, ctype))
            ch = {0: 1, 2: 3, 6: 4}[ctype]
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    raw = zlib.decompress(idat)
    stride = w * ch
    out = bytearray(h * stride)
    prev = bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - ch] if i >= ch else 0
            b = prev[i]
            c = prev[i - ch] if i >= ch else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        out[y * stride:(y + 1) * stride] = line
        prev = line
    rgb = bytearray(w * h * 3)
    for i in range(w * h):
        px = out[i * ch:(i + 1) * ch]
        rgb[3 * i:3 * i + 3] = px[:3] if ch >= 3 else bytes([px[0]] * 3)
    return w, h, bytes(rgb)


def psnr(a, b):
    if len(a) != len(b):
        raise ValueError("sizes differ: %d vs %d bytes" % (len(a), len(b)))
    se = sum((x - y) * (x - y) for x, y in zip(a, b))
    mse = se / (len(a) * 255.0 * 255.0)
    return float("inf") if mse == 0 else -10 * math.log10(mse)


def mean_abs(a, b):
    return sum(abs(x - y) for x, y in zip(a, b)) / max(1, len(a))


# --- the viewer process ------------------------------------------------------------------
def start_view(binary, source, log):
    f = open(log, "w")
    p = subprocess.Popen([binary, "view"] + source + ["--port", "0"], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, bufsize=1)
    url, t0 = None, time.time()
    while time.time() - t0 < 120:
        line = p.stdout.readline()
        if not line:
            break
        f.write(line)
        f.flush()
        m = re.match(r"view: (http://\S+)", line)
        if m:
            url = m.group(1)
        if line.startswith("view: ready"):
            return p, url, f
    p.kill()
    fail("clnerf view did not get ready (log: %s)" % log)


def wait_for(driver, script, timeout, what):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = driver.execute_script("return " + script)
        if v:
            return v
        time.sleep(0.05)
    fail("timed out after %.0f s waiting for %s (page state: %s)" % (
        timeout, what, json.dumps(driver.execute_script("return window.clnerfView || null"))[:600]))


def pixels(driver):
    p = driver.execute_script("return window.clnerfView.pixels()")
    return p["w"], p["h"], base64.b64decode(p["b64"])


def drag(driver, el, dx, dy, steps=6):
    from selenium.webdriver.common.action_chains import ActionChains
    a = ActionChains(driver, duration=20).move_to_element(el).click_and_hold()
    for _ in range(steps):
        a = a.move_by_offset(dx // steps, dy // steps)
    a.release().perform()


def render_reference(binary, source, cam, workdir):
    """`clnerf render --path` of a one-frame camera path (the agreed clnerf-camera-path
    format, "keyframes": false) holding the camera the page reports; its RGB bytes."""
    path = {"format": "clnerf-camera-path", "version": 1, "keyframes": False, "frames": [cam]}
    pf = os.path.join(workdir, "view_cam_path.json")
    with open(pf, "w") as f:
        json.dump(path, f)
    out = os.path.join(workdir, "render_ref")
    shutil.rmtree(out, ignore_errors=True)
    # with --splats the scene stays: its format chooses the background (white for Blender) as in the viewer
    r = subprocess.run([binary, "render"] + source + ["--path", pf, "--out", out],
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if r.returncode != 0:
        fail("clnerf render --path failed (%d):\n%s" % (r.returncode, r.stdout))
    w, h, rgb = read_png(os.path.join(out, "path_0000.png"))
    if (w, h) != (cam["w"], cam["h"]):
        fail("render is %dx%d, the page's frame %dx%d" % (w, h, cam["w"], cam["h"]))
    return rgb


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--run")
    ap.add_argument("--splats")
    ap.add_argument("--data")
    ap.add_argument("--fps", type=float, default=0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--measure", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="only the measurement (no checks of modes, clicks, paths)")
    ap.add_argument("--screenshot", help="at the end, zoom out to show the cameras and save a screenshot here")
    a = ap.parse_args()
    if bool(a.run) == bool(a.splats) or (a.splats and not a.data):
        ap.error("give --run RUN, or --splats FILE.ply with --data DIR")
    source = ["--run", a.run] if a.run else ["--splats", a.splats, "--data", a.data]
    # where the viewer saves camera paths: RUN/paths, or FILE/paths for FILE.ply
    a.paths_dir = os.path.join(a.run if a.run else re.sub(r"\.ply$", "", a.splats), "paths")
    os.makedirs(a.out, exist_ok=True)
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError as e:
        print("MISSING: python3-selenium (%s)" % e)
        sys.exit(77)
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    driver_bin = shutil.which("chromedriver") or "/usr/bin/chromedriver"
    if not os.path.exists(chromium) or not os.path.exists(driver_bin):
        print("MISSING: chromium and chromium-driver (Debian packages)")
        sys.exit(77)

    view, url, vlog = start_view(a.bin, source, os.path.join(a.out, "view_server.log"))
    driver = None
    try:
        o = Options()
        o.binary_location = chromium
        for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                    "--window-size=1280,800", "--force-device-scale-factor=1"):
            o.add_argument(arg)
        driver = webdriver.Chrome(service=Service(driver_bin), options=o)
        driver.set_script_timeout(60)
        t0 = time.time()
        driver.get(url)
        wait_for(driver, "window.clnerfView && window.clnerfView.ready", 60, "the page to load /api/info")
        wait_for(driver, "window.clnerfView.idle()", 90, "the first full frame")
        note("page loaded and showed its first full frame in %.1f s: %s" % (
            time.time() - t0, json.dumps(driver.execute_script("return window.clnerfView.last"))[:300]))
        driver.save_screenshot(os.path.join(a.out, "view_browser_start.png"))
        w0, h0, px0 = pixels(driver)
        frames0 = driver.execute_script("return window.clnerfView.frames")
        overlay = driver.find_element("id", "overlay")

        # drag to orbit: new frames (a quick one, then the refined one), a different image
        drag(driver, overlay, 120, 30)
        wait_for(driver, "window.clnerfView.idle() && window.clnerfView.frames > %d" % frames0, 90,
                 "frames after the drag")
        st = driver.execute_script("return window.clnerfView")
        if st["previews"] < 1:
            fail("no quick (reduced-resolution) frame arrived after the drag")
        last = st["last"]
        if not (last["kind"] == "full" and last["current"]):
            fail("the last frame is not the refined frame of the current camera: %s" % json.dumps(last))
        w1, h1, px1 = pixels(driver)
        if (w1, h1) != (w0, h0):
            fail("the refined frame is %dx%d, the first %dx%d" % (w1, h1, w0, h0))
        change = mean_abs(px0, px1)
        note("after the drag: %d frames (%d quick), the image changed by %.2f (mean |difference| of 0..255)" % (
            st["frames"], st["previews"], change))
        if change < 0.5:
            fail("the shown image hardly changed after orbiting (mean |difference| %.3f)" % change)
        driver.save_screenshot(os.path.join(a.out, "view_browser.png"))

        # the frame equals clnerf render of the same camera
        ref = render_reference(a.bin, source, last["camera"], a.out)
        p = psnr(px1, ref)
        note("the shown frame against clnerf render --path of its camera: PSNR %s dB" % (
            "inf" if p == float("inf") else "%.2f" % p))
        if p < 40:
            fail("the viewer's frame differs from clnerf render of the same camera: PSNR %.2f dB < 40" % p)

        if not a.quick:
            # depth and opacity modes
            for mode in ("depth", "opacity"):
                n = driver.execute_script("return window.clnerfView.frames")
                driver.execute_script("var s = document.getElementById('mode'); s.value = '%s';"
                                      "s.dispatchEvent(new Event('change'));" % mode)
                wait_for(driver, "window.clnerfView.idle() && window.clnerfView.frames > %d && "
                                 "window.clnerfView.last.mode == '%s'" % (n, mode), 90, mode + " frames")
                _, _, pm = pixels(driver)
                if mean_abs(pm, px1) < 0.5:
                    fail("the %s frame looks like the RGB frame" % mode)
                if mode == "depth" and driver.find_element("id", "depthbar").get_attribute("hidden"):
                    fail("the depth range bar is hidden in depth mode")
                driver.save_screenshot(os.path.join(a.out, "view_browser_%s.png" % mode))
                note("%s mode: frame shown" % mode)
            driver.execute_script("var s = document.getElementById('mode'); s.value = 'rgb';"
                                  "s.dispatchEvent(new Event('change'));")
            wait_for(driver, "window.clnerfView.idle() && window.clnerfView.last.mode == 'rgb'", 90, "rgb again")

            # touch: one finger orbits, two fingers pinch to zoom (Chromium's touch events through CDP)
            r = overlay.rect
            cx, cy = r["x"] + r["width"] / 2, r["y"] + r["height"] / 2

            def touch(kind, pts):
                driver.execute_cdp_cmd("Input.dispatchTouchEvent", {
                    "type": kind, "touchPoints": [{"x": x, "y": y, "id": i} for i, (x, y) in enumerate(pts)]})

            for gesture in ("orbit", "pinch"):
                n = driver.execute_script("return window.clnerfView.frames")
                c0 = driver.execute_script("return window.clnerfView.frame().c2w")
                if gesture == "orbit":
                    touch("touchStart", [(cx, cy)])
                    for k in range(1, 6):
                        touch("touchMove", [(cx + 16 * k, cy + 4 * k)])
                else:
                    touch("touchStart", [(cx - 30, cy), (cx + 30, cy)])
                    for k in range(1, 6):
                        touch("touchMove", [(cx - 30 - 12 * k, cy), (cx + 30 + 12 * k, cy)])
                touch("touchEnd", [])
                wait_for(driver, "window.clnerfView.idle() && window.clnerfView.frames > %d" % n, 90,
                         "frames after a touch " + gesture)
                c1 = driver.execute_script("return window.clnerfView.frame().c2w")
                moved = max(abs(c1[i][j] - c0[i][j]) for i in range(3) for j in range(4))
                if moved < 1e-3:
                    fail("a touch %s did not move the camera" % gesture)
                if gesture == "pinch":
                    d0 = math.sqrt(sum(c0[i][3] ** 2 for i in range(3)))
                    d1 = math.sqrt(sum(c1[i][3] ** 2 for i in range(3)))
                    if not d1 < d0:
                        fail("spreading two fingers did not zoom in (camera distance %.3f -> %.3f)" % (d0, d1))
                note("touch %s: the camera moved, new frames shown" % gesture)

            # a click on a camera frustum jumps to it and shows its ground truth (zoomed out to see them)
            driver.find_element("id", "reset").click()
            wait_for(driver, "window.clnerfView.idle()", 90, "the frame after reset view")
            driver.execute_script("window.clnerfView.zoom(2.5)")
            wait_for(driver, "window.clnerfView.idle()", 90, "the zoomed-out frame")
            target = driver.execute_script(
                "var v = window.clnerfView; return v.cameraOnScreen ? v.cameraOnScreen() : null")
            if not target:
                fail("no camera frustum is on screen to click")
            from selenium.webdriver.common.action_chains import ActionChains
            r = overlay.rect
            ActionChains(driver).move_to_element_with_offset(
                overlay, int(target["x"] - r["width"] / 2), int(target["y"] - r["height"] / 2)).click().perform()
            wait_for(driver, "window.clnerfView.selected == %d && window.clnerfView.gtShown == %d" % (
                target["i"], target["i"]), 60, "camera %d's ground truth" % target["i"])
            wait_for(driver, "window.clnerfView.idle()", 90, "the frame of the clicked camera")
            driver.save_screenshot(os.path.join(a.out, "view_browser_camera.png"))
            note("clicked camera %d (%s): jumped to it, its ground truth shown" % (target["i"], target["name"]))

            # snapshot: the shown frame downloaded as a PNG, equal to the canvas
            driver.execute_cdp_cmd("Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": os.path.abspath(a.out)})
            for f in os.listdir(a.out):
                if f.startswith("clnerf_") and f.endswith(".png"):
                    os.remove(os.path.join(a.out, f))
            wait_for(driver, "window.clnerfView.idle()", 90, "a full frame before the snapshot")
            ws, hs, pxs = pixels(driver)
            driver.find_element("id", "snap").click()
            t0, shot = time.time(), None
            while time.time() - t0 < 30 and not shot:
                got = [f for f in os.listdir(a.out) if f.startswith("clnerf_") and f.endswith(".png")]
                shot = os.path.join(a.out, got[0]) if got else None
                time.sleep(0.1)
            if not shot:
                fail("the snapshot button downloaded no PNG")
            time.sleep(0.3)
            w2, h2, px2 = read_png(shot)
            if (w2, h2) != (ws, hs) or mean_abs(px2, pxs) > 0:
                fail("the snapshot %s (%dx%d) differs from the shown frame (%dx%d)" % (shot, w2, h2, ws, hs))
            note("snapshot PNG: %s, equal to the shown frame" % os.path.basename(shot))

            # keyframes -> a camera path in RUN/paths/
            driver.find_element("id", "addkey").click()
            drag(driver, overlay, -80, 0)
            wait_for(driver, "window.clnerfView.idle()", 90, "frames after the second drag")
            driver.find_element("id", "addkey").click()
            driver.execute_script("document.getElementById('pathname').value = 'browser_test'")
            driver.find_element("id", "savepath").click()
            pf = os.path.join(a.paths_dir, "browser_test.json")
            t0 = time.time()
            while not os.path.exists(pf) and time.time() - t0 < 30:
                time.sleep(0.1)
            if not os.path.exists(pf):
                fail("the camera path was not saved to %s (page says: %s)" % (
                    pf, driver.find_element("id", "pathmsg").text))
            path = json.load(open(pf))
            if path.get("format") != "clnerf-camera-path" or path.get("version") != 1 or path.get("keyframes") is not True \
                    or len(path.get("frames", [])) != 2 or len(path["frames"][0]["c2w"]) != 4:
                fail("the saved camera path is not as agreed: %s" % json.dumps(path)[:400])
            note("2 keyframes saved as %s" % pf)
            out = os.path.join(a.out, "render_keyframes")
            shutil.rmtree(out, ignore_errors=True)
            r = subprocess.run([a.bin, "render"] + source + ["--path", pf, "--frames", "4", "--out", out],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            frames = sorted(f for f in os.listdir(out) if re.match(r"path_\d{4}\.png$", f)) if r.returncode == 0 else []
            if r.returncode != 0 or len(frames) != 4:
                fail("clnerf render --path of the saved keyframes: exit %d, %d frames:\n%s" % (
                    r.returncode, len(frames), r.stdout[-2000:]))
            note("clnerf render --path of the saved keyframes: 4 frames")

        if a.measure:
            first, refine = [], []
            for k in range(a.measure):
                driver.execute_script("window.clnerfView.firstFrameMs = []; window.clnerfView.refineMs = [];")
                drag(driver, overlay, 60 if k % 2 == 0 else -60, 10 if k % 3 == 0 else -10, steps=3)
                wait_for(driver, "window.clnerfView.idle() && window.clnerfView.refineMs.length > 0", 120,
                         "the refined frame of move %d" % k)
                v = driver.execute_script("return window.clnerfView")
                first += v["firstFrameMs"][:1]
                refine += v["refineMs"][:1]
            v = driver.execute_script("return window.clnerfView")
            med = lambda x: sorted(x)[len(x) // 2] if x else None
            res = {"moves": a.measure, "first_frame_ms": first, "refine_ms": refine,
                   "first_frame_ms_median": med(first), "refine_ms_median": med(refine),
                   "preview_render_ms_median": med(v["previewRenderMs"]),
                   "full_render_ms_median": med(v["fullRenderMs"]),
                   "preview_sizes": sorted(set(v["previewSizes"])), "full_size": [v["last"]["w"], v["last"]["h"]]}
            note("MEASURE " + json.dumps(res))
        if a.fps > 0:
            # the camera moves without a rest (zoomed in and out every 8 ms from the page's own timer,
            # faster than frames can come): every frame the page shows meanwhile, and its size
            wait_for(driver, "window.clnerfView.idle()", 90, "a full frame before the orbit")
            full = [driver.execute_script("return window.clnerfView.last.w"),
                    driver.execute_script("return window.clnerfView.last.h")]
            n0 = driver.execute_script("return window.clnerfView.frames")
            p0 = driver.execute_script("return window.clnerfView.previews")
            t0 = time.time()
            driver.execute_script("var v = window.clnerfView, k = 0;"
                                  "window._clnerfMove = setInterval(function () { v.zoom(k++ % 2 ? 1.01 : 1 / 1.01); }, 8);")
            time.sleep(a.fps)
            driver.execute_script("clearInterval(window._clnerfMove);")
            dt = time.time() - t0
            v = driver.execute_script("return window.clnerfView")
            shown, previews = v["frames"] - n0, v["previews"] - p0
            sizes = v["previewSizes"][len(v["previewSizes"]) - previews:] if previews else []
            at_full = sum(1 for z in sizes if z == "%dx%d" % tuple(full))
            res = {"seconds": round(dt, 2), "frames_shown": shown, "fps": round(shown / dt, 1),
                   "moving_frames": previews, "moving_frames_at_full_size": at_full,
                   "moving_full_size_fps": round(at_full / dt, 1), "full_size": full,
                   "moving_sizes": sorted(set(sizes)),
                   "full_render_ms_median": sorted(v["fullRenderMs"])[len(v["fullRenderMs"]) // 2] if v["fullRenderMs"] else None,
                   "preview_render_ms_median": sorted(v["previewRenderMs"])[len(v["previewRenderMs"]) // 2] if v["previewRenderMs"] else None}
            note("MEASURE " + json.dumps(res))
        if a.screenshot:
            driver.execute_script("window.clnerfView.zoom(%s)" % os.environ.get("VIEW_SHOT_ZOOM", "1.9"))
            wait_for(driver, "window.clnerfView.idle()", 300, "the zoomed-out frame")
            driver.save_screenshot(a.screenshot)
            note("screenshot: " + a.screenshot)
        note("PASS")
    finally:
        if driver:
            try:
                driver.quit()
            except Exception:
                pass
        view.send_signal(signal.SIGTERM)
        try:
            rest, _ = view.communicate(timeout=30)
            vlog.write(rest or "")
        except subprocess.TimeoutExpired:
            view.kill()
            fail("clnerf view did not stop on SIGTERM within 30 s")
        vlog.close()
        if view.returncode != 0:
            fail("clnerf view exited with %d on SIGTERM" % view.returncode)


if __name__ == "__main__":
    main()
