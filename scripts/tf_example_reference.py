#!/usr/bin/env python3
"""Independent reference values of a WOMD tf.Example record (the official
`motion_data_one_example.tfrecord`), for the Rust reader's test
(crates/scene/tests/real_files.rs, `tf_example_file_reads_as_a_scenario`).

Not part of CI and not needed to build or test the repository. It parses the record with
protobuf classes compiled here from TensorFlow's published Example schema
(example.proto / feature.proto), with no TensorFlow and no code of this project, then
applies the tf.Example field layout of the WOMD documentation directly. Set up a virtual
environment outside the repository:

    python3 -m venv ~/.venvs/wod && ~/.venvs/wod/bin/pip install grpcio-tools

    tf_example_reference.py FILE.tfrecord    # prints one JSON object
"""

import importlib
import json
import os
import struct
import sys
import tempfile

try:
    from grpc_tools import protoc
except ImportError:
    print("tf_example_reference.py needs grpcio-tools; see the top of this file", file=sys.stderr)
    sys.exit(0)

SCHEMA = """
syntax = "proto3";
package tfref;
message BytesList { repeated bytes value = 1; }
message FloatList { repeated float value = 1 [packed = true]; }
message Int64List { repeated int64 value = 1 [packed = true]; }
message Feature { oneof kind { BytesList bytes_list = 1; FloatList float_list = 2; Int64List int64_list = 3; } }
message Features { map<string, Feature> feature = 1; }
message Example { Features features = 1; }
"""


def load_schema():
    d = tempfile.mkdtemp()
    with open(os.path.join(d, "tfref.proto"), "w") as f:
        f.write(SCHEMA)
    if protoc.main(["protoc", f"-I{d}", f"--python_out={d}", os.path.join(d, "tfref.proto")]) != 0:
        sys.exit("protoc failed")
    sys.path.insert(0, d)
    return importlib.import_module("tfref_pb2")


def records(path):
    with open(path, "rb") as f:
        while True:
            head = f.read(12)
            if not head:
                return
            (n,) = struct.unpack("<Q", head[:8])
            payload = f.read(n)
            f.read(4)
            yield payload


def values(ex, key):
    feat = ex.features.feature[key]
    kind = feat.WhichOneof("kind")
    return list(getattr(feat, kind).value)


def main():
    pb = load_schema()
    path = sys.argv[1]
    ex = pb.Example()
    ex.ParseFromString(next(records(path)))
    v = lambda k: values(ex, k)
    ids = v("state/id")
    agents = [i for i, x in enumerate(ids) if x != -1]
    steps = {"past": 10, "current": 1, "future": 80}

    def state(i, field):
        out = []
        for part, n in steps.items():
            out += v(f"state/{part}/{field}")[i * n:(i + 1) * n]
        return out

    first = agents[0]
    valid_first = state(first, "valid")
    tr = {}
    rg_ids, rg_type, rg_valid = v("roadgraph_samples/id"), v("roadgraph_samples/type"), v("roadgraph_samples/valid")
    features = {}
    for i, (fid, t, ok) in enumerate(zip(rg_ids, rg_type, rg_valid)):
        if ok:
            features.setdefault(fid, [t, 0])[1] += 1
    by_type = {}
    for t, n in features.values():
        by_type[str(t)] = by_type.get(str(t), 0) + 1
    lights_now = [(int(i), int(s)) for i, s, ok in zip(v("traffic_light_state/current/id"), v("traffic_light_state/current/state"),
                                                        v("traffic_light_state/current/valid")) if ok]
    ts = state(first, "timestamp_micros")
    out = {
        "scenario_id": v("scenario/id")[0].decode(),
        "n_agents": len(agents),
        "types": {str(t): sum(1 for i in agents if v("state/type")[i] == t) for t in sorted(set(v("state/type")[i] for i in agents))},
        "sdc_id": int(ids[[i for i, x in enumerate(v("state/is_sdc")) if x][0]]),
        "tracks_to_predict_ids": [int(ids[i]) for i, x in enumerate(v("state/tracks_to_predict")) if x > 0],
        "objects_of_interest_ids": [int(ids[i]) for i, x in enumerate(v("state/objects_of_interest")) if x > 0],
        "first_agent": {
            "id": int(ids[first]),
            "n_valid": sum(1 for x in valid_first if x > 0),
            "x_at_10": state(first, "x")[10], "y_at_10": state(first, "y")[10],
            "heading_at_10": state(first, "bbox_yaw")[10], "vx_at_10": state(first, "velocity_x")[10],
            "length_at_10": state(first, "length")[10],
            "x_at_90": state(first, "x")[90], "valid_at_90": valid_first[90],
            "timestamps_micros_0_10_90": [ts[0], ts[10], ts[90]],
        },
        "roadgraph_valid_samples": sum(1 for x in rg_valid if x),
        "roadgraph_features_by_type": by_type,
        "traffic_lights_now": lights_now,
        "traffic_light_states_valid": sum(1 for p in ("past", "current", "future") for x in v(f"traffic_light_state/{p}/valid") if x),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
