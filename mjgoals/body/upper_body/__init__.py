"""The 3D seated infant upper body: model (MjSpec), skin, touch in both modes, self-collision.

Model card: models/upper_body.md. Plain functions and classes, for the body interface to wrap:
``build_model`` / ``build_spec`` / ``skin`` (:mod:`.model`), ``KinematicTouch`` /
``PhysicsTouch`` (:mod:`.touch`), ``SelfCollision`` (:mod:`.collision`), and the standalone
driver ``UpperBody`` (:mod:`.sim`).
"""

from mjgoals.body.upper_body.collision import BodyGeometry, SelfCollision
from mjgoals.body.upper_body.model import (
    PARTS,
    UPPER_BODY_XML,
    build_model,
    build_spec,
    joint_names,
    joint_ranges,
    rest_posture,
    skin,
)
from mjgoals.body.upper_body.sim import UpperBody
from mjgoals.body.upper_body.touch import KinematicTouch, PhysicsTouch, touch_model

__all__ = [
    "PARTS",
    "UPPER_BODY_XML",
    "BodyGeometry",
    "KinematicTouch",
    "PhysicsTouch",
    "SelfCollision",
    "UpperBody",
    "build_model",
    "build_spec",
    "joint_names",
    "joint_ranges",
    "rest_posture",
    "skin",
    "touch_model",
]
