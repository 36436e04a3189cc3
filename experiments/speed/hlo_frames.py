"""Map XLA:CPU kernel names (the thunk names of a profiler trace) to the Python call stacks that made them,
from an ``--xla_dump_to`` after-optimizations HLO text dump (its FileNames / FunctionNames / FileLocations /
StackFrames tables and each instruction's ``stack_frame_id``)."""

from __future__ import annotations

import re


def _table(lines: list[str], start: int) -> tuple[dict[int, str], int]:
    out, i = {}, start + 1
    while i < len(lines) and lines[i].strip():
        k, _, v = lines[i].strip().partition(" ")
        out[int(k)] = v
        i += 1
    return out, i


def stacks(path: str) -> dict[str, list[tuple[str, str, int]]]:
    """{instruction name: [(function, file basename, line), ...] outermost first}."""
    lines = open(path).read().split("\n")
    tabs = {}
    for i, ln in enumerate(lines):
        if ln in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            tabs[ln], _ = _table(lines, i)
    files = {k: v.strip('"').rsplit("/", 1)[-1] for k, v in tabs.get("FileNames", {}).items()}
    funcs = {k: v.strip('"') for k, v in tabs.get("FunctionNames", {}).items()}
    locs = {}
    for k, v in tabs.get("FileLocations", {}).items():
        d = dict(re.findall(r"(\w+)=(\d+)", v))
        locs[k] = (funcs.get(int(d["function_name_id"]), "?"), files.get(int(d["file_name_id"]), "?"),
                   int(d["line"]))
    frames = {}
    for k, v in tabs.get("StackFrames", {}).items():
        d = dict(re.findall(r"(\w+)=(\d+)", v))
        frames[k] = (int(d["file_location_id"]), int(d.get("parent_frame_id", k)))

    def chain(fid: int) -> list[tuple[str, str, int]]:
        out, seen = [], set()
        while fid in frames and fid not in seen:
            seen.add(fid)
            loc, parent = frames[fid]
            out.append(locs.get(loc, ("?", "?", 0)))
            if parent == fid:
                break
            fid = parent
        return out[::-1]

    res = {}
    pat = re.compile(r"^\s*(?:ROOT )?%?([\w.\-]+) = .*?stack_frame_id=(\d+)")
    for ln in lines:
        m = pat.match(ln)
        if m:
            res[m.group(1)] = chain(int(m.group(2)))
    return res
