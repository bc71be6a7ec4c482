"""gaitflow.muscles"""
