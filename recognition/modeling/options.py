"""The modeling stage's switches: each sub-step that a caller may turn off to measure
what it gives (the tests and benchmarks do; a user has no reason to)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from autosweep_cad.graph import Part

__all__ = ["ModelingOptions"]


@dataclass(frozen=True)
class ModelingOptions:
    """All on by default, which is the stage as the README describes it.

    ``contact_placement``: touching parts are brought to one depth
    (:func:`recognition.modeling.assembly.place_by_contact`); off, each stays at the depth
    its own profile gave it.
    ``legs``: a straight profile-less part stands on its parent's end face, parallel to
    its axis (:func:`recognition.modeling.attachments.fit_leg`); off, it is lifted as a
    handle.
    ``coaxial_carry``: a wide profile-less body centred on its parent's axis carries
    that axis on (:func:`recognition.modeling.attachments.coaxial_ends`).
    ``coaxial``: a part whose straight axis lines up with a touching part's is placed on
    that axis, a stem hidden under it carried on to meet it, and the two snapped onto one
    line and recorded as coaxial (:mod:`recognition.modeling.relations`); off, touching
    parts are placed by their contact alone.
    ``leg_relations``: straight legs of one parent that are nearly parallel are made
    parallel, their feet put on one floor, and both recorded
    (:func:`recognition.modeling.relations.legs_relations`); off, each leg keeps its own fit.
    ``recentre``: a curved axis's frames are moved to the middle of the mask across the
    axis and smoothed, iterated with the sizes (:func:`recognition.modeling.sweep.recentred`);
    off, the frames stay on the lifted skeleton.
    ``plane_search``: a curved axis is lifted onto the plane about the profile's axis
    whose sweep has the steadiest sizes; off, onto the first candidate (the plane that
    faces the camera).
    ``occlusion``: what hides a straight body's outline is not taken for it: the other
    parts' pixels do not cut its sections short (a mug's handle seen in front of it),
    and the end face it starts from, seen from above, does not widen the sections just
    behind it (:func:`recognition.modeling.sweep.sweep_axis`); off, each section is the
    body's own mask's run.
    ``spout_openings``: a curved round tube swept from its own profile that leaves a
    straight round body (a spout seen with its opening) is hung from that body in the
    plane its opening's normal gives
    (:func:`recognition.modeling.attachments.spouts_from_openings`); off, it keeps the
    sweep from its profile.
    ``side_tilt``: a straight round body seen from the side is tilted out of the plane
    facing the camera by as much as its round ends' arcs show
    (:func:`recognition.modeling.side_view.fit_side_view`); off, it lies in that plane.
    ``rim_focal``: with no focal length given, the far rims of the straight round bodies
    seen with their profile may give it (:func:`recognition.modeling.focal.rim_focal`);
    off, a rectangle's vanishing points or the typical camera's. The network's masks
    turn it off (``fit_mask_set(network=True)``, ``autosweep eval --masks predicted``):
    their outlines are a few pixels off where the rim is read to a fraction of one, and
    on the benchmark set with the network's masks it raised the median focal error from
    22.6% to 25.8%.
    ``box_focal``: with no focal length given, the straight boxes seen with their end
    face may give it from their whole outline, fitted at each trial FoV
    (:func:`recognition.modeling.focal.box_focal`); off, their end faces' vanishing
    points. The network's masks turn it off too (:meth:`for_masks`): on the benchmark
    set with the network's masks it raised the median 3D error from 5.82% to 5.96%
    (boxes 4.76% to 5.94%), and the previous release's vanishing points are kept there.
    ``review``: called on each part once its sweep is valid, before the graph's rules
    judge it; what it returns is modeled instead (a test injects a broken part here).
    ``bend_plane``: a diagnostic, not a switch: the normal (camera frame) of the one
    plane a curved body is lifted onto, seen from the side or swept from its profile,
    instead of the planes searched (``bench/bench_bent_bars.py --true-plane`` gives the
    true one, to tell what the choice of plane costs).
    """

    contact_placement: bool = True
    legs: bool = True
    coaxial_carry: bool = True
    coaxial: bool = True
    leg_relations: bool = True
    recentre: bool = True
    plane_search: bool = True
    occlusion: bool = True
    spout_openings: bool = True
    side_tilt: bool = True
    rim_focal: bool = True
    box_focal: bool = True
    review: Callable[[Part], Part] | None = None
    bend_plane: tuple[float, float, float] | None = None

    @classmethod
    def for_masks(cls, network: bool) -> ModelingOptions:
        """The stage as it runs on the user's or true masks, or (``network``) on masks the
        network predicted at least in part: no focal length read from fine outline cues
        (``rim_focal``, ``box_focal``) there."""
        return cls(rim_focal=not network, box_focal=not network)
