#!/usr/bin/env python3
"""lpips_weights.py - writes the one safetensors file `clnerf eval` reads for LPIPS v0.1.

The file holds the torchvision trunk (AlexNet or VGG16 `features`) and the published LPIPS
v0.1 linear layers, float32, little-endian, under these names (src/eval/lpips.h):

    features.<i>.weight   [out, in, k, k]   torchvision's own names (i = index in `features`)
    features.<i>.bias     [out]
    lin<t>.model.1.weight [1, C_t, 1, 1]    the lpips package's own names, t = 0..4

    alex: features.0, 3, 6, 8, 10      vgg: features.0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28

and the metadata {"format": "clnerf-lpips", "net": "alex"|"vgg", "version": "0.1", "trunk": ...}.

Usage (needs PyTorch and torchvision; the ImageNet weights are downloaded by torchvision
unless --trunk names a local .pth state dict):
    python3 tools/lpips_weights.py --net vgg --out ~/.cache/clnerf/lpips_vgg.safetensors
    python3 tools/lpips_weights.py --net alex --trunk alexnet-owt-4df8aa71.pth --lin alex.pth --out FILE
The linear layers come from --lin (the published alex.pth / vgg.pth, or the *_lin.txt text
copies in ../shared/data/lpips), else from the installed lpips package.

--random-trunk SEED replaces the trunk with seeded random weights that need neither PyTorch
nor a download (the tests build the same weights in C, tests/ref/metrics_ref.c):
    w = (2 u - 1) * float32(sqrt(6 / fan_in)),  b = (2 u - 1) * 0.1
    u = cn_rng_uniform(SEED, stream, index)   (src/util/util.h), stream 2 i for the weight and
    2 i + 1 for the bias of features.<i>, index = position in the row-major tensor.
"""
import argparse
import json
import os
import struct
import sys

import numpy as np

# ---------------------------------------------------------------------------
# the two trunks: (features index, in, out, kernel) of every convolution
ALEX = [(0, 3, 64, 11), (3, 64, 192, 5), (6, 192, 384, 3), (8, 384, 256, 3), (10, 256, 256, 3)]
VGG = [(0, 3, 64, 3), (2, 64, 64, 3), (5, 64, 128, 3), (7, 128, 128, 3), (10, 128, 256, 3), (12, 256, 256, 3),
       (14, 256, 256, 3), (17, 256, 512, 3), (19, 512, 512, 3), (21, 512, 512, 3), (24, 512, 512, 3),
       (26, 512, 512, 3), (28, 512, 512, 3)]
CONVS = {"alex": ALEX, "vgg": VGG}
TAPS = {"alex": [64, 192, 384, 256, 256], "vgg": [64, 128, 256, 512, 512]}


# ---------------------------------------------------------------------------
# the counter RNG of src/util/util.h, vectorised
def _hash32(x):
    x = x.astype(np.uint32)
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7feb352d)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846ca68b)
    x ^= x >> np.uint32(16)
    return x


def rng_uniform(seed, stream, n):
    """cn_rng_uniform(seed, stream, idx) for idx = 0..n-1, as float32."""
    with np.errstate(over="ignore"):
        s = _hash32(np.array([(seed + 0x9e3779b9) & 0xffffffff], dtype=np.uint64).astype(np.uint32))
        s = _hash32(np.uint32(stream) ^ s)
        u = _hash32(np.arange(n, dtype=np.uint32) ^ s)
    return (u >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / 16777216.0)


def random_trunk(net, seed):
    out = {}
    for i, cin, cout, k in CONVS[net]:
        bound = np.float32(np.sqrt(6.0 / (cin * k * k)))
        w = (np.float32(2) * rng_uniform(seed, 2 * i, cout * cin * k * k) - np.float32(1)) * bound
        b = (np.float32(2) * rng_uniform(seed, 2 * i + 1, cout) - np.float32(1)) * np.float32(0.1)
        out["features.%d.weight" % i] = w.reshape(cout, cin, k, k).astype(np.float32)
        out["features.%d.bias" % i] = b.astype(np.float32)
    return out


