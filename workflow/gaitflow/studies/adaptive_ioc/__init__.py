"""gaitflow.studies.adaptive_ioc"""
