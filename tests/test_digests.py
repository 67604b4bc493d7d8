"""The digests writers record beside their outputs and the checks their readers make (core/digests.py)."""

from __future__ import annotations

import json
import os

import pytest

from torquelimits.core.digests import (FOLDER_DIGESTS, IntermediateDigestError, file_sha256, hash_record_path,
                                       read_hash_record, recorded_sha256, verify_folder_digests, verify_recorded,
                                       write_folder_digests, write_hash_record)


def test_a_file_changed_after_its_record_stops_its_reader_with_the_file_and_the_rebuild_named(tmp_path):
    path = tmp_path / "motions" / "shard0.arrow"
    path.parent.mkdir()
    path.write_bytes(bytes(range(256)) * 64)
    sha = write_hash_record(path, writer="ingest")
    assert read_hash_record(path).writer == "ingest" and verify_recorded(path) == sha == file_sha256(path)
    # One flipped bit, size and mtime kept (``touch -r``): only hashing the bytes finds it.
    info = path.stat()
    data = bytearray(path.read_bytes())
    data[5000] ^= 0x01
    path.write_bytes(bytes(data))
    os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))
    assert recorded_sha256(path) == sha  # what a job that only needs the digest takes ...
    with pytest.raises(IntermediateDigestError) as error:  # ... and what a reader refuses
        verify_recorded(path)
    message = str(error.value)
    assert message.startswith(f"{path}: its bytes do not match the SHA-256 that rule ingest recorded in "
                              f"{hash_record_path(path)}")
    assert f"recorded SHA-256 {sha[:16]}" in message
    assert f"`snakemake --forcerun {path}`" in message and "(the job of rule ingest that writes it," in message
    # A truncated file is refused on its size, before hashing.
    path.write_bytes(bytes(data[:100]))
    with pytest.raises(IntermediateDigestError, match=r"100 bytes; recorded 16384 bytes"):
        verify_recorded(path)


def test_a_reader_refuses_a_file_without_a_readable_record(tmp_path):
    path = tmp_path / "segments.parquet"
    path.write_bytes(b"body table")
    with pytest.raises(IntermediateDigestError, match=r"segments\.parquet: no digest record .*segments\.parquet\.sha256"
                                                      r".*--forcerun .*the job of rule body_merge"):
        verify_recorded(path, writer="body_merge")
    hash_record_path(path).write_text("not a record\n")
    with pytest.raises(IntermediateDigestError, match="no digest record"):
        verify_recorded(path)
    write_hash_record(path)  # no writer given: two fields, as the samples records always had
    assert hash_record_path(path).read_text() == f"10\t{file_sha256(path)}\n"
    assert verify_recorded(path, writer="body_merge") == file_sha256(path)


def test_a_folder_output_is_checked_file_by_file_against_its_digests(tmp_path):
    job = tmp_path / "jobs" / "0"
    (job / "knee").mkdir(parents=True)
    (job / "knee" / "grids.parquet").write_bytes(b"grid")
    (job / "knee" / "knee_left_flexion.onnx").write_bytes(b"onnx")
    (job / ".snakemake_timestamp").write_text("")  # Snakemake's marker of a folder output: not recorded
    recorded = write_folder_digests(job, writer="limits_joints")
    assert sorted(recorded) == ["knee/grids.parquet", "knee/knee_left_flexion.onnx"]
    assert json.loads((job / FOLDER_DIGESTS).read_text())["writer"] == "limits_joints"
    assert verify_folder_digests(job) == {job / name: sha for name, sha in recorded.items()}
    (job / "knee" / "grids.parquet").write_bytes(b"GRID")
    (job / "knee" / "extra.onnx").write_bytes(b"x")
    (job / "knee" / "knee_left_flexion.onnx").unlink()
    with pytest.raises(IntermediateDigestError) as error:
        verify_folder_digests(job)
    message = str(error.value)
    for problem in (f"{job}/knee/knee_left_flexion.onnx: missing", f"{job}/knee/extra.onnx: not in the record",
                    f"{job}/knee/grids.parquet: SHA-256 "):
        assert problem in message
    assert f"recorded in {job / FOLDER_DIGESTS}" in message and f"--forcerun {job}`" in message
    (job / FOLDER_DIGESTS).unlink()
    with pytest.raises(IntermediateDigestError, match="no readable digest record"):
        verify_folder_digests(job, writer="limits_joints")
