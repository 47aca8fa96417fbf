"""Parameter types the flows share, read from the registries (names are defined once there).

Prefect turns them into the enums of a deployment's Run form, so a refiner registered through the
``autoseg.refiners`` entry point (:mod:`autoseg.refine.registry`) or a class set added to
``autoseg/data/classes.yaml`` (:func:`autoseg.classes.class_sets`) can be chosen there and from
the CLI without editing either.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal, TypeAlias

from autoseg.classes import class_sets
from autoseg.refine.registry import refiner_choices

if TYPE_CHECKING:  # the names are known at run time only: to a type checker they are strings
    Refiner: TypeAlias = str
    ClassSet: TypeAlias = str
else:
    Refiner = Literal[tuple(refiner_choices())]  # the refiner registry
    ClassSet = Literal[tuple(class_sets())]  # classes.yaml's class_sets
