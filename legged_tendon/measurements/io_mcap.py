"""MCAP reader (read-only): decoded messages -> schema channels through a topic map.

``topic_map`` maps a channel name to where its values are::

    {
        "time": {"topic": "/joint_states", "stamp": "header.stamp"},        # optional: the time base
        "q":    {"topic": "/joint_states", "field": "position", "index": [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]},
        "qd":   {"topic": "/joint_states", "field": "velocity"},
        "base_quat": {"topic": "/imu", "field": ["orientation.x", "orientation.y",
                                                "orientation.z", "orientation.w"]},
        "contact": {"topic": "/feet", "field": "data", "scale": 1.0, "interp": "previous"},
    }

Entry keys: ``topic`` (required); ``field`` (required except for ``time``): a dotted path into the
decoded message whose value is a number or a sequence of numbers, or a list of such paths (stacked as
columns); ``index``: columns to take, in order, from the field's values; ``scale``: factor (number or
one per column) applied after ``index`` (e.g. ``pi/180`` for degrees); ``stamp``: where a message's
time comes from, ``"log_time"`` (default), ``"publish_time"``, or a dotted path to a header stamp
(``{sec, nanosec}``, e.g. ``"header.stamp"``) or to a number in seconds; ``interp``: ``"linear"``
(default) or ``"previous"`` (default for ``contact``). All entries of one topic must use the same stamp.

Time base: the topic of the ``"time"`` entry, else of the first entry. Its stamps, cropped to the span
that every other mapped topic covers, become ``time`` (s, relative to the first kept stamp); channels of
the base topic are taken as they are, those of other topics are interpolated (:mod:`resample`). A topic
with fewer than two messages, or with decreasing stamps, is an error (the base topic's own stamps are
left to :func:`validate_log`, which reports duplicates and reversals).

Decoding: ROS 2 (CDR + ros2msg schemas, via mcap-ros2-support) and JSON-encoded messages.
Metadata: a metadata record named ``legged_tendon_meta`` with key ``json``, else the sidecar
``<file>.meta.json``, else the ``meta`` argument; ``rate_hz``, if absent, is set to 1 / median step.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from legged_tendon.measurements._files import build_log, sidecar_path
from legged_tendon.measurements.io_csv import read_meta_sidecar
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.resample import check_stamps, interpolate, overlap_mask
from legged_tendon.measurements.schema import CHANNELS, META_KEY, LogError, is_extra, loads_meta

ENTRY_KEYS = {"topic", "field", "index", "scale", "stamp", "interp"}


class _JsonDecoderFactory:
    """Decodes ``message_encoding == "json"`` messages into nested SimpleNamespaces."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Any:
        if message_encoding != "json":
            return None
        return lambda data: json.loads(data, object_hook=lambda d: SimpleNamespace(**d))


