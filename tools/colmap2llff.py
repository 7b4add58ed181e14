#!/usr/bin/env python3
"""colmap2llff.py - a COLMAP sparse model to LLFF's poses_bounds.npy, as LLFF's
imgs2poses.py (Fyusion/LLFF llff/poses/pose_utils.py: load_colmap_data + save_poses)
writes it, with no numpy (struct only):

  python3 tools/colmap2llff.py SCENE [--out DIR] [--link]

SCENE holds colmap/sparse/0 (or sparse/0) with cameras.bin, images.bin, points3D.bin
(as `clnerf prepare` writes it) and images/ (images_2/4/8/ when present). DIR (default
SCENE_llff) gets poses_bounds.npy (N x 17 float64, C order, .npy 1.0) and images/,
images_K/ copied (symlinked with --link). Row i (images sorted by name):
  c2w (COLMAP's inverse world-to-camera) with its columns reordered from [right, down,
  forward] to LLFF's [down, right, backwards], the column [H, W, focal] (focal: the first
  camera parameter, fx; lens distortion is ignored, as imgs2poses does), then the 0.1th
  and 99.9th percentiles (numpy's linear interpolation) of the depths along the camera's
  forward axis of the sparse points that image sees.
Errors: one line naming the file, exit 2.
"""
import math
import os
import shutil
import struct
import sys

# COLMAP camera models: id -> number of parameters
NPARAMS = {0: 3, 1: 4, 2: 4, 3: 5, 4: 8, 5: 8, 6: 12, 7: 5, 8: 4, 9: 5, 10: 12}


def fail(msg):
    sys.stderr.write("colmap2llff: " + msg + "\n")
    sys.exit(2)


class Reader:
    def __init__(self, path):
        self.path = path
        with open(path, "rb") as f:
            self.b = f.read()
        self.p = 0

    def get(self, fmt):
        n = struct.calcsize(fmt)
        if self.p + n > len(self.b):
            fail("%s: truncated at byte %d" % (self.path, self.p))
        v = struct.unpack_from("<" + fmt, self.b, self.p)
        self.p += n
        return v

    def cstr(self):
        e = self.b.find(b"\0", self.p)
        if e < 0:
            fail("%s: unterminated image name at byte %d" % (self.path, self.p))
        s = self.b[self.p:e].decode("utf-8")
        self.p = e + 1
        return s


def read_cameras(path):
    r = Reader(path)
    cams = {}
    (n,) = r.get("Q")
    for _ in range(n):
        cid, model, w, h = r.get("iiQQ")
        if model not in NPARAMS:
            fail("%s: camera %d has unknown model id %d" % (path, cid, model))
        cams[cid] = (w, h, r.get("%dd" % NPARAMS[model]))
    return cams


def read_images(path):
    r = Reader(path)
    ims = {}
    (n,) = r.get("Q")
    for _ in range(n):
        (iid,) = r.get("i")
        q = r.get("4d")
        t = r.get("3d")
        (cid,) = r.get("i")
        name = r.cstr()
        (np2,) = r.get("Q")
        r.p += np2 * 24  # x, y (double), point3D_id (int64)
        if r.p > len(r.b):
            fail("%s: truncated in image %s" % (path, name))
        ims[iid] = (name, q, t, cid)
    return ims


def read_points(path):
    r = Reader(path)
    pts = []
    (n,) = r.get("Q")
    for _ in range(n):
        r.get("Q")
        xyz = r.get("3d")
        r.get("3B")
        r.get("d")
        (tl,) = r.get("Q")
        track = r.get("%di" % (2 * tl)) if tl else ()
        pts.append((xyz, set(track[0::2])))
    return pts


def qvec2rotmat(q):
    w, x, y, z = q
    return [[1 - 2 * y * y - 2 * z * z, 2 * x * y - 2 * w * z, 2 * z * x + 2 * w * y],
            [2 * x * y + 2 * w * z, 1 - 2 * x * x - 2 * z * z, 2 * y * z - 2 * w * x],
            [2 * z * x - 2 * w * y, 2 * y * z + 2 * w * x, 1 - 2 * x * x - 2 * y * y]]


