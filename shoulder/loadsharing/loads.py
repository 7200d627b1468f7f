"""Inverse dynamics of the model, with external loads.

Pinocchio's RNEA gives the generalised force τ(q, v, a) that the joints' actuators,
constraints and contacts must supply; gravity acts along the thorax's −y axis
(``model.pin_model.gravity``). External loads (a mass held in the hand, a force at
a point of a body) are given as :class:`PointForce` and enter RNEA as external
forces, so τ is what the muscles, the constraints and the GH joint must supply.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.model import GRAVITY_M_S2, Model


@dataclass(frozen=True)
class PointForce:
    """A force ``force_N`` (3,) N in the world (thorax) frame, applied at ``point`` (3,) m.

    ``body`` names a body or any frame of the model (``"hand"``, a landmark, ...); ``point`` is
    expressed in that frame.
    """

    body: str
    point: np.ndarray
    force_N: np.ndarray


def hand_point(model: Model) -> tuple[str, np.ndarray]:
    """Where a mass held in the hand acts: (``"radius"``, position in the radius frame, m).

    The midpoint of the radial and ulnar styloids (DAS4 markers RS and US), taken at
    the neutral configuration, moved ``shoulder.model.HAND_OFFSET_M`` (8 cm, scaled
    with the subject) further along the forearm's long axis, from the elbow centre
    toward the wrist: about the middle of the palm (hand length about 0.19 m for a
    1.79 m male; de Leva 1996). It is also the model frame ``hand``.
    """
    return "radius", np.asarray(model.p_radius_hand)


def held_mass_force(model: Model, mass_kg: float) -> PointForce:
    """The weight of a mass held in the hand, as a :class:`PointForce`."""
    if not np.isfinite(mass_kg) or mass_kg < 0:
        raise ValueError(f"hand_mass_kg={mass_kg!r}: must be a non-negative number of kilograms")
    body, point = hand_point(model)
    return PointForce(body=body, point=point, force_N=np.array([0.0, -GRAVITY_M_S2 * mass_kg, 0.0]))


def load_application(model: Model, load: PointForce) -> tuple[int, np.ndarray]:
    """The joint a load acts on and its point in that joint's frame (m)."""
    try:
        fid = model.frame_id(load.body)
    except KeyError:
        raise ValueError(f"PointForce on {load.body!r}: no such body or frame in the model") from None
    frame = model.pin_model.frames[fid]
    return frame.parentJoint, frame.placement.act(np.asarray(load.point, float))
