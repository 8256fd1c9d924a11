"""The study's objects and grippers, written out once (the paper, Sec. IV)."""
from __future__ import annotations

# The seven YCB-V objects of DOPE's selection and the eight LM-O objects.
YCBV_OBJECTS: tuple[int, ...] = (2, 3, 4, 5, 8, 9, 12)
LMO_OBJECTS: tuple[int, ...] = (1, 5, 6, 8, 9, 10, 11, 12)
STUDY_OBJECTS: dict[str, tuple[int, ...]] = {"ycbv": YCBV_OBJECTS, "lmo": LMO_OBJECTS}

# The two grippers, in the order tables and plots list them.
GRIPPERS: tuple[str, ...] = ("parallel", "underactuated")
