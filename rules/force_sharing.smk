# Study target: force_sharing (Becanovic et al. 2022). Until the study's stages land, the target
# builds the real preprocessing of its subjects.


rule force_sharing:
    input:
        preprocess_targets("force_sharing"),
