"""gaitflow.studies.engine_reference"""
