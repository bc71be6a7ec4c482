"""gaitflow.studies.tracking_formulations"""
