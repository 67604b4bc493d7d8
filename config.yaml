# torquelimits configuration: the settings of this run. A key left out takes its default from
# src/torquelimits/core/config.schema.yaml (the one place defaults live; the README's table lists
# every key). The config is validated against that schema at start-up, which fills the defaults
# in. Paths are relative to the repository root.

results: results        # every output lands below this folder (git-ignored)

# The built-in demo corpus (synthetic, made by torquelimits.demo from the seed).
demo:
  path: results/demo_corpus
  seed: 7

# Corpora to ingest. Add entries to use your own data (see README, "Using another corpus").
corpora:
  - name: demo
    path: results/demo_corpus
    format: bvh             # bvh | amass
    length_unit: 0.056444   # m per file unit (CMU BVH: 0.0254 / 0.45)
    up_axis: y              # the file's vertical axis: y | z
    subjects: results/demo_corpus/subjects.csv   # optional: subject,height_m,mass_kg,gender
    shards: 2               # jobs per stage for this corpus (one per shard, never per clip)

# The published package: results/models/<name>/<version>/ (a version is never overwritten).
model:
  name: torquelimits-demo
  version: 0.1.0
