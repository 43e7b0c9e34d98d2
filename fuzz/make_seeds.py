#!/usr/bin/env python3
"""Writes the fuzzers' seed corpus: small crops (32 x 32 cells, a few KB) of the real tiles in
../shared/dem (or $THALWEG_DATA) as GeoTIFF, ESRI ASCII and .npz, plus the regression inputs.
The tiles themselves are never copied. Usage: python3 fuzz/make_seeds.py"""
import io
import os
import shutil
import struct
import sys
import zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import make_regressions as mr  # noqa: E402  (its tiff() writer; also regenerates regressions)

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.environ.get("THALWEG_DATA", os.path.join(HERE, "..", "..", "shared", "dem"))
CORPUS = os.path.join(HERE, "corpus")
N = 32


def hgt_crop(path, r0, c0):
    raw = open(path, "rb").read()
    n = int((len(raw) // 2) ** 0.5)
    vals = struct.unpack(f">{n*n}h", raw)
    stem = os.path.basename(path)[:7]
    lat = int(stem[1:3]) * (1 if stem[0] == "N" else -1)
    lon = int(stem[4:7]) * (1 if stem[3] == "E" else -1)
    step = 1 / (n - 1)
    west = lon - step / 2 + c0 * step
    north = lat + 1 + step / 2 - r0 * step
    crop = [vals[(r0 + r) * n + c0 + c] for r in range(N) for c in range(N)]
    return crop, west, north, step


def asc_crop(path, r0, c0):
    lines = open(path).read().split("\n")
    hdr = {}
    i = 0
    while lines[i].split()[0].lower() in ("ncols", "nrows", "xllcorner", "yllcorner", "cellsize",
                                          "nodata_value", "xllcenter", "yllcenter"):
        k, v = lines[i].split()
        hdr[k.lower()] = float(v)
        i += 1
    rows = [list(map(int, map(float, l.split()))) for l in lines[i:i + r0 + N] if l.strip()]
    step = hdr["cellsize"]
    north = hdr["yllcorner"] + hdr["nrows"] * step - r0 * step
    west = hdr["xllcorner"] + c0 * step
    crop = [rows[r0 + r][c0 + c] for r in range(N) for c in range(N)]
    return crop, west, north, step


def write_asc(path, crop, west, north, step):
    south = north - N * step
    with open(path, "w") as f:
        f.write(f"ncols {N}\nnrows {N}\nxllcorner {west!r}\nyllcorner {south!r}\n"
                f"cellsize {step!r}\nNODATA_value -32768\n")
        for r in range(N):
            f.write(" ".join(str(v) for v in crop[r * N:(r + 1) * N]) + "\n")


def write_tif(path, crop, west, north, step, as_float):
    old = mr.OUT
    mr.OUT = os.path.dirname(path)
    payload = (struct.pack(f"<{N*N}f", *map(float, crop)) if as_float
               else struct.pack(f"<{N*N}h", *crop))
    mr.tiff(os.path.basename(path), N, N, 3 if as_float else 2, 32 if as_float else 16,
            [payload], origin=(west, north), scale=step)
    mr.OUT = old


def npy(arr_bytes, descr, shape):
    hdr = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (descr, shape)
    hdr = hdr + " " * (63 - (len(hdr) + 10) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr.encode() + arr_bytes


def write_npz(path, crop, west, north, step):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("elevation.npy", npy(struct.pack(f"<{N*N}h", *crop), "<i2", f"({N}, {N})"))
        for k, v in [("dx", step), ("dy", step), ("xmin", west), ("xmax", west + N * step),
                     ("ymin", north - N * step), ("ymax", north)]:
            z.writestr(f"{k}.npy", npy(struct.pack("<d", v), "<f8", "()"))
    open(path, "wb").write(buf.getvalue())


def main():
    if not os.path.isdir(DATA):
        sys.exit(f"no data directory {DATA} (set THALWEG_DATA)")
    targets = ["read_geotiff", "read_asc", "read_npz", "read_hgt", "pipeline"]
    for t in targets:
        shutil.rmtree(os.path.join(CORPUS, t), ignore_errors=True)
        os.makedirs(os.path.join(CORPUS, t))
    crops = []
    for name in ["N57E011.hgt", "S05W070.hgt", "S33W070.hgt"]:
        p = os.path.join(DATA, name)
        if os.path.exists(p):
            crops.append((name[:7], hgt_crop(p, 600, 600)))
    p = os.path.join(DATA, "rockies_frontrange_srtmgl3.asc")
    if os.path.exists(p):
        crops.append(("rockies", asc_crop(p, 300, 300)))
    for tag, (crop, west, north, step) in crops:
        write_asc(os.path.join(CORPUS, "read_asc", f"{tag}.asc"), crop, west, north, step)
        write_tif(os.path.join(CORPUS, "read_geotiff", f"{tag}_i16.tif"), crop, west, north,
                  step, False)
        write_tif(os.path.join(CORPUS, "read_geotiff", f"{tag}_f32.tif"), crop, west, north,
                  step, True)
        write_npz(os.path.join(CORPUS, "read_npz", f"{tag}.npz"), crop, west, north, step)
        for sub, ext in [("read_asc", ".asc"), ("read_geotiff", "_i16.tif"),
                         ("read_npz", ".npz")]:
            shutil.copy(os.path.join(CORPUS, sub, tag + ext),
                        os.path.join(CORPUS, "pipeline", tag + ext))
    # .hgt has fixed sizes (2.9 MB); its seed is a short run of real samples the target tiles.
    if crops:
        crop = crops[0][1][0]
        open(os.path.join(CORPUS, "read_hgt", "samples.bin"), "wb").write(
            b"\0" + struct.pack(f">{N*N}h", *crop))
    for f in os.listdir(mr.OUT):
        for t in targets:
            shutil.copy(os.path.join(mr.OUT, f), os.path.join(CORPUS, t, f))
    # text_input: the user's other inputs (fuzz/seeds/text_input, also replayed by the unit
    # tests of thalweg::fuzzing), each behind its selector byte (see
    # thalweg::fuzzing::text_input): missions, zones, threats, a VRT and the one-line specs.
    t = os.path.join(CORPUS, "text_input")
    shutil.rmtree(t, ignore_errors=True)
    os.makedirs(t)
    seeds = os.path.join(HERE, "seeds", "text_input")
    for f in sorted(os.listdir(seeds)):
        # The file name's leading digit is the selector byte.
        text = open(os.path.join(seeds, f), "rb").read()
        open(os.path.join(t, f), "wb").write(bytes([int(f[0])]) + text)
    targets.append("text_input")
    print("seed corpus:", {t: len(os.listdir(os.path.join(CORPUS, t))) for t in targets})


if __name__ == "__main__":
    main()
