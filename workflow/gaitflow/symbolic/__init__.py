"""gaitflow.symbolic"""
