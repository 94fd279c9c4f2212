"""PLY and PCD headers checked before a native reader sees the file.

Open3D's readers crash the process (segfault) or allocate without bound on some malformed files
(a PLY header cut short, a PCD with a garbage COUNT) and read truncated files as if they were whole
(missing rows as zeros). These checks read only the header, in Python, and compare what it
declares with the file's size, so that a bad file gets a one-line error instead.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import CloudFileError

MAX_HEADER = 64 * 1024        # bytes: a header longer than this is not a header
PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
             "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
             "double": 8, "float64": 8}
PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
            "POINTS", "DATA")


def _header(path: Path, end: bytes) -> tuple[list[str], int]:
    """The header's lines (decoded) up to and including the line starting with ``end``, and its
    length in bytes."""
    with path.open("rb") as fh:
        head = fh.read(MAX_HEADER)
    lines, offset = [], 0
    for raw in head.split(b"\n"):
        offset += len(raw) + 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise CloudFileError(f"{path} has a header that is not text") from None
        lines.append(line)
        if line.split(" ", 1)[0].encode() == end:
            return lines, offset
        if offset >= len(head):
            break
    raise CloudFileError(f"{path} has no complete header (no '{end.decode()}' line)")


def check_ply(path: Path, max_points: int) -> int:
    """Check a PLY header against the file: format, a vertex element with x, y, z, property
    types, and (binary) the size of the data or (ascii) the number of data lines. Returns the
    vertex count."""
    with path.open("rb") as fh:
        if fh.readline(8).strip() != b"ply":
            raise CloudFileError(f"{path} is not a PLY file (its first line is not 'ply')")
    lines, offset = _header(path, b"end_header")
    fmt, elements = None, []
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info", "end_header"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            try:
                count = int(words[2])
            except ValueError:
                raise CloudFileError(f"{path}: element {words[1]} has a count that is not a "
                                     f"number: {words[2]!r}") from None
            if count < 0:
                raise CloudFileError(f"{path}: element {words[1]} has a negative count {count}")
            elements.append([words[1], count, []])
        elif words[0] == "property" and elements:
            if len(words) == 5 and words[1] == "list":
                if words[2] not in PLY_SIZES or words[3] not in PLY_SIZES:
                    raise CloudFileError(f"{path}: unknown PLY list type in {line!r}")
                elements[-1][2].append(("list", words[2], words[3], words[4]))
            elif len(words) == 3 and words[1] in PLY_SIZES:
                elements[-1][2].append((words[1], words[2]))
            else:
                raise CloudFileError(f"{path}: PLY property not understood: {line!r}")
        else:
            raise CloudFileError(f"{path}: PLY header line not understood: {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise CloudFileError(f"{path}: PLY format must be ascii or binary, got {fmt!r}")
    vertex = next((e for e in elements if e[0] == "vertex"), None)
    if vertex is None or not {"x", "y", "z"} <= {p[-1] for p in vertex[2]}:
        raise CloudFileError(f"{path} has no vertex element with x, y, z properties")
    if vertex[1] > max_points:
        raise CloudFileError(f"{path} declares {vertex[1]} points, more than the limit of {max_points}")
    size = path.stat().st_size
    if fmt == "ascii":
        with path.open("rb") as fh:
            fh.seek(offset)
            rows = sum(1 for line in fh if line.strip())
        need = sum(e[1] for e in elements)
        if rows < need:
            raise CloudFileError(f"{path} is truncated: its header declares {need} data lines, "
                                 f"the file holds {rows}")
        return vertex[1]
    fixed = 0
    for name, count, props in elements:
        if any(p[0] == "list" for p in props):
            if name == "vertex":
                raise CloudFileError(f"{path}: list properties in the vertex element are not read")
            break                      # sizes past a list element vary: check what comes before
        fixed += count * sum(PLY_SIZES[p[0]] for p in props)
    if size - offset < fixed:
        raise CloudFileError(f"{path} is truncated: its header declares {fixed} bytes of data "
                             f"before any list, the file holds {size - offset}")
    return vertex[1]


def check_pcd(path: Path, max_points: int) -> int:
    """Check a PCD header: every field's SIZE, TYPE and COUNT, x, y, z among FIELDS, POINTS =
    WIDTH x HEIGHT, and the data's size (binary) or number of lines (ascii). Returns POINTS."""
    lines, offset = _header(path, b"DATA")
    keys = {}
    for line in lines:
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        if words[0] not in PCD_KEYS:
            raise CloudFileError(f"{path}: PCD header line not understood: {line!r}")
        keys[words[0]] = words[1:]
    for k in ("FIELDS", "DATA"):
        if k not in keys:
            raise CloudFileError(f"{path}: PCD header has no {k} line")
    fields = keys["FIELDS"]
    n = len(fields)

    def ints(key, default):
        values = keys.get(key, [str(default)] * n)
        try:
            out = [int(v) for v in values]
        except ValueError:
            raise CloudFileError(f"{path}: PCD {key} must be whole numbers, got {' '.join(values)!r}") from None
        if len(out) != n or any(v <= 0 for v in out):
            raise CloudFileError(f"{path}: PCD {key} must give one positive number per field "
                                 f"({n}), got {' '.join(values)!r}")
        return out

    sizes, counts = ints("SIZE", 4), ints("COUNT", 1)
    types = keys.get("TYPE", ["F"] * n)
    if len(types) != n or any(t not in ("F", "I", "U") for t in types):
        raise CloudFileError(f"{path}: PCD TYPE must give F, I or U per field, got {' '.join(types)!r}")
    if not {"x", "y", "z"} <= set(fields):
        raise CloudFileError(f"{path}: PCD FIELDS must include x, y and z, got {' '.join(fields)!r}")
    for f in ("x", "y", "z"):
        if counts[fields.index(f)] != 1:
            raise CloudFileError(f"{path}: PCD field {f} must have COUNT 1")
    try:
        width = int(keys.get("WIDTH", ["0"])[0])
        height = int(keys.get("HEIGHT", ["1"])[0])
        points = int(keys.get("POINTS", [str(width * height)])[0])
    except ValueError:
        raise CloudFileError(f"{path}: PCD WIDTH, HEIGHT and POINTS must be whole numbers") from None
    if points < 0 or points != width * height:
        raise CloudFileError(f"{path}: PCD POINTS ({points}) must equal WIDTH x HEIGHT ({width} x {height})")
    if points > max_points:
        raise CloudFileError(f"{path} declares {points} points, more than the limit of {max_points}")
    data = keys["DATA"][0] if keys["DATA"] else ""
    size = path.stat().st_size
    if data == "ascii":
        with path.open("rb") as fh:
            fh.seek(offset)
            rows = sum(1 for line in fh if line.strip())
        if rows < points:
            raise CloudFileError(f"{path} is truncated: its header declares {points} points, the "
                                 f"file holds {rows} lines")
    elif data == "binary":
        need = points * sum(s * c for s, c in zip(sizes, counts))
        if size - offset < need:
            raise CloudFileError(f"{path} is truncated: its header declares {need} bytes of "
                                 f"points, the file holds {size - offset}")
    elif data != "binary_compressed":
        raise CloudFileError(f"{path}: PCD DATA must be ascii, binary or binary_compressed, got {data!r}")
    return points


