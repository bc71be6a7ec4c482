"""The adaptive-IOC study (Weng, Hashemi and Arami 2022): cost weights of 2D walking identified by
adaptive-reference inverse optimal control (:mod:`gaitflow.ioc.adaptive`) against a GA baseline
(:mod:`gaitflow.ioc.genetic`).

- :mod:`.walking`: the identified cost terms, the study's cost and tracking on the extension
  points of :func:`gaitflow.ocp.problems.build_gait_2d`, the built NLP (:class:`~.walking.WalkingIOC`)
  and the inner problems of the IOC loop and the GA;
- :mod:`.participants`: a participant's model pieces and task, passive joint torques;
- :mod:`.references`: reference gaits (synthetic or measured) and the reference table;
- :mod:`.stages`: the rules' stage functions (reference, eta grid, IOC, GA);
- :mod:`.report`: the study's tables and figures.
"""
