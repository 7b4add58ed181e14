#!/usr/bin/env python3
"""make_ply_seeds.py - the hand-made seed inputs of tests/fuzz/fuzz_ply.c, written to
tests/fuzz/corpus/fuzz_ply/seed_* (Python's standard library only). Valid files at every
SH degree and in every format and variant the reader takes, and one broken file per kind
of refusal; all under libFuzzer's -max_len (8192 bytes). Run from the repository root:
    python3 tests/fuzz/make_ply_seeds.py
"""
import os
import struct

OUT = os.path.join("tests", "fuzz", "corpus", "fuzz_ply")


def names(deg, normals=True):
    k = 3 * ((deg + 1) ** 2 - 1)
    n = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals else [])
    n += ["f_dc_%d" % i for i in range(3)] + ["f_rest_%d" % i for i in range(k)]
    return n + ["opacity"] + ["scale_%d" % i for i in range(3)] + ["rot_%d" % i for i in range(4)]


def value(i, name):
    if name == "red":
        return 200
    if name in ("nx", "ny", "nz"):
        return 0.0
    if name == "rot_0":
        return 1.0 + i
    return ((i * 131 + len(name) * 17 + sum(map(ord, name))) % 2001 - 1000) / 128.0


def ply(n, deg, fmt="binary_little_endian", normals=True, eol="\n", pre="", post="", types=None,
        count=None, extra=(), tail=b"", cut=0, patch=None):
    props = names(deg, normals) + [e[0] for e in extra]
    tys = dict(types or {})
    for e in extra:
        tys[e[0]] = e[1]
    h = ["ply", "format %s 1.0" % fmt] + ([pre] if pre else [])
    h += ["element vertex %s" % (n if count is None else count)]
    h += ["property %s %s" % (tys.get(p, "float"), p) for p in props]
    h += ([post] if post else []) + ["end_header"]
    out = (eol.join(h) + eol).encode("ascii")
    code = {"float": "f", "float32": "f", "double": "d", "uchar": "B", "short": "h", "int": "i"}
    for i in range(n):
        vals = [value(i, p) for p in props]
        for pi, pname, pv in patch or ():
            if pi == i:
                vals[props.index(pname)] = pv
        if fmt == "ascii":
            out += (" ".join("%.9g" % v if code[tys.get(p, "float")] in "fd" else "%d" % v
                             for p, v in zip(props, vals)) + eol).encode("ascii")
        else:
            e = ">" if fmt == "binary_big_endian" else "<"
            for p, v in zip(props, vals):
                c = code[tys.get(p, "float")]
                out += struct.pack(e + c, int(v) if c in "Bhi" else v)
    out += tail
    return out[:len(out) - cut] if cut else out


SEEDS = {
    "deg0_le": ply(2, 0),
    "deg1_le": ply(1, 1),
    "deg2_le_no_normals": ply(1, 2, normals=False),
    "deg3_le": ply(1, 3),
    "deg0_be": ply(2, 0, fmt="binary_big_endian"),
    "deg0_ascii": ply(2, 0, fmt="ascii"),
    "deg1_ascii_crlf": ply(1, 1, fmt="ascii", eol="\r\n"),
    "deg0_crlf_comments_float32": ply(1, 0, eol="\r\n", pre="comment made by hand\r\nobj_info x",
                                      types={"x": "float32", "rot_3": "float32"}),
    "deg0_extras_face": ply(1, 0, extra=[("red", "uchar"), ("filter_3D", "double")],
                            post="element face 1\nproperty list uchar int vertex_indices",
                            tail=bytes([3]) + struct.pack("<3i", 0, 1, 2)),
    "empty": ply(0, 3),
    "bad_truncated": ply(2, 0, cut=5),
    "bad_trailing": ply(2, 0, tail=b"\0\0\0\0"),
    "bad_nan": ply(2, 0, patch=[(1, "scale_1", float("nan"))]),
    "bad_inf_ascii": ply(2, 0, fmt="ascii", patch=[(1, "opacity", float("inf"))]),
    "bad_zero_quat": ply(1, 0, patch=[(0, "rot_%d" % k, 0.0) for k in range(4)]),
    "bad_double": ply(1, 0, types={"scale_0": "double"}),
    "bad_rest10": ply(1, 1, tail=b"\0\0\0\0").replace(b"float f_rest_8\n", b"float f_rest_8\nproperty float f_rest_9\n"),
    "bad_rest_after_rot": ply(1, 1, extra=[("f_rest_9", "float")]),
    "bad_count_negative": ply(1, 0, count="-1"),
    "bad_count_huge": ply(1, 0, count="40000000"),
    "bad_order": ply(1, 0).replace(b"float opacity\nproperty float scale_0", b"float scale_0\nproperty float opacity"),
    "bad_not_ply": b"solid cube\nfacet normal 0 0 1\n",
}

if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    for name, data in SEEDS.items():
        assert len(data) <= 8192, name
        with open(os.path.join(OUT, "seed_" + name), "wb") as f:
            f.write(data)
    print("wrote %d seeds to %s" % (len(SEEDS), OUT))
