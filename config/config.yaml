# gaitflow default configuration: the quick preset that `make run` uses.
# Every study runs at reduced size on the shipped data; config/full.yaml runs the published sizes.
# Validated against workflow/schemas/config.schema.yaml (defaults are filled in from there).

subjects: config/subjects.tsv

preprocess:
  rate_hz: 100.0              # common time base of trial.parquet (Hz)
  markers:
    lowpass_hz: 6.0           # zero-lag Butterworth cut-off (Hz); null = no filtering
    order: 4
    max_gap_s: 0.1            # longest marker gap filled by cubic spline (s); longer is an error
    edge_gaps: trim           # leading/trailing gaps: 'error' or 'trim' the trial to where all markers exist
  grf:
    lowpass_hz: 6.0
    order: 4
    contact_threshold_n: 20.0 # below this vertical force a plate is unloaded: force 0, COP held
  emg:
    lowpass_hz: null          # shipped EMG is already an envelope
    order: 4
  coordinates:                # from an earlier IK (subjects without markers)
    lowpass_hz: null          # inverse dynamics filters coordinates itself
    order: 4
  # Optional in markers, grf, emg and coordinates (docs/foundation.md, "Reading lab files"):
  #   accept_frame_count_mismatch: false  # true: a header row count (NumFrames, nRows) that disagrees with
  #                                       # the complete rows is a warning, not a truncated-file error
  # and in grf, emg and coordinates:
  #   max_gap_s: 0.05                     # longest gap of missing samples filled (s); default markers.max_gap_s
  #   edge_gaps: error                    # missing samples at the file's start or end: 'error' or 'trim'
  c3d:
    lab_frame: z_up           # C3D lab frame (x forward, y left, z up) -> OpenSim (y up, z right)
  events:
    threshold_n: 20.0         # vertical GRF threshold for heel strike / toe off (N)
    min_contact_s: 0.1
    min_swing_s: 0.1
  cycles:
    side: r                   # cycles run from heel strike to heel strike of this foot
    n_points: 101             # samples per normalised cycle (0..100 %)

kinematics:
  id:
    convention: opensim       # as OpenSim's ID tool: coordinates filtered at lowpass_hz, ground reactions as
                              # recorded; filtered_grf: ground reactions as preprocess.grf filters them
                              # (both at one cut-off, Kristianslund et al. 2012); see docs/foundation.md
    lowpass_hz: 6.0           # coordinates' cut-off (Hz), OpenSim's lowpass_cutoff_frequency_for_coordinates

muscles:
  frame_step: 2               # quick preset: every 2nd IK frame for lengths and moment arms
  polynomial_order: 5
  samples: 150

engine_reference:
  track_3d:
    window: right_cycle       # the first right gait cycle (heel strike to heel strike, GRF events)
    n_intervals: 10           # quick preset; the full preset (config/full.yaml, the default) has 50
    compile: false            # quick preset: at 10 intervals the C compile (~45-95 s) costs more than it saves (solve ~12 s either way)

studies:
  tracking_formulations:
    enabled: true
    window_s: 0.3             # quick preset: first 0.3 s of the gait cycle, 8 intervals
    n_intervals: 8
    compile: false            # quick preset: 17-point NLPs solve as fast in CasADi's virtual machine; no 25 s compile per job
    max_iter: 500
  force_sharing:
    enabled: true
    max_cycles: 2             # quick preset: 2 cycles, every 5 % of the cycle, vertices-only grid
    percent_step: 5
    bilevel: {resolution: 1, n_starts: 1, max_iter: 6}
    references: [consistent, inconsistent]
    emg_informed:             # EMG-informed reference (not measured forces): CEINMS hybrid mode on the calibrated subject
      ceinms_s06:
        calibrated_subject: data/ceinms_rt_subject06_walk45/subjectCalibrated.xml
        emg: data/ceinms_rt_subject06_walk45/walk45/emgFilt.sto
    muscles:                  # the study's 35 muscles where the model has them (34 in each model)
      ceinms_s06: [add_brev_r, add_long_r, add_mag1_r, add_mag2_r, add_mag3_r, glut_max1_r, glut_max2_r,
                   glut_max3_r, glut_med1_r, glut_med2_r, glut_med3_r, glut_min1_r, glut_min2_r, glut_min3_r,
                   iliacus_r, psoas_r, semimem_r, semiten_r, bifemlh_r, bifemsh_r, rect_fem_r, vas_med_r,
                   vas_int_r, vas_lat_r, lat_gas_r, med_gas_r, tib_ant_r, tib_post_r, per_brev_r, per_long_r,
                   per_tert_r, soleus_r, ext_dig_r, flex_dig_r]   # gait2392: adductor magnus in 3 parts
      rajagopal_walk: [addbrev_r, addlong_r, addmagDist_r, addmagIsch_r, addmagMid_r, addmagProx_r, glmax1_r,
                       glmax2_r, glmax3_r, glmed1_r, glmed2_r, glmed3_r, glmin1_r, glmin2_r, glmin3_r, iliacus_r,
                       psoas_r, semimem_r, semiten_r, bflh_r, bfsh_r, recfem_r, vasmed_r, vasint_r, vaslat_r,
                       gaslat_r, gasmed_r, tibant_r, tibpost_r, perbrev_r, perlong_r, soleus_r, edl_r,
                       fdl_r]   # Rajagopal 2016: no peroneus tertius
  adaptive_ioc:
    enabled: true
    cohort: null              # all ten SYNTHETIC participants
    ioc:
      max_iterations: 50      # quick preset: 50 updates per participant (full: 100)
    synthetic:
      max_iterations: 100
    ga:
      population: 10          # quick preset: 10 x 2 generations (full: 40, run to convergence)
      generations: 2
    feet:
      model: four_spheres     # quick preset: the shipped 2D feet (full: mtp_six_spheres, the paper's; docs/adaptive_ioc)

solver:
  ipopt:
    tol: 1.0e-6
    max_iter: 3000
    linear_solver: mumps
    mu_strategy: adaptive
