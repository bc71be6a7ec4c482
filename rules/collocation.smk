# Stage: collocation. Rules arrive with their issue (see README, 'Status').


# Study target: tracking_formulations (Febrer-Nafria et al. 2020). Until the study's stages land,
# the target builds the real preprocessing of its subjects.
rule tracking_formulations:
    input:
        preprocess_targets("tracking_formulations"),
        kinematics_targets("tracking_formulations"),
