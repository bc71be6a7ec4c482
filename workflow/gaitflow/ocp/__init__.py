"""gaitflow.ocp"""
