#!/usr/bin/env python3
"""Checks an EDS file with the python `canopen` package, an implementation
of CiA 306 that this project did not write: the file must import without
error, and every object in it must match the table the Rust side expects
(and nothing more).

usage: check_canopen_eds.py EDS NODE_ID EXPECTED.tsv

EXPECTED.tsv (written by tests/canopen_eds.rs from the Rust table), one
sub-object per line, tab-separated:
  index sub kind object_name sub_name data_type access pdo default low high
with numbers in decimal, `-` for no limit, and the default of a
node-relative object already resolved for NODE_ID.
Exit 0 when all match, 1 with one line per mismatch otherwise.
"""
import sys
import logging

import canopen
from canopen import objectdictionary as odmod


def main():
    eds, node_id, expected_path = sys.argv[1], int(sys.argv[2], 0), sys.argv[3]
    # A warning while importing (an unknown data type, a missing section)
    # is as much a failure as an exception.
    warnings = []

    class Collect(logging.Handler):
        def emit(self, record):
            if record.levelno >= logging.WARNING:
                warnings.append(record.getMessage())

    logging.getLogger("canopen").addHandler(Collect())
    od = canopen.import_od(eds, node_id)
    errors = [f"import warning: {w}" for w in warnings]
    seen = set()
    kinds = {"var": odmod.ODVariable, "array": odmod.ODArray, "record": odmod.ODRecord}
    with open(expected_path) as f:
        for line in f:
            (index, sub, kind, obj_name, sub_name, data_type, access, pdo,
             default, low, high) = line.rstrip("\n").split("\t")
            index, sub, data_type = int(index), int(sub), int(data_type)
            where = f"{index:#06x}:{sub:02x}"
            seen.add((index, sub))
            if index not in od:
                errors.append(f"{where}: missing from the EDS")
                continue
            obj = od[index]
            if not isinstance(obj, kinds[kind]):
                errors.append(f"{where}: object is {type(obj).__name__}, expected {kind}")
                continue
            if obj.name != obj_name:
                errors.append(f"{where}: object name {obj.name!r} != {obj_name!r}")
            if kind == "var":
                var = obj
            else:
                if sub not in obj:
                    errors.append(f"{where}: sub-index missing")
                    continue
                var = obj[sub]
            if var.name != sub_name:
                errors.append(f"{where}: name {var.name!r} != {sub_name!r}")
            if var.data_type != data_type:
                errors.append(f"{where}: data type {var.data_type:#x} != {data_type:#x}")
            if var.access_type != access:
                errors.append(f"{where}: access {var.access_type} != {access}")
            if bool(var.pdo_mappable) != (pdo == "1"):
                errors.append(f"{where}: PDO mapping {var.pdo_mappable} != {pdo}")
            is_text = data_type in (canopen.objectdictionary.datatypes.VISIBLE_STRING,)
            want = default if is_text else int(default)
            if var.default != want:
                errors.append(f"{where}: default {var.default!r} != {want!r}")
            for attr, text in (("min", low), ("max", high)):
                want = None if text == "-" else int(text)
                if getattr(var, attr) != want:
                    errors.append(f"{where}: {attr} {getattr(var, attr)!r} != {want!r}")
    for index in od:
        obj = od[index]
        subs = [0] if isinstance(obj, odmod.ODVariable) else list(obj)
        for sub in subs:
            if (index, sub) not in seen:
                errors.append(f"{index:#06x}:{sub:02x}: in the EDS but not in the table")
    for e in errors:
        print(f"{eds}: {e}")
    print(f"{eds}: {len(seen)} sub-objects checked with canopen {canopen.__version__}, "
          f"{len(errors)} mismatches")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
