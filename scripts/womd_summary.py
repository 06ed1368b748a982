#!/usr/bin/env python3
"""Independent reference for `nashformer inspect --json`.

Reads WOMD Scenario TFRecord files with nothing but the Python standard library: its own
TFRecord framing and CRC32C check, and its own protobuf wire-format walk over the field
numbers of waymo.open_dataset.Scenario. It shares no code with the Rust reader, so the
test that compares the two (crates/cli/tests/reference_script.rs) checks one
implementation against another.

usage: womd_summary.py FILE...   (one JSON object per scenario and line)
"""

import json
import struct
import sys


def _crc32c_table():
    table = []
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
        table.append(crc)
    return table


_TABLE = _crc32c_table()


def masked_crc32c(data):
    crc = 0xFFFFFFFF
    for b in data:
        crc = _TABLE[(crc ^ b) & 0xFF] ^ (crc >> 8)
    crc ^= 0xFFFFFFFF
    return ((((crc >> 15) | (crc << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF


def records(path):
    with open(path, "rb") as f:
        data = f.read()
    pos = 0
    while pos < len(data):
        (length,) = struct.unpack_from("<Q", data, pos)
        (length_crc,) = struct.unpack_from("<I", data, pos + 8)
        if masked_crc32c(data[pos:pos + 8]) != length_crc:
            raise ValueError(f"{path}: length CRC mismatch at byte {pos}")
        payload = data[pos + 12:pos + 12 + length]
        (payload_crc,) = struct.unpack_from("<I", data, pos + 12 + length)
        if masked_crc32c(payload) != payload_crc:
            raise ValueError(f"{path}: payload CRC mismatch at byte {pos}")
        yield payload
        pos += 16 + length


def varint(buf, pos):
    value, shift = 0, 0
    while True:
        b = buf[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return value, pos


def fields(buf):
    """Yields (field number, wire type, value) for one message; LEN values are bytes."""
    pos = 0
    while pos < len(buf):
        key, pos = varint(buf, pos)
        number, wire_type = key >> 3, key & 7
        if wire_type == 0:
            value, pos = varint(buf, pos)
        elif wire_type == 1:
            value, pos = buf[pos:pos + 8], pos + 8
        elif wire_type == 5:
            value, pos = buf[pos:pos + 4], pos + 4
        elif wire_type == 2:
            length, pos = varint(buf, pos)
            value, pos = buf[pos:pos + length], pos + length
        else:
            raise ValueError(f"unsupported wire type {wire_type}")
        yield number, wire_type, value


def int32(v):
    v &= 0xFFFFFFFF
    return v - (1 << 32) if v >= 1 << 31 else v


def repeated_ints(wire_type, value):
    if wire_type == 0:
        return [int32(value)]
    out, pos = [], 0
    while pos < len(value):
        v, pos = varint(value, pos)
        out.append(int32(v))
    return out


TRACK_TYPES = {0: "unset", 1: "vehicle", 2: "pedestrian", 3: "cyclist", 4: "other"}
MAP_KINDS = {3: "lane", 4: "road_line", 5: "road_edge", 7: "stop_sign", 8: "crosswalk", 9: "speed_bump", 10: "driveway"}


def summarize(payload):
    scenario_id, n_steps, current, sdc = "", 0, 0, None
    track_types = {k: 0 for k in ["vehicle", "pedestrian", "cyclist", "other", "unset"]}
    kinds = {k: 0 for k in MAP_KINDS.values()}
    n_tracks = n_map = 0
    ttp, ooi, lights = [], [], False
    for number, wire_type, value in fields(payload):
        if number == 1:
            n_steps += 1 if wire_type == 1 else len(value) // 8
        elif number == 2:
            n_tracks += 1
            object_type = 0
            for n, _, v in fields(value):
                if n == 2:
                    object_type = int32(v)
            track_types[TRACK_TYPES[object_type]] += 1
        elif number == 4:
            ooi.extend(repeated_ints(wire_type, value))
        elif number == 5:
            scenario_id = value.decode("utf-8")
        elif number == 6:
            sdc = int32(value)
        elif number == 7:
            if any(n == 1 for n, _, _ in fields(value)):
                lights = True
        elif number == 8:
            n_map += 1
            kind = None
            for n, _, _ in fields(value):
                if n in MAP_KINDS:
                    kind = MAP_KINDS[n]
            if kind:
                kinds[kind] += 1
        elif number == 10:
            current = int32(value)
        elif number == 11:
            index = 0
            for n, _, v in fields(value):
                if n == 1:
                    index = int32(v)
            ttp.append(index)
    return {
        "scenario_id": scenario_id,
        "n_steps": n_steps,
        "current_time_index": current,
        "n_tracks": n_tracks,
        "track_types": track_types,
        "n_map_features": n_map,
        "map_feature_kinds": kinds,
        "sdc_track_index": None if sdc is None or sdc == -1 else sdc,
        "tracks_to_predict": ttp,
        "objects_of_interest": ooi,
        "has_traffic_lights": lights,
    }


def main(paths):
    for path in paths:
        for payload in records(path):
            # `inspect --json` names each line's file first, as it was given.
            line = {"file": path, **summarize(payload)}
            print(json.dumps(line, separators=(",", ":")))


if __name__ == "__main__":
    main(sys.argv[1:])
