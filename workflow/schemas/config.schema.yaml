$schema: "https://json-schema.org/draft/2020-12/schema"
title: gaitflow configuration (config/config.yaml)
description: >
  Studies, preprocessing and solver settings. Defaults are filled in from this schema,
  so a config file only needs the keys it changes.
type: object
additionalProperties: false
properties:
  subjects:
    type: string
    description: subject sheet (TSV), path relative to the workflow directory
    default: config/subjects.tsv
  preprocess:
    type: object
    additionalProperties: false
    default: {}
    properties:
      rate_hz:
        type: number
        exclusiveMinimum: 0
        default: 100.0
        description: sampling rate of the common time base of trial.parquet (Hz)
      markers:
        type: object
        additionalProperties: false
        default: {}
        properties:
          lowpass_hz: {type: ["number", "null"], exclusiveMinimum: 0, default: 6.0}
          order: {type: integer, minimum: 1, maximum: 8, default: 4}
          max_gap_s: {type: number, minimum: 0, default: 0.1}
          edge_gaps: {enum: [error, trim], default: trim}
      grf:
        type: object
        additionalProperties: false
        default: {}
        properties:
          lowpass_hz: {type: ["number", "null"], exclusiveMinimum: 0, default: 6.0}
          order: {type: integer, minimum: 1, maximum: 8, default: 4}
          contact_threshold_n: {type: number, minimum: 0, default: 20.0}
      emg:
        type: object
        additionalProperties: false
        default: {}
        properties:
          lowpass_hz: {type: ["number", "null"], exclusiveMinimum: 0, default: null}
          order: {type: integer, minimum: 1, maximum: 8, default: 4}
      coordinates:
        type: object
        additionalProperties: false
        default: {}
        description: coordinates from an earlier IK; inverse dynamics filters them itself, so off by default
        properties:
          lowpass_hz: {type: ["number", "null"], exclusiveMinimum: 0, default: null}
          order: {type: integer, minimum: 1, maximum: 8, default: 4}
      c3d:
        type: object
        additionalProperties: false
        default: {}
        description: how C3D trials are turned into OpenSim-frame markers and per-foot ground reactions
        properties:
          lab_frame:
            enum: [z_up, y_up]
            default: z_up
            description: "z_up: lab x forward, y left, z up (most labs), rotated to OpenSim y up; y_up: already OpenSim"
          foot_markers:
            type: object
            additionalProperties: false
            description: markers that assign each loaded force-plate bout to the nearest foot
            default:
              r: [R.Heel, RHEE, R_Heel, RCAL, R.Toe, RTOE]
              l: [L.Heel, LHEE, L_Heel, LCAL, L.Toe, LTOE]
            properties:
              r: {type: array, items: {type: string}, minItems: 1}
              l: {type: array, items: {type: string}, minItems: 1}
      events:
        type: object
        additionalProperties: false
        default: {}
        properties:
          threshold_n: {type: number, exclusiveMinimum: 0, default: 20.0}
          min_contact_s: {type: number, minimum: 0, default: 0.1}
          min_swing_s: {type: number, minimum: 0, default: 0.1}
      cycles:
        type: object
        additionalProperties: false
        default: {}
        properties:
          side: {enum: [r, l], default: r}
          n_points: {type: integer, minimum: 2, default: 101}
  model:
    type: object
    additionalProperties: false
    default: {}
    description: model import and scaling (rule scale_model)
    properties:
      preserve_mass_distribution: {type: boolean, default: true}
      specific_tension_pa: {type: number, exclusiveMinimum: 0, default: 600000.0, description: "muscle specific tension for Handsfield forces (Pa)"}
      max_isometric_force:
        type: object
        additionalProperties: false
        default: {}
        description: "per study: 'model' keeps the generic model's forces, 'handsfield' derives them from height and mass (Handsfield et al. 2014)"
        properties:
          tracking_formulations: {enum: [model, handsfield], default: model}
          force_sharing: {enum: [model, handsfield], default: model}
          adaptive_ioc: {enum: [model, handsfield], default: handsfield}
  kinematics:
    type: object
    additionalProperties: false
    default: {}
    properties:
      ik:
        type: object
        additionalProperties: false
        default: {}
        properties:
          tolerance: {type: number, exclusiveMinimum: 0, default: 1.0e-10, description: "least-squares xtol/ftol/gtol"}
          max_iterations: {type: integer, minimum: 1, default: 200, description: "function evaluations per frame"}
      id:
        type: object
        additionalProperties: false
        default: {}
        properties:
          lowpass_hz: {type: ["number", "null"], exclusiveMinimum: 0, default: 6.0, description: "coordinate filter before differentiation (Hz)"}
          order: {type: integer, minimum: 1, maximum: 8, default: 4}
  muscles:
    type: object
    additionalProperties: false
    default: {}
    description: muscle geometry over the motion and its polynomial surrogates (rule muscle_geometry)
    properties:
      frame_step: {type: integer, minimum: 1, default: 1, description: "use every n-th IK frame"}
      polynomial_order: {type: integer, minimum: 1, maximum: 9, default: 5}
      samples: {type: integer, minimum: 0, default: 300, description: "random coordinate samples for the fit"}
      margin: {type: number, minimum: 0, default: 0.1, description: "widening of the motion's coordinate box (rad/m)"}
      seed: {type: integer, default: 0}
  collocation:
    type: object
    additionalProperties: false
    default: {}
    description: the engine's reference problems (rules track_2d, ...)
    properties:
      track_2d:
        type: object
        additionalProperties: false
        default: {}
        properties:
          n_intervals: {type: integer, minimum: 2, default: 25}
          scheme: {enum: [trapezoidal, hermite-simpson], default: hermite-simpson}
          optimal_torque: {type: number, exclusiveMinimum: 0, default: 150.0, description: "N m per unit control"}
          weights:
            type: object
            additionalProperties: false
            default: {}
            properties:
              w_q: {type: number, minimum: 0, default: 10.0}
              w_grf: {type: number, minimum: 0, default: 1.0}
              w_effort: {type: number, minimum: 0, default: 0.1}
  studies:
    type: object
    additionalProperties: false
    default: {}
    properties:
      tracking_formulations:
        type: object
        default: {}
        properties:
          enabled: {type: boolean, default: true}
      force_sharing:
        type: object
        default: {}
        properties:
          enabled: {type: boolean, default: true}
      adaptive_ioc:
        type: object
        default: {}
        properties:
          enabled: {type: boolean, default: true}
  solver:
    type: object
    default: {}
    properties:
      ipopt:
        type: object
        default: {}
        properties:
          tol: {type: number, exclusiveMinimum: 0, default: 1.0e-6}
          max_iter: {type: integer, minimum: 1, default: 3000}
          linear_solver: {type: string, default: mumps}
          mu_strategy: {enum: [adaptive, monotone], default: adaptive}
