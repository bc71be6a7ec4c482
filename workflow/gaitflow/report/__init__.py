"""gaitflow.report"""
