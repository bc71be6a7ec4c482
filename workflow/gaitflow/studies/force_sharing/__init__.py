"""gaitflow.studies.force_sharing"""
