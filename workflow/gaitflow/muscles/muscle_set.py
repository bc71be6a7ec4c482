"""The muscle set of an .osim model as XML: the one reader behind paths, Hill parameters and the
DeGroote properties.

A muscle is any ``*Muscle`` (or ``*Muscle_Deprecated``) element of the model's ForceSet or (OpenSim 4)
of its ``<components>`` list, e.g. 2D_gait.osim; the ``<defaults>`` templates are not muscles but
give a property a muscle of their type leaves out.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

__all__ = ["OsimMuscle", "is_muscle", "osim_defaults", "osim_muscles"]


def osim_defaults(model: ET.Element) -> dict[str, ET.Element]:
    """Type -> template object of the model's ``<defaults>`` (used for absent properties)."""
    found: dict[str, ET.Element] = {}
    for parent in model.iter("defaults"):
        for child in parent:
            found.setdefault(child.tag, child)
    return found


def is_muscle(element: ET.Element) -> bool:
    return element.tag.endswith("Muscle") or element.tag.endswith("Muscle_Deprecated")


@dataclass(frozen=True)
class OsimMuscle:
    """One muscle element and the ``<defaults>`` template of its type (None without one)."""

    name: str
    kind: str  # the element's tag: Thelen2003Muscle, DeGrooteFregly2016Muscle, ...
    element: ET.Element
    template: ET.Element | None

    @property
    def sources(self) -> list[ET.Element | None]:
        """Where a property is looked up, in order: the muscle, then its template."""
        return [self.element, self.template]

    def find(self, tag: str) -> ET.Element | None:
        """The child ``tag`` of the muscle, else of its template."""
        found = self.element.find(tag)
        if found is None and self.template is not None:
            found = self.template.find(tag)
        return found


def osim_muscles(model: ET.Element) -> list[OsimMuscle]:
    """Every muscle of a parsed model (``<Model>`` element), in file order."""
    templates = osim_defaults(model)
    found = model.findall("ForceSet/objects/*") + model.findall("components/*")
    return [OsimMuscle(e.get("name", ""), e.tag, e, templates.get(e.tag)) for e in found if is_muscle(e)]
