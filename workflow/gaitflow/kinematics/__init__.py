"""gaitflow.kinematics"""
