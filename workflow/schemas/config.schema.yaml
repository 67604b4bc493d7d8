$schema: "https://json-schema.org/draft/2020-12/schema"
description: Configuration of the torquelimits workflow (config.yaml).
type: object
additionalProperties: false
required: [results, strict, demo, corpora, body, dynamics, contacts, qp, limits, model]
properties:
  results:
    type: string
    description: Folder below which every output is written.
  strict:
    type: boolean
    description: A bad clip fails the run (true) or is listed in the rejected-clips table (false).
  demo:
    type: object
    additionalProperties: false
    required: [path, seed, frame_rate, duration_s]
    properties:
      path: {type: string, description: Where the demo corpus is generated.}
      seed: {type: integer, minimum: 0}
      frame_rate: {type: number, exclusiveMinimum: 0, maximum: 1000}
      duration_s: {type: number, minimum: 4, maximum: 60, description: Length of each demo clip (s).}
  corpora:
    type: array
    minItems: 1
    items:
      type: object
      additionalProperties: false
      required: [name, path, format, shards]
      properties:
        name: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
        path: {type: string}
        format: {enum: [bvh, amass, asf], description: "bvh, amass (.npz) or asf (.amc clips with their .asf skeleton)."}
        length_unit: {type: number, exclusiveMinimum: 0, default: 1.0, description: m per file length unit (BVH).}
        up_axis: {enum: [y, z, auto], default: y, description: "File axis that points up (BVH, ASF); auto: the axis the body stands along."}
        frame_rate: {type: [number, "null"], exclusiveMinimum: 0, default: null}
        drop_first_frame: {enum: [auto, true, false], default: auto}
        body_model: {type: [string, "null"], default: null, description: SMPL-family model file (AMASS).}
        skeleton: {type: [string, "null"], default: null, description: "ASF skeleton file (asf; null: <subject>.asf beside each clip)."}
        joint_map:
          description: "Skeleton family (auto = detect from the hierarchy) or {base, joints: {file joint: canonical joint or null}}."
          default: auto
          oneOf:
            - {enum: [auto, none, cmu_cgspeed, cmu_daz, bandai_namco, reallusion_cc, lafan1, mixamo, motionbuilder, cmu_asf, smpl, canonical]}
            - type: object
              additionalProperties: false
              properties:
                base: {enum: [auto, none, cmu_cgspeed, cmu_daz, bandai_namco, reallusion_cc, lafan1, mixamo, motionbuilder, cmu_asf, smpl, canonical]}
                joints: {type: object, additionalProperties: {type: [string, "null"]}}
        subjects: {type: [string, "null"], default: null, description: "CSV: subject,height_m,mass_kg,gender."}
        shards: {type: integer, minimum: 1, maximum: 10000}
  body:
    type: object
    additionalProperties: false
    required: [density]
    properties:
      density: {type: number, exclusiveMinimum: 0, description: Tissue density (kg/m^3).}
      cache_dir: {type: string, description: Cache of evaluated body meshes.}
      anny_data_dir: {type: [string, "null"], description: Anny's model-data cache (null = its default).}
      voxel_size: {type: number, exclusiveMinimum: 0, maximum: 0.05, description: Voxel edge (m) of the interior partition into segments.}
  dynamics:
    type: object
    additionalProperties: false
    required: [cutoff_hz, gravity]
    properties:
      cutoff_hz: {type: [number, "null"], exclusiveMinimum: 0, description: Zero-phase low-pass cutoff (Hz); null = unfiltered.}
      filter_order: {type: integer, minimum: 1, maximum: 8, description: Butterworth order of one pass (the zero-phase filter doubles it).}
      gravity: {type: number, exclusiveMinimum: 0, description: m/s^2, acting along -Z.}
  contacts:
    type: object
    additionalProperties: false
    required: [height_tol, speed_tol, mu, sides]
    properties:
      height_tol: {type: number, exclusiveMinimum: 0, description: m above the clip's ground height.}
      speed_tol: {type: number, exclusiveMinimum: 0, description: m/s.}
      mu: {type: number, exclusiveMinimum: 0, description: Friction coefficient.}
      sides: {type: integer, minimum: 3, description: Sides of the friction pyramid.}
      ground_percentile: {type: number, minimum: 0, maximum: 50, description: Percentile of the per-frame lowest point taken as the ground.}
  qp:
    type: object
    additionalProperties: false
    required: [solver, eps, batch]
    properties:
      solver: {enum: [daqp, osqp, qpoases, proxqp], description: CasADi conic plugin.}
      eps: {type: number, exclusiveMinimum: 0, description: Regulariser weight of ||lambda||^2.}
      batch: {type: integer, minimum: 1, description: Frames per mapped CasADi call.}
      solver_options: {type: [object, "null"], default: null, description: Options passed to the plugin (null = module defaults).}
      force_tol: {type: number, exclusiveMinimum: 0, description: Largest certified force error (N) of a solved frame.}
      infeasible_rtol: {type: number, minimum: 0, description: Unexplained share of the root wrench above which a frame is infeasible.}
  limits:
    type: object
    additionalProperties: false
    properties:
      package_name: {type: [string, "null"], description: null = model.name.}
      package_version: {type: [string, "null"], description: null = model.version.}
      models_dir: {type: [string, "null"], description: null = <results>/models.}
      qp_status_used:
        type: array
        items: {enum: [ok, no_contact, infeasible]}
        description: QP statuses whose frames feed the limits.
      pool_mirrored_sides: {type: boolean, description: Model left and right together (side "pooled").}
      joints:
        type: object
        description: Model joint -> kind (hinge | ball) and per-side canonical joint names (knee_left, ...); replaces the default set.
        additionalProperties:
          type: object
          additionalProperties: false
          required: [kind, sides]
          properties:
            kind: {enum: [hinge, ball]}
            sides: {type: object, additionalProperties: {type: string}}
            optional: {type: boolean, default: false, description: Skip the joint when no corpus has it.}
      grid:
        type: object
        additionalProperties: false
        properties:
          angle_bins: {type: integer, minimum: 2}
          velocity_bins: {type: integer, minimum: 2}
          range_percentiles: {type: array, items: {type: number, minimum: 0, maximum: 100}, minItems: 2, maxItems: 2}
          explicit_ranges: {type: object, description: "joint -> {angle: [lo, hi], velocity: [lo, hi]}"}
          top_fraction: {type: number, exclusiveMinimum: 0, maximum: 1}
          count_threshold: {type: integer, minimum: 1}
          top_k: {type: integer, minimum: 1}
      training:
        type: object
        additionalProperties: false
        properties:
          samples_per_cell: {type: integer, minimum: 1}
          validation_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          seed: {type: integer, minimum: 0}
          hidden_upper: {type: array, items: {type: integer, minimum: 1}}
          hidden_lower: {type: array, items: {type: integer, minimum: 1}}
          hidden_magnitude: {type: array, items: {type: integer, minimum: 1}}
          learning_rate: {type: number, exclusiveMinimum: 0}
          batch_size: {type: integer, minimum: 1}
          max_epochs: {type: integer, minimum: 1}
          patience: {type: integer, minimum: 1}
          lr_decay_factor: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          lr_decay_patience: {type: integer, minimum: 0}
          onnx_opset: {type: integer, minimum: 13}
          onnx_tolerance_nm: {type: number, exclusiveMinimum: 0}
      plots:
        type: object
        additionalProperties: false
        properties:
          max_points: {type: integer, minimum: 0}
          dpi: {type: integer, minimum: 30}
  model:
    type: object
    additionalProperties: false
    required: [name, version]
    properties:
      name: {type: string, pattern: "^[A-Za-z0-9._-]+$"}
      version: {type: string, pattern: "^[0-9]+\\.[0-9]+\\.[0-9]+([.-][A-Za-z0-9]+)*$"}