def check_png(path: Path) -> None:
    """Check a PNG's chunk structure before it is decoded: the signature, every chunk's CRC, and
    the IEND chunk at the end (a truncated file decodes to part of an image without an error)."""
    import struct
    import zlib

    data = path.read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise CloudFileError(f"{path} is not a PNG file (bad signature)")
    pos = 8
    while True:
        if pos + 12 > len(data):
            raise CloudFileError(f"{path} is truncated: it ends inside a chunk, before IEND")
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        end = pos + 12 + length
        if end > len(data):
            raise CloudFileError(f"{path} is truncated: its {kind.decode('latin-1')} chunk needs "
                                 f"{length} bytes, {len(data) - pos - 12} are left")
        crc = struct.unpack(">I", data[end - 4:end])[0]
        if zlib.crc32(data[pos + 4:end - 4]) & 0xFFFFFFFF != crc:
            raise CloudFileError(f"{path} is damaged: the CRC of its {kind.decode('latin-1')} "
                                 "chunk does not match")
        if kind == b"IEND":
            return
        pos = end


def check_xyz(path: Path, n_read: int) -> None:
    """An .xyz file's every line that is not blank or a '#' comment must start with three
    numbers: Open3D skips the others without a word (a line '4 5', a header row), so a
    CloudFileError names the first such line when fewer points than data lines were read. The
    file is read line by line (a text cloud can be larger than memory twice over)."""
    def data_lines():
        with path.open("rb") as fh:
            for k, raw in enumerate(fh, 1):
                if raw.strip() and not raw.lstrip().startswith(b"#"):
                    yield k, raw

    n_data = sum(1 for _ in data_lines())
    if n_data == n_read:
        return
    for k, raw in data_lines():
        fields = raw.split()
        try:
            [float(v) for v in fields[:3]]
        except ValueError:
            fields = []
        if len(fields) < 3:
            text = raw.decode("utf-8", "replace").strip()
            raise CloudFileError(f"{path} line {k} is not 'x y z' (three numbers): "
                                 f"{text[:40]!r}{'...' if len(text) > 40 else ''}")
    raise CloudFileError(f"{path} has {n_data} data lines but {n_read} points could be read")
