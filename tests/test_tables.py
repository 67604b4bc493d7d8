"""The inter-stage table schemas: conform() accepts exactly its schema and names what differs."""
from __future__ import annotations

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from torquelimits.core import tables
from torquelimits.dynamics.qp import QP_STATUSES
from torquelimits.limits.coordinates import REQUIRED_COLUMNS


def test_conform_names_missing_extra_and_mistyped_columns(tmp_path):
    good = pd.DataFrame({"clip_id": ["a"], "path": ["/x/a.bvh"], "reason": ["bad"]})
    assert tables.conform(good, tables.REJECTED_CLIPS, "t").schema.equals(tables.REJECTED_CLIPS)
    with pytest.raises(tables.TableSchemaError, match=r"t: missing columns \['reason'\], unexpected columns \['why'\]"):
        tables.conform(good.rename(columns={"reason": "why"}), tables.REJECTED_CLIPS, "t")
    arrow = pa.table({"clip_id": ["a"], "path": ["p"], "reason": pa.array([1], pa.int64())})
    with pytest.raises(tables.TableSchemaError, match="reason is int64, expected string"):
        tables.conform(arrow, tables.REJECTED_CLIPS, "t")
    path = tmp_path / "rejected.parquet"
    tables.write_table(good.iloc[:0], tables.REJECTED_CLIPS, path)  # an empty table keeps its columns
    assert pq.read_schema(path).remove_metadata().equals(tables.REJECTED_CLIPS)
    assert [p.name for p in tmp_path.iterdir()] == ["rejected.parquet"]  # no temporary left


def test_reader_columns_come_from_the_writer_schemas():
    assert set(REQUIRED_COLUMNS) <= set(tables.SAMPLES.names)
    assert set(tables.SAMPLES_STRING_COLUMNS) <= set(tables.SAMPLES.names)
    assert tables.SUMMARY_STATUSES == QP_STATUSES
