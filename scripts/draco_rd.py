#!/usr/bin/env python3
"""Rate–distortion of Draco's real encoder (DracoPy) on the points of our inputs, beside our
archives' cuts, by the same measures (issue: fidelity per byte, item 5).

For each input: `cas-bench export-points` writes its points (local frame, f32); Draco encodes
them as a point cloud at each quantization (positions alone, and with colour when the input has
some) at its encoder's default speed (compression level 7, draco_encoder's default; DracoPy's
own default is 1, measured alongside); the decoded points go through `cas-bench points`. Ours:
`cas-server build --no-point-map` (so the thesis measure matches against the whole input, as
for Draco's points) and `cas-server eval --levels … --csv`. Writes one CSV: `bits_per_vertex` is Draco's whole blob and
our cut's node records (the thesis' count); `bits_per_vertex_all` adds our codebooks as the
archive stores them (f32; the wire sends them smaller).
"""
import argparse, csv, json, os, subprocess, sys

import numpy as np
import DracoPy


def read_ply(path):
    with open(path, "rb") as f:
        header = b""
        while not header.endswith(b"end_header\n"):
            header += f.readline()
        text = header.decode()
        n = int(text.split("element vertex ")[1].split()[0])
        color = "property uchar red" in text
        dtype = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
        if color:
            dtype += [("r", "u1"), ("g", "u1"), ("b", "u1")]
        data = np.fromfile(f, dtype=np.dtype(dtype), count=n)
    xyz = np.stack([data["x"], data["y"], data["z"]], axis=1)
    rgb = np.stack([data["r"], data["g"], data["b"]], axis=1) if color else None
    return xyz, rgb


def write_ply(path, xyz):
    xyz = np.ascontiguousarray(xyz, dtype="<f4")
    with open(path, "wb") as f:
        f.write(b"ply\nformat binary_little_endian 1.0\n")
        f.write(f"element vertex {len(xyz)}\n".encode())
        f.write(b"property float x\nproperty float y\nproperty float z\nend_header\n")
        f.write(xyz.tobytes())


def run(cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--bench", default="target/release/cas-bench")
    ap.add_argument("--server", default="target/release/cas-server")
    ap.add_argument("--bits", default="4,5,6,7,8,9,10,11,12,13,14")
    ap.add_argument("--levels", default="6,8,10,12,14,leaves")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for path in args.inputs:
        name = os.path.basename(path).split(".")[0]
        exported = os.path.join(args.out, f"{name}-input.ply")
        run([args.bench, "export-points", path, "--out", exported])
        xyz, rgb = read_ply(exported)
        n = len(xyz)
        variants = [("positions", None)] + ([("positions+colour", rgb)] if rgb is not None else [])
        for what, colors in variants:
            for level in (7, 1):
                for bits in [int(b) for b in args.bits.split(",")]:
                    blob = DracoPy.encode(xyz, quantization_bits=bits, compression_level=level, colors=colors)
                    decoded = DracoPy.decode(blob)
                    pts = np.asarray(decoded.points, dtype=np.float32)
                    dec = os.path.join(args.out, f"{name}-draco.ply")
                    write_ply(dec, pts)
                    m = json.loads(run([args.bench, "points", "--points", dec, "--against", path]))
                    rows.append(dict(model=name, system=f"draco-cl{level}", attributes=what, setting=bits,
                                     bytes=len(blob), bits_per_vertex=8 * len(blob) / n,
                                     bits_per_vertex_all=8 * len(blob) / n,
                                     psnr_db=m["psnr_db"], psnr_plane_db=m["psnr_plane_db"],
                                     psnr_reverse_db=m["psnr_reverse_db"], points=m["points"]))
                    print(f"{name} draco cl{level} {what} q{bits}: {8*len(blob)/n:.2f} bpv, "
                          f"{m['psnr_db']:.1f} / {m['psnr_plane_db']:.1f} dB", file=sys.stderr)
        for color in ([False, True] if rgb is not None else [False]):
            archive = os.path.join(args.out, f"{name}.cas")
            build = [args.server, "-q", "build", path, "-o", archive, "--no-point-map"]
            if not color:
                build.append("--no-color")
            run(build)
            out = run([args.server, "eval", archive, "--against", path, "--levels", args.levels, "--csv"])
            for r in csv.DictReader(out.splitlines()):
                bpv = float(r["bits_per_vertex"])
                codebooks = int(r["codebook_bytes"])
                rows.append(dict(model=name, system="ours", attributes="positions+colour" if color else "positions",
                                 setting=r["level"], bytes=round(bpv * n / 8) + codebooks,
                                 bits_per_vertex=bpv, bits_per_vertex_all=bpv + 8 * codebooks / n,
                                 psnr_db=float(r["psnr_db"]), psnr_plane_db=float(r["psnr_plane_db"]),
                                 psnr_reverse_db=float(r["psnr_reverse_db"]), points=int(r["generated_points"])))
    with open(os.path.join(args.out, "draco-rd.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
