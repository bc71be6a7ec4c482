"""gaitflow.studies: one package per study (its problems, stages and report), built on the engine
(gaitflow.ocp, gaitflow.ioc) and the foundation. Nothing outside this package imports it."""