def _parse_topic_map(topic_map: Mapping[str, Any], src: str) -> tuple[dict[str, dict], str, str]:
    """Checked entries (channel -> entry), the base topic and the stamp per topic source (base)."""
    if not isinstance(topic_map, Mapping) or not topic_map:
        raise LogError(f"{src}: topic_map must be a non-empty dict channel -> {{'topic', 'field', ...}}")
    entries: dict[str, dict] = {}
    for ch, entry in topic_map.items():
        where = f"{src}: topic_map[{ch!r}]"
        if ch not in CHANNELS and not is_extra(ch):
            raise LogError(f"{where}: unknown channel (not in the schema; user extras must start with 'x_')")
        if not isinstance(entry, Mapping):
            raise LogError(f"{where}: must be a dict with 'topic' and 'field', got {type(entry).__name__}")
        unknown = set(entry) - ENTRY_KEYS
        if unknown:
            raise LogError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} (allowed: "
                           f"{', '.join(sorted(ENTRY_KEYS))})")
        if not isinstance(entry.get("topic"), str) or not entry["topic"]:
            raise LogError(f"{where}: 'topic' must be a non-empty string")
        e = dict(entry)
        if ch == "time":
            if "field" in e or "index" in e or "scale" in e:
                raise LogError(f"{where}: the time entry takes only 'topic' and 'stamp'")
        else:
            fld = e.get("field")
            if isinstance(fld, str):
                e["field"] = fld
            elif isinstance(fld, (list, tuple)) and fld and all(isinstance(f, str) and f for f in fld):
                e["field"] = list(fld)
            else:
                raise LogError(f"{where}: 'field' must be a dotted path or a list of paths, got {fld!r}")
            if "index" in e and (not isinstance(e["index"], (list, tuple)) or not e["index"]
                                 or not all(isinstance(i, int) and not isinstance(i, bool) for i in e["index"])):
                raise LogError(f"{where}: 'index' must be a non-empty list of ints, got {e['index']!r}")
            e.setdefault("interp", "previous" if ch == "contact" else "linear")
            if e["interp"] not in ("linear", "previous"):
                raise LogError(f"{where}: 'interp' must be 'linear' or 'previous', got {e['interp']!r}")
        e.setdefault("stamp", "log_time")
        if not isinstance(e["stamp"], str) or not e["stamp"]:
            raise LogError(f"{where}: 'stamp' must be 'log_time', 'publish_time' or a dotted path")
        entries[ch] = e
    stamps: dict[str, str] = {}
    for ch, e in entries.items():
        prev = stamps.setdefault(e["topic"], e["stamp"])
        if prev != e["stamp"]:
            raise LogError(f"{src}: topic_map: topic {e['topic']!r} has two stamp sources ({prev!r} and "
                           f"{e['stamp']!r})")
    base = entries["time"]["topic"] if "time" in entries else next(iter(entries.values()))["topic"]
    return entries, base, stamps


def _get_path(msg: Any, path: str) -> Any:
    """Follow a dotted path through attributes / dict keys / sequence indices."""
    obj = msg
    for part in path.split("."):
        if isinstance(obj, Mapping):
            if part not in obj:
                raise KeyError(part)
            obj = obj[part]
        elif part.isdigit() and isinstance(obj, (list, tuple)):
            obj = obj[int(part)]
        else:
            if not hasattr(obj, part):
                raise KeyError(part)
            obj = getattr(obj, part)
    return obj


