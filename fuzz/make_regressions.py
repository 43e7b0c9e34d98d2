#!/usr/bin/env python3
"""Writes the regression inputs of issue 10 (undeclared nodata, memory bombs, impossible
georeferences) into fuzz/regressions/. Tiny files, committed; rerun to regenerate."""
import os
import struct

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "regressions")
os.makedirs(OUT, exist_ok=True)


def asc(name, n, value, xll=8.0, yll=46.0, cell=0.000833333333, nodata=None):
    rows = []
    for r in range(n):
        rows.append(" ".join(str(value(r, c)) for c in range(n)))
    hdr = f"ncols {n}\nnrows {n}\nxllcorner {xll}\nyllcorner {yll}\ncellsize {cell}\n"
    if nodata is not None:
        hdr += f"NODATA_value {nodata}\n"
    with open(os.path.join(OUT, name), "w") as f:
        f.write(hdr + "\n".join(rows) + "\n")


def slope(r, c):
    return 1000 + 5 * r + 3 * c


def tiff(name, width, height, sample_fmt, bits, chunks, tile=None, offsets_same=False,
         origin=(8.0, 47.0), scale=1 / 1200):
    """Little-endian classic TIFF, EPSG:4326, pixel scale 1/1200 deg. `chunks` is the list of
    strip/tile payloads (uncompressed)."""
    entries = []
    data = bytearray()
    header = 8
    blobs = []

    def add(tag, typ, count, value_bytes):
        entries.append((tag, typ, count, value_bytes))

    payload_off = []
    body = bytearray()
    for ch in ([chunks[0]] if offsets_same else chunks):
        payload_off.append(len(body))
        body += ch
    n_chunks = len(chunks)
    add(256, 4, 1, struct.pack("<I", width))
    add(257, 4, 1, struct.pack("<I", height))
    add(258, 3, 1, struct.pack("<HH", bits, 0))
    add(259, 3, 1, struct.pack("<HH", 1, 0))
    add(262, 3, 1, struct.pack("<HH", 1, 0))
    add(277, 3, 1, struct.pack("<HH", 1, 0))
    add(284, 3, 1, struct.pack("<HH", 1, 0))
    add(339, 3, 1, struct.pack("<HH", sample_fmt, 0))
    if tile:
        add(322, 4, 1, struct.pack("<I", tile))
        add(323, 4, 1, struct.pack("<I", tile))
        off_tag, cnt_tag = 324, 325
    else:
        add(278, 4, 1, struct.pack("<I", height // n_chunks))
        off_tag, cnt_tag = 273, 279
    add(off_tag, 4, n_chunks, None)  # filled later
    add(cnt_tag, 4, n_chunks, b"".join(struct.pack("<I", len(c)) for c in chunks))
    add(33550, 12, 3, struct.pack("<ddd", scale, scale, 0.0))
    add(33922, 12, 6, struct.pack("<dddddd", 0, 0, 0, origin[0], origin[1], 0))
    add(34735, 3, 16, struct.pack("<16H", 1, 1, 0, 3, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326))
    entries.sort(key=lambda e: e[0])
    ifd_size = 2 + 12 * len(entries) + 4
    extra_start = header + ifd_size
    extra = bytearray()
    # Reserve offsets array space; offsets filled after we know where the body goes.
    fixed = []
    for tag, typ, count, vb in entries:
        if vb is None:
            vb = b"\0" * (4 * count)
        fixed.append([tag, typ, count, vb])
    locs = {}
    for e in fixed:
        if len(e[3]) > 4:
            locs[e[0]] = extra_start + len(extra)
            extra += e[3]
            if len(extra) % 2:
                extra += b"\0"
    body_start = extra_start + len(extra)
    offs = [body_start + (payload_off[0] if offsets_same else payload_off[i]) for i in range(n_chunks)]
    ob = b"".join(struct.pack("<I", o) for o in offs)
    for e in fixed:
        if e[0] == off_tag:
            e[3] = ob
            if len(ob) > 4:
                extra[locs[off_tag] - extra_start: locs[off_tag] - extra_start + len(ob)] = ob
    out = bytearray(b"II*\0" + struct.pack("<I", header))
    out += struct.pack("<H", len(fixed))
    for tag, typ, count, vb in fixed:
        out += struct.pack("<HHI", tag, typ, count)
        out += vb if len(vb) <= 4 else struct.pack("<I", locs[tag])
        if len(vb) < 4:
            out += b"\0" * (4 - len(vb))
    out += struct.pack("<I", 0)
    out += extra
    out += body
    with open(os.path.join(OUT, name), "wb") as f:
        f.write(out)


# 1. Undeclared nodata: -3.4e38 and +-inf cells in an otherwise plausible grid (item 8).
asc("undeclared_nodata.asc", 48, lambda r, c: "-3.4e38" if (r, c) in [(10, 10), (11, 10)]
    else ("-inf" if (r, c) == (24, 24) else ("inf" if (r, c) == (30, 5) else slope(r, c))))
asc("big_positive.asc", 48, lambda r, c: "3.4e38" if (r % 12, c % 12) == (6, 6) else slope(r, c))
asc("nan_text.asc", 32, lambda r, c: "nan" if (r + c) % 7 == 0 else slope(r, c))
# 2. Nothing plausible at all.
asc("all_implausible.asc", 16, lambda r, c: "-3.4e38")
# 3. Impossible georeferences (item 12).
asc("lat_1e20.asc", 16, slope, yll=1e20, cell=0.5)
asc("zero_cell.asc", 16, slope, cell=0)
# 4. uint32-max cells in a GeoTIFF (item 9: the cost-to-go's 103 GB bucket array).
w = h = 48
vals = [0xFFFFFFFF if (r, c) in [(5, 5), (40, 7), (20, 30)] else 1000 + 3 * r + 2 * c
        for r in range(h) for c in range(w)]
tiff("uint32_max.tif", w, h, 1, 32, [struct.pack(f"<{w*h}I", *vals)])
# 5. float32 -3.4e38 undeclared.
vals = [-3.4e38 if (r, c) in [(5, 5), (6, 5)] else 1000.0 + 3 * r + 2 * c
        for r in range(h) for c in range(w)]
tiff("float_neg_max.tif", w, h, 3, 32, [struct.pack(f"<{w*h}f", *vals)])
# 6. 1,600 tile offsets all pointing at one tile (item 9: `info` used 4.7 GB).
t = 16
tile = struct.pack(f"<{t*t}h", *([1200] * (t * t)))
tiff("same_tile_offsets.tif", 40 * t, 40 * t, 2, 16, [tile] * 1600, tile=t, offsets_same=True)
# 7. A BigTIFF whose first IFD offset is 2^64 - 1 (found by the read_geotiff fuzzer, session 6:
#    the header peek added 8 to it, an overflow panic in a build with overflow checks).
with open(os.path.join(OUT, "bigtiff_ifd_at_end.tif"), "wb") as f:
    f.write(b"II+\x00\x08\x00\x00\x00" + b"\xff" * 8 + b"\x00y\n")
print("wrote", sorted(os.listdir(OUT)))
