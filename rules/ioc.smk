# Stage: ioc. Rules arrive with their issue (see README, 'Status').


# Study target: adaptive_ioc (Weng et al. 2022). Until the study's stages land, the target builds
# the real preprocessing of its subjects with recorded gait (the cohort is synthetic).
rule adaptive_ioc:
    input:
        preprocess_targets("adaptive_ioc"),
        kinematics_targets("adaptive_ioc"),
