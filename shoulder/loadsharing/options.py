"""Options of load sharing: the GH law, the thorax contact, the cost, the solver's tolerances."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from shoulder.joint import NATIVE, GlenoidCap, HertzContact, JointGeometry
from shoulder.joint.glenoid import rim_cone_facets_for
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

    joint: JointGeometry = NATIVE
    """The GH joint of the solve (:mod:`shoulder.joint.glenoid`): its contact law (the clearance law's
    clearance, K and n) and its glenoid cap (the rim the reaction must stay inside with ``stability``)."""
    contact: HertzContact | None = None
    """A contact law that replaces the joint's: the joint's rim and orientation are then carried over to
    this law's sphere (head radius + clearance). None: the joint's own."""
    stability: bool = True
    """Keep the GH reaction inside the glenoid rim at every frame, for both laws (docs/loadsharing.md,
    "Stability"). False: the unbounded spherical socket of Quental et al. (2016)."""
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
    rim_cone_facets: int | None = None
    """Facets of the polyhedral rim cone; None: the fewest whose cone is within ``rim_cone_tolerance`` of
    the rim (:func:`~shoulder.joint.glenoid.rim_cone_facets_for`)."""
    rim_cone_tolerance: float = 0.02
    rim_cone_max_ratio: float = 1.0
    """Narrow the rim cone to this stability ratio (1: the rim itself)."""
    progress: bool = False
    workers: int | None = None
    """Processes that solve the motion's segments (:func:`segments`) at once: None for every core this
    process may use (``os.sched_getaffinity``), 1 to stay in this process. Workers are forked, so only on
    Linux and never from a daemon process (a Dask worker); elsewhere the segments are solved one after the
    other. The results do not depend on it (docs/loadsharing.md, "Segments and workers")."""

    def __post_init__(self):
        if not isinstance(self.joint, JointGeometry):
            raise TypeError(f"Options.joint={self.joint!r}: use shoulder.NATIVE, OSTEOARTHRITIC, ANATOMICAL_TSA or a JointGeometry")
        if self.contact is not None and not isinstance(self.contact, HertzContact):
            raise TypeError(f"Options.contact={self.contact!r}: a HertzContact, or None for the joint's")
        if not 0.0 < self.rim_cone_max_ratio <= 1.0:
            raise ValueError(f"Options.rim_cone_max_ratio={self.rim_cone_max_ratio!r}: a stability ratio in (0, 1]")

    @property
    def geometry(self) -> JointGeometry:
        """The joint the solve uses: ``joint``, or its rim and orientation on ``contact``'s sphere."""
        if self.contact is None or self.contact == self.joint.contact:
            return self.joint
        c = self.joint.cap
        cap = GlenoidCap.for_contact(self.contact, height_m=c.height_m, width_m=c.width_m, version_rad=c.version_rad, inclination_rad=c.inclination_rad)
        return JointGeometry(name=f"{self.joint.name} rim on the given contact law", contact=self.contact, cap=cap, source=self.joint.source)

    @property
    def law(self) -> HertzContact:
        """The contact law of the solve (``geometry.contact``)."""
        return self.contact if self.contact is not None else self.joint.contact

    @property
    def facets(self) -> int:
        """Facets of the rim cone of the solve's cap."""
        if self.rim_cone_facets is not None:
            return int(self.rim_cone_facets)
        return rim_cone_facets_for(self.geometry.cap, self.rim_cone_tolerance)

