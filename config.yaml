# torquelimits configuration. Validated against workflow/schemas/config.schema.yaml at start-up.
# Paths are relative to the repository root.

results: results        # every output lands below this folder (git-ignored)
strict: false           # true: a bad clip fails the run instead of going to rejected_clips.parquet

# The built-in demo corpus (synthetic, made by torquelimits.demo_corpus from the seed).
demo:
  path: results/demo_corpus
  seed: 7
  frame_rate: 120.0
  duration_s: 6.0      # s per clip (at least 4: the jump and squat timelines need it)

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
    joint_map: auto         # skeleton family: auto-detected, a family name, or a map of your own (README)
    subjects: results/demo_corpus/subjects.csv   # optional: subject,height_m,mass_kg,gender
    shards: 2               # jobs per stage for this corpus (one per shard, never per clip)

# Body model: per-segment mass properties from a body mesh (issue 3).
body:
  density: 985.0                        # kg/m^3 (paper)
  cache_dir: results/cache/anny_bodies  # one evaluated body mesh per phenotype
  anny_data_dir: null                   # Anny's own model-data cache; null: $ANNY_CACHE_DIR or ~/.cache/anny
  voxel_size: 0.004                     # m: interior voxels that partition the mesh into segments

# Kinematics and rigid-body dynamics.
dynamics:
  cutoff_hz: 6.0          # zero-phase Butterworth low-pass (Hz): Winter's gait value, low end of 6-12 Hz
  filter_order: 2         # per pass; forward-backward doubles it (the standard 4th-order zero-lag filter)
  gravity: 9.81           # m/s^2 along -Z

# Contact detection and friction.
contacts:
  height_tol: 0.04        # m above the clip's estimated ground
  speed_tol: 0.5          # m/s (Ghoussayni et al. 2004 heel/toe threshold)
  ground_percentile: 5.0  # ground = this percentile of the per-frame lowest candidate point
  mu: 1.0                 # friction coefficient (paper)
  sides: 4                # friction-pyramid sides (paper)

# The per-frame contact QP (CasADi conic plugin, batched with Function.map).
qp:
  solver: daqp            # daqp (exact, default) | osqp (tight tolerances by default) | qpoases | proxqp
  eps: 1.0e-4             # weight of eps*||lambda||^2: makes the load split unique
  batch: 1024             # frames per mapped call
  solver_options: null    # null: the module's defaults for the solver
  force_tol: 0.1          # N: largest certified force error of a frame called "ok"
  infeasible_rtol: 0.1    # a frame whose contacts leave >10 % of the root wrench is "infeasible"

# Torque-limit grids, networks and the published package (issue 5).
limits:
  qp_status_used: [ok, no_contact]
  pool_mirrored_sides: false
  joints:                 # model joint -> kind and per-side canonical joint (see README, "Canonical joints")
    knee: {kind: hinge, sides: {left: knee_left, right: knee_right}}
    elbow: {kind: hinge, sides: {left: elbow_left, right: elbow_right}}
    hip: {kind: ball, sides: {left: hip_left, right: hip_right}}
    shoulder: {kind: ball, sides: {left: shoulder_left, right: shoulder_right}}
    ankle: {kind: ball, sides: {left: ankle_left, right: ankle_right}}
    wrist: {kind: ball, sides: {left: wrist_left, right: wrist_right}}
    spine_lower: {kind: ball, sides: {center: spine_lower}}
    spine_middle: {kind: ball, sides: {center: spine_middle}, optional: true}
    spine_upper: {kind: ball, sides: {center: spine_upper}, optional: true}
    neck_lower: {kind: ball, sides: {center: neck}, optional: true}
    neck_upper: {kind: ball, sides: {center: neck_upper}, optional: true}
  grid:
    angle_bins: 29
    velocity_bins: 24
    range_percentiles: [0.5, 99.5]
    top_fraction: 0.1
    count_threshold: 100
    top_k: 10
  training:
    samples_per_cell: 100
    validation_fraction: 0.2
    seed: 0
    max_epochs: 30
    patience: 5

model:
  name: torquelimits-demo
  version: 0.1.0
