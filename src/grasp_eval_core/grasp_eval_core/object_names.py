"""Short human names of the study objects, for tables and plots."""
from __future__ import annotations

_NAMES: dict[str, dict[int, str]] = {
    "ycbv": {
        1: "Master chef can", 2: "Cracker box", 3: "Sugar box", 4: "Soup can",
        5: "Mustard bottle", 6: "Tuna fish can", 7: "Pudding box", 8: "Gelatin box",
        9: "Potted meat can", 10: "Banana", 11: "Pitcher base", 12: "Bleach", 13: "Bowl",
        14: "Mug", 15: "Power drill", 16: "Wood block", 17: "Scissors", 18: "Large marker",
        19: "Large clamp", 20: "Extra large clamp", 21: "Foam brick",
    },
    "lmo": {
        1: "Ape", 5: "Can", 6: "Cat", 8: "Driller", 9: "Duck", 10: "Egg box", 11: "Glue",
        12: "Hole puncher",
    },
}


def object_name(dataset: str, obj_id: int) -> str:
    """Short name of an object (e.g. ``object_name("ycbv", 5) == "Mustard bottle"``);
    ``"obj N"`` for an object or dataset without a name here."""
    return _NAMES.get(dataset.lower(), {}).get(int(obj_id), f"obj {obj_id}")
