"""gaitflow.model"""