def percentile(v, p):
    """numpy.percentile(v, p) with its default linear interpolation."""
    s = sorted(v)
    k = (len(s) - 1) * p / 100.0
    lo = int(math.floor(k))
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def write_npy(path, rows):
    n, c = len(rows), len(rows[0])
    hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (%d, %d), }" % (n, c)
    pad = 64 - (10 + len(hdr) + 1) % 64
    hdr = hdr + " " * pad + "\n"
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr.encode("latin1"))
        for r in rows:
            f.write(struct.pack("<%dd" % c, *r))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    link = "--link" in argv
    out = None
    if "--out" in argv:
        i = argv.index("--out")
        if i + 1 >= len(argv):
            fail("--out needs a directory")
        out = argv[i + 1]
        args = [a for a in args if a != out]
    if len(args) != 1:
        fail("usage: colmap2llff.py SCENE [--out DIR] [--link]")
    scene = args[0]
    sp = None
    for cand in ("colmap/sparse/0", "sparse/0"):
        if os.path.isfile(os.path.join(scene, cand, "images.bin")):
            sp = os.path.join(scene, cand)
            break
    if not sp:
        fail("%s: no colmap/sparse/0/images.bin or sparse/0/images.bin" % scene)
    out = out or scene.rstrip("/") + "_llff"
    if os.path.exists(out):
        fail("%s: exists (not overwritten)" % out)
    cams = read_cameras(os.path.join(sp, "cameras.bin"))
    ims = read_images(os.path.join(sp, "images.bin"))
    pts = read_points(os.path.join(sp, "points3D.bin"))
    order = sorted(ims, key=lambda k: ims[k][0])
    rows = []
    for iid in order:
        name, q, t, cid = ims[iid]
        if cid not in cams:
            fail("%s: image %s names camera %d, not in cameras.bin" % (sp, name, cid))
        w, h, par = cams[cid]
        R = qvec2rotmat(q)
        # c2w = [R^T | -R^T t]
        Rt = [[R[j][i] for j in range(3)] for i in range(3)]
        c = [-sum(Rt[i][j] * t[j] for j in range(3)) for i in range(3)]
        right = [Rt[i][0] for i in range(3)]
        down = [Rt[i][1] for i in range(3)]
        fwd = [Rt[i][2] for i in range(3)]
        zs = [sum((p[k] - c[k]) * fwd[k] for k in range(3)) for p, tr in pts if iid in tr]
        if not zs:
            fail("%s: image %s sees no sparse points" % (sp, name))
        near, far = percentile(zs, 0.1), percentile(zs, 99.9)
        M = [[down[i], right[i], -fwd[i], c[i], (h, w, par[0])[i]] for i in range(3)]
        rows.append([v for r in M for v in r] + [near, far])
    os.makedirs(out)
    write_npy(os.path.join(out, "poses_bounds.npy"), rows)
    names = set(ims[k][0] for k in order)
    for d in sorted(os.listdir(scene)):
        if d == "images" or (d.startswith("images_") and d[7:].isdigit()):
            src = os.path.join(scene, d)
            dst = os.path.join(out, d)
            os.makedirs(dst)
            for f in sorted(os.listdir(src)):
                if f in names:
                    if link:
                        os.symlink(os.path.abspath(os.path.join(src, f)), os.path.join(dst, f))
                    else:
                        shutil.copy2(os.path.join(src, f), os.path.join(dst, f))
    print("%s: %d images, poses_bounds.npy (near %.4g..%.4g, far %.4g..%.4g)" %
          (out, len(rows), min(r[15] for r in rows), max(r[15] for r in rows),
           min(r[16] for r in rows), max(r[16] for r in rows)))


if __name__ == "__main__":
    main(sys.argv[1:])
