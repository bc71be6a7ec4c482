"""gaitflow.ioc"""
