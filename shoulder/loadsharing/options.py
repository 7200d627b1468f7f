"""Options of load sharing: the GH law, the thorax contact, the cost, the solver's tolerances."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from shoulder.joint import GlenoidCap, HertzContact
from shoulder.loadsharing.loads import PointForce


class GH(enum.Enum):
    """The glenohumeral joint law."""

    IDEAL = "ideal"
    CLEARANCE = "clearance"


class ThoraxContact(enum.Enum):
    """Whether the scapulothoracic contact can pull (bilateral) or only press (unilateral)."""

    BILATERAL = "bilateral"
    UNILATERAL = "unilateral"


class Weighting(enum.Enum):
    """Weights of the squared activations in the cost."""

    UNIFORM = "uniform"
    VOLUME = "volume"  # w ∝ F0·L0 (muscle volume), normalised to mean 1


class HertzStart(enum.Enum):
    """Where the Hertz iteration of a frame starts (a segment's first frame always starts from the ideal solution)."""

    EXTRAPOLATED = "extrapolated"
    """From the segment's last converged head positions (up to four), extrapolated by the polynomial through them."""
    PREVIOUS = "previous"
    """From the previous frame's converged head position."""
    IDEAL = "ideal"
    """From the frame's own ideal solution mapped through the inverse Hertz law (one more QP and geometry evaluation)."""


@dataclass(frozen=True)
class Options:
    """Options of :func:`solve`. Physical parameters are SI; their names say so."""

    contact: HertzContact = field(default_factory=HertzContact)
    thorax_contact: ThoraxContact = ThoraxContact.UNILATERAL
    conoid: bool = True
    conoid_weight: float = 1e-8
    weighting: Weighting = Weighting.UNIFORM
    emg: dict | None = None
    reserves: bool = False
    reserve_weight: float = 1e4
    hand_mass_kg: float = 0.0
    loads: tuple[PointForce, ...] = ()
    tolerance_m: float = 1e-7
    residual_tolerance_Nm: float = 1e-6
    max_iterations: int = 50
    proximal_weight: float = 1e-6
    hertz_start: HertzStart = HertzStart.EXTRAPOLATED
    qp_eps_abs: float = 1e-10
    qp_eps_rel: float = 1e-12
    qp_rho: float = 1e-8
    """ProxSuite's primal proximal parameter ρ (docs/loadsharing.md, "One QP per study")."""
    rim_cone: GlenoidCap | None = None
    """A :class:`shoulder.joint.glenoid.GlenoidCap`: with the ideal law, keep the GH reaction inside its rim's
    cone (polyhedral, ``rim_cone_facets`` facets, narrowed to ``rim_cone_max_ratio``)."""
    rim_cone_facets: int = 16
    rim_cone_max_ratio: float = 1.0
    progress: bool = False
    workers: int | None = None
    """Processes that solve the motion's segments (:func:`segments`) at once: None for every core this
    process may use (``os.sched_getaffinity``), 1 to stay in this process. Workers are forked, so only on
    Linux and never from a daemon process (a Dask worker); elsewhere the segments are solved one after the
    other. The results do not depend on it (docs/loadsharing.md, "Segments and workers")."""

