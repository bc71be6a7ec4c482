# Study target: force_sharing (Becanovic et al. 2022). Until the study's stages land, the target
# builds the real per-subject stages: preprocessing, models, IK and ID.


rule force_sharing:
    input:
        preprocess_targets("force_sharing"),
        kinematics_targets("force_sharing"),