def _numbers(value: Any, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise LogError(f"{what}: value is not a number or a sequence of numbers ({type(value).__name__})") from None
    return arr


def _stamp_ns(stamp: str, msg: Any, record: Any, what: str) -> int:
    if stamp == "log_time":
        return int(record.log_time)
    if stamp == "publish_time":
        return int(record.publish_time)
    try:
        v = _get_path(msg, stamp)
    except (KeyError, IndexError):
        raise LogError(f"{what}: message has no stamp field {stamp!r}") from None
    if hasattr(v, "sec") and hasattr(v, "nanosec"):
        return int(v.sec) * 1_000_000_000 + int(v.nanosec)
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return round(float(v) * 1e9)
    raise LogError(f"{what}: stamp field {stamp!r} is neither {{sec, nanosec}} nor a number of seconds")


def _entry_values(ch: str, e: dict, msg: Any, what: str) -> np.ndarray:
    paths = [e["field"]] if isinstance(e["field"], str) else e["field"]
    parts = []
    for p in paths:
        try:
            parts.append(_numbers(_get_path(msg, p), f"{what} field {p!r}"))
        except (KeyError, IndexError):
            raise LogError(f"{what}: message has no field {p!r}") from None
    vals = np.concatenate(parts)
    if "index" in e:
        idx = e["index"]
        if max(idx) >= vals.shape[0] or min(idx) < -vals.shape[0]:
            raise LogError(f"{what}: index {list(idx)} out of range for {vals.shape[0]} value(s) of "
                           f"{e['field']!r}")
        vals = vals[list(idx)]
    if "scale" in e:
        scale = _numbers(e["scale"], f"{what} scale")
        if scale.shape[0] not in (1, vals.shape[0]):
            raise LogError(f"{what}: 'scale' has {scale.shape[0]} entries for {vals.shape[0]} column(s)")
        vals = vals * scale
    return vals


def _read_meta(path: Path, reader: Any, meta: Mapping[str, Any] | None) -> dict:
    for record in reader.iter_metadata():
        if record.name == META_KEY:
            if "json" not in record.metadata:
                raise LogError(f"{path}: metadata record {META_KEY!r} has no key 'json'")
            return loads_meta(record.metadata["json"], str(path))
    if sidecar_path(path).is_file():
        return read_meta_sidecar(path)
    if meta is not None:
        return dict(meta)
    raise LogError(f"{path}: no metadata (add a {sidecar_path(path).name} sidecar or an MCAP metadata record "
                   f"{META_KEY!r})")


def read_mcap(path: str | Path, topic_map: Mapping[str, Any], meta: Mapping[str, Any] | None = None) -> Log:
    """Read an MCAP file into a Log using ``topic_map`` (see the module docstring). Not validated here
    (``read_log`` does that); LogError for unreadable files, missing topics/fields and stamp problems."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    src = str(path)
    entries, base, stamps = _parse_topic_map(topic_map, src)
    topics = list(stamps)
    data: dict[str, list[np.ndarray]] = {ch: [] for ch in entries if ch != "time"}
    times: dict[str, list[int]] = {t: [] for t in topics}
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory(), _JsonDecoderFactory()])
            file_meta = _read_meta(path, reader, meta)
            summary = reader.get_summary()
            if summary is not None:
                present = {c.topic for c in summary.channels.values()}
                missing = [t for t in topics if t not in present]
                if missing:
                    raise LogError(f"{path}: topic {missing[0]!r} not in the file (topics: "
                                   f"{', '.join(sorted(present)) or 'none'})")
            counts = {t: 0 for t in topics}
            for _schema, channel, record, msg in reader.iter_decoded_messages(topics=topics):
                topic = channel.topic
                what = f"{path}: topic {topic!r} message {counts[topic]}"
                times[topic].append(_stamp_ns(stamps[topic], msg, record, what))
                for ch, e in entries.items():
                    if ch != "time" and e["topic"] == topic:
                        vals = _entry_values(ch, e, msg, f"{what} ({ch})")
                        if data[ch] and vals.shape[0] != data[ch][0].shape[0]:
                            raise LogError(f"{what}: channel {ch!r} has {vals.shape[0]} value(s), earlier "
                                           f"messages {data[ch][0].shape[0]}")
                        data[ch].append(vals)
                counts[topic] += 1
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - mcap raises its own errors (and EndOfFile, struct errors) on damaged files
        raise LogError(f"{path}: cannot read MCAP (truncated or corrupt?): {type(exc).__name__}: {exc}") from None
    for t in topics:
        if not times[t]:
            raise LogError(f"{path}: topic {t!r} has no messages")
    base_ns = np.asarray(times[base], dtype=np.int64)
    spans = []
    for t in topics:
        if t == base:
            continue
        ts = np.asarray(times[t], dtype=np.int64)
        check_stamps(ts, f"{path}: topic {t!r}", 2)
        spans.append((int(ts[0]), int(ts[-1]), repr(t)))
    keep = overlap_mask(base_ns, spans, src)
    origin = int(base_ns[keep][0])
    t_base = (base_ns[keep] - origin).astype(np.float64) * 1e-9
    channels: dict[str, np.ndarray] = {"time": t_base}
    for ch, e in entries.items():
        if ch == "time":
            continue
        vals = np.stack(data[ch], axis=0)
        if e["topic"] == base:
            channels[ch] = vals[keep]
        else:
            t_src = (np.asarray(times[e["topic"]], dtype=np.int64) - origin).astype(np.float64) * 1e-9
            channels[ch] = interpolate(t_src, vals, t_base, e["interp"], quaternion=(ch == "base_quat"))
    file_meta = dict(file_meta)
    if "rate_hz" not in file_meta and t_base.shape[0] > 1:
        file_meta["rate_hz"] = float(1.0 / np.median(np.diff(t_base)))
    file_meta.setdefault("source", "hardware")
    file_meta["mcap"] = {"time_base_topic": base, "time_origin_ns": origin,
                         "dropped_base_samples": int((~keep).sum())}
    return build_log(channels, file_meta, path)
