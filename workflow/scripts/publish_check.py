"""Snakemake script: check, before any network is trained, that the package can be published.

The version's folder must be writable and must not already hold a version with other
content (:func:`torquelimits.package.publish.prepare_publish`). Inputs: ``samples`` and
``manifests`` (their hashes are part of the package identity); params: ``limits`` and
``config``. Output: ``snakemake.output.check``, the checked target as JSON; the per-joint
training jobs wait for it.
"""

import logging
import shutil
from pathlib import Path

import pandas as pd

from torquelimits.core.atomic import write_json
from torquelimits.package.publish import package_target, prepare_publish

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
target = package_target(dict(snakemake.params.limits), dict(snakemake.params.config),
                        [pd.read_parquet(p) for p in snakemake.input.manifests],
                        [Path(p) for p in snakemake.input.samples])
shutil.rmtree(prepare_publish(target.destination, target.identity()), ignore_errors=True)
write_json(snakemake.output.check, {"destination": str(target.destination), "name": target.name,
                                    "version": target.version, "inputs": target.inputs})
logging.info("package %s %s can be published at %s", target.name, target.version, target.destination)
