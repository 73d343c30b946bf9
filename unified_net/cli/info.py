"""`unified-net info LOG`: what a robot log holds, before running anything on it.

In: a .mcap file, a rosbag2 folder or a .db3 bag. Out (stdout): the storage kind, the time span
and message count, then one line per topic with its type, message count and rate (Hz, from
the log times), the image topics marked, with the CameraInfo and TF that belong to them.
`--json`: the same as one JSON object. Reads every message's record once; decodes nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from unified_net.io.log_files import open_log
from unified_net.io.log_reader import CAMERA_INFO, IMAGE_SCHEMAS, TF_MESSAGE, LogReader, camera_info_topic


def _time(ns: int) -> str:
    return str(np.datetime64(int(ns), "ns").astype("datetime64[ms]")) + "Z"


def summary(reader: LogReader) -> dict:
    """The facts of one log: kind, time span, messages, and per topic type, count, rate (Hz)
    and role (image / camera_info / tf, with the image topic's camera info and TF topics)."""
    stats = reader.topic_stats()
    firsts = [s.first_ns for s in stats.values() if s.first_ns is not None]
    lasts = [s.last_ns for s in stats.values() if s.last_ns is not None]
    channels = {t: s.msgtype for t, s in stats.items()}
    images = sorted(t for t, s in channels.items() if s in IMAGE_SCHEMAS)
    tf = [t for t in sorted(channels) if channels[t] == TF_MESSAGE]
    owners = {camera_info_topic(t, channels): t for t in images}
    topics = {}
    for topic in sorted(stats):
        st = stats[topic]
        row = {"type": st.msgtype, "count": st.count, "rate_hz": None if st.rate_hz is None else round(st.rate_hz, 3), "role": None}
        if topic in images:
            row.update(role="image", camera_info=camera_info_topic(topic, channels), tf=tf)
        elif st.msgtype == CAMERA_INFO:
            row.update(role="camera_info", image=owners.get(topic))
        elif st.msgtype == TF_MESSAGE:
            row["role"] = "tf"
        topics[topic] = row
    return {
        "path": str(reader.path), "kind": reader.kind, "messages": sum(s.count for s in stats.values()),
        "start_ns": min(firsts) if firsts else None, "end_ns": max(lasts) if lasts else None,
        "duration_s": (max(lasts) - min(firsts)) / 1e9 if firsts else None, "topics": topics, "lost": reader.lost,
    }


def _count(n: int, noun: str) -> str:
    """3, "topic" -> "3 topics"; 1 -> "1 topic"."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def listing(reader: LogReader) -> str:
    """The report of one log as text (see the module docstring)."""
    d = summary(reader)
    topics = d["topics"]
    lines = [f"{d['path']}: {d['kind']}"]
    if d["start_ns"] is not None:
        lines.append(f"duration {d['duration_s']:.2f} s ({_time(d['start_ns'])} .. {_time(d['end_ns'])}), {_count(d['messages'], 'message')}, {_count(len(topics), 'topic')}")
    else:
        lines.append(f"no messages, {_count(len(topics), 'topic')}")
    width_t = max([len(t) for t in topics] + [5])
    width_s = max([len(r["type"]) for r in topics.values()] + [4])
    lines.append(f"{'topic':<{width_t}}  {'type':<{width_s}}  {'count':>7}  {'rate':>9}")
    for topic, row in topics.items():
        rate = f"{row['rate_hz']:.1f} Hz" if row["rate_hz"] is not None else "-"
        mark = ""
        if row["role"] == "image":
            mark = f"  IMAGE (camera info: {row['camera_info'] or 'none'}; tf: {', '.join(row['tf']) or 'none'})"
        elif row["role"] == "camera_info":
            mark = f"  CAMERA INFO of {row['image']}" if row["image"] else "  CAMERA INFO (no image topic of its camera)"
        elif row["role"] == "tf":
            mark = "  TF"
        lines.append(f"{topic:<{width_t}}  {row['type']:<{width_s}}  {row['count']:>7}  {rate:>9}{mark}")
    if not any(r["role"] == "image" for r in topics.values()):
        lines.append("no image topic")
    if d["lost"]:
        lines.append(f"recording incomplete: {d['lost']}")
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", type=Path, help="a .mcap file, a rosbag2 folder (metadata.yaml + storage files) or a .db3 bag")
    p.add_argument("--json", action="store_true", help="print the same facts as one JSON object")


def run(args: argparse.Namespace) -> int:
    reader = open_log(args.log, check=False)
    print(json.dumps(summary(reader), indent=2) if args.json else listing(reader))
    return 0
