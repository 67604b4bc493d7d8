# torquelimits configuration. Validated against workflow/schemas/config.schema.yaml at start-up.
# Paths are relative to the repository root.

results: results        # every output lands below this folder (git-ignored)
strict: false           # true: a bad clip fails the run instead of going to rejected_clips.parquet

# The built-in demo corpus (synthetic, made by torquelimits.demo_corpus from the seed).
demo:
  path: results/demo_corpus
  seed: 7
  frame_rate: 120.0

# Corpora to ingest. Add entries to use your own data (see README, "Using another corpus").
corpora:
  - name: demo
    path: results/demo_corpus
    format: bvh             # bvh | amass
    length_unit: 0.056444   # m per file unit (CMU BVH: 0.0254 / 0.45)
    up_axis: y              # the file's vertical axis: y | z
    frame_rate: null        # null: from the file; a number overrides it (Hz)
    drop_first_frame: auto  # auto | true | false: a reference pose in frame 0
    body_model: null        # AMASS only: SMPL-family model file (.npz or .pkl)
    subjects: results/demo_corpus/subjects.csv   # optional: subject,height_m,mass_kg,gender
    shards: 2               # jobs per stage for this corpus (one per shard, never per clip)