# ---------------------------------------------------------------------------
# sources of weights
def torchvision_trunk(net, path):
    import torch
    if path:
        sd = torch.load(path, map_location="cpu")
    else:
        import torchvision
        m = torchvision.models.alexnet(weights="DEFAULT") if net == "alex" else torchvision.models.vgg16(weights="DEFAULT")
        sd = m.state_dict()
    out = {}
    for i, cin, cout, k in CONVS[net]:
        for part, shape in (("weight", (cout, cin, k, k)), ("bias", (cout,))):
            key = "features.%d.%s" % (i, part)
            if key not in sd:
                sys.exit("lpips_weights.py: %s: no tensor %s (not a torchvision %s state dict)" % (path, key, net))
            a = sd[key].detach().cpu().numpy().astype(np.float32)
            if a.shape != shape:
                sys.exit("lpips_weights.py: %s: %s has shape %s, expected %s" % (path, key, a.shape, shape))
            out[key] = a
    return out


def lin_weights(net, path):
    taps = TAPS[net]
    if path and path.endswith(".txt"):
        vals = {}
        with open(path) as f:
            for line in f:
                p = line.split()
                if p:
                    vals[p[0]] = np.array([float(v) for v in p[1:]], dtype=np.float32)
    else:
        import torch
        if not path:
            import lpips
            path = os.path.join(os.path.dirname(lpips.__file__), "weights", "v0.1", net + ".pth")
        vals = {k: v.detach().cpu().numpy().astype(np.float32).reshape(-1) for k, v in
                torch.load(path, map_location="cpu").items()}
    out = {}
    for t, c in enumerate(taps):
        key = "lin%d.model.1.weight" % t
        if key not in vals or vals[key].size != c:
            sys.exit("lpips_weights.py: %s: %s missing or not %d values" % (path, key, c))
        out[key] = vals[key].reshape(1, c, 1, 1)
    return out


# ---------------------------------------------------------------------------
# safetensors writer (the format: u64 header length, JSON header, raw data, offsets from the data start)
def write_safetensors(path, tensors, metadata):
    header, blobs, off = {"__metadata__": metadata}, [], 0
    for name in sorted(tensors):
        a = np.ascontiguousarray(tensors[name], dtype="<f4")
        header[name] = {"dtype": "F32", "shape": list(a.shape), "data_offsets": [off, off + a.nbytes]}
        blobs.append(a.tobytes())
        off += a.nbytes
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    tmp = "%s.tmp.%d" % (path, os.getpid())
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)
    os.replace(tmp, path)


def build(net, trunk=None, lin=None, random_seed=None):
    if random_seed is not None:
        t, desc = random_trunk(net, random_seed), "random seed %d" % random_seed
    else:
        t, desc = torchvision_trunk(net, trunk), "torchvision" + (" " + os.path.basename(trunk) if trunk else "")
    t.update(lin_weights(net, lin))
    return t, {"format": "clnerf-lpips", "net": net, "version": "0.1", "trunk": desc}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--net", choices=["alex", "vgg"], default="vgg")
    ap.add_argument("--out", required=True)
    ap.add_argument("--trunk", help="torchvision state dict .pth (default: torchvision's download)")
    ap.add_argument("--lin", help="LPIPS v0.1 lin weights: alex.pth / vgg.pth or *_lin.txt (default: the lpips package's)")
    ap.add_argument("--random-trunk", type=int, metavar="SEED", help="seeded random trunk (tests)")
    a = ap.parse_args()
    tensors, meta = build(a.net, a.trunk, a.lin, a.random_trunk)
    out = os.path.expanduser(a.out)
    if os.path.dirname(out):
        os.makedirs(os.path.dirname(out), exist_ok=True)
    write_safetensors(out, tensors, meta)
    n = sum(v.size for v in tensors.values())
    print("wrote %s: %d tensors, %d floats (%s trunk)" % (out, len(tensors), n, meta["trunk"]))


if __name__ == "__main__":
    main()
