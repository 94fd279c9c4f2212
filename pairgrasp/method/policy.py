"""The ranking policy, declared once: how an object's candidate grasps (candidates.py's table) and
then a scene's grasps are put in order, and why each one came where it did.

An object's grasps (the candidate table's rows, :func:`order`):

1. **Hard rejects** never come back: a pair whose contacts lie on two segments (two touching
   objects), no collision-free approach, a fingertip that would go down where a neighbour hides
   the space, (strategy hold) a pair held scoring.arm_scale or more from the centre of mass on
   contacts that need more than the safe friction (:meth:`Policy.hopeless`: gravity's turn and
   the squeeze both draw on the one friction; none such held, config.ScoreParams), a wedge
   (:func:`wedge_friction`: both contacts slope the same way along the pads' width by a mean
   angle above scoring.wedge_angle; the squeeze then pushes the object out between the pads,
   toward where it narrows, unless friction holds it), and (strategy robust) pads that would
   meet a slope, an edge or nothing.
2. **The tier**, lexicographic, each part a column of the table:
   - ``depth``: 0 at full depth; 1 the shallow fallback (collision.shallow_fallback, contacts only
     ``fallback_pad_overlap`` inside the fingertips), 2 the flat pass (collision.flat_pass): these
     are searched only when the full-depth search finds nothing within scoring.arm_scale of the
     centre of mass. A grasp whose lever arm (strategy hold) is arm_scale or more counts as 1
     too: held that far from its centre of mass, gravity turns a heavy object out of the pads
     as surely as a grasp on the fingertips lets it slip, and the shallow grasp near the centre
     of mass beats it by its score (a hammer lying down: its handle is too low for the full
     depth);
   - ``friction``: 0 when both contact normals lie within scoring.safe_contact_angle of the
     closing line (the grasp holds with half the friction), 1 otherwise;
   - ``landing``: 1 when a pad lands blind close to the open finger: more than BLIND_SHARE of
     its landing zone is space the camera did not see free, and the pair leaves less than
     collision.landing_room between its contacts and the open fingers (the object may reach on
     beyond its silhouette there, and the fingertip lands on it); or when more than
     collision.unseen_landing of the zone is unseen whatever the room (off by default,
     unseen_landing 1: measured paired it cost more than it saved, see config.CollisionParams);
   - ``pads``: 1 when the pads' first touch lies less than collision.min_touch_inset inside the
     tips or on a patch smaller than collision.min_pad_patch, and collision.thin_penalty is 0;
     with a thin_penalty (the default, 3 points) such a pose stays in its tier and loses that many
     points instead.
3. **The approach** (collision.top_down_first): within a tier, the grasps approached from within
   TOP_DOWN_CONE (20 degrees) of straight down come before those from the side. The pose search
   already takes each pair's most downward free approach first (reach/collision.py); this
   carries the same preference across the pairs. A pair whose top-down poses all collide gets a
   side approach, and its score alone put it before top-down grasps of nearly the same score:
   on round objects (a pear, a can, a ball) grasps tilted at all held 35 of 49 times, those
   from above 175 of 176 (three seeds, nominal). Measured paired: config.CollisionParams.
4. **The strategy's score** (C, A, B or H; robust: C x robustness x gravity factor) minus the
   thin penalty and (strategy hold) the height penalty, higher first: once a pose is found, the
   height between its grasp centre and the estimated centre of mass joins the lever arm,
   scoring.vertical_arm times over (:meth:`Policy.height_penalty`: what B loses by it). Ties go
   to the pose without the thin penalty, then to the order the pairs were examined in (their
   exact score, then their indices).

A scene's grasps (:func:`scene_order`): each object's list keeps its own order; across objects
the tier is (the last resort: contacts less than collision.pad_overlap inside the tips, or
strategy hold's lever arm scoring.arm_scale or more, as in an object's own depth tier; friction
above tan(safe_contact_angle); a pad patch under min_pad_patch), then the scene score

    scene_score = score + CLEARANCE_WEIGHT * min(clearance, CLEARANCE_CAP) / CLEARANCE_CAP
                  - COVERED_WEIGHT * covered - TILT_WEIGHT * (1 - cos(tilt))

capped along each object's list by the grasp before it (clutter.py measures clearance, covered
and tilt).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._common import cross
from ..config import PlanParams
from ..reach.collision import TOP_DOWN_CONE
from .grasps import slippery
from .scoring import centroid_score

# hard rejects: the table's ``status`` column (candidates.py); "" is a grasp
REJECTS = {"two segments": "its contacts lie on two segments (touching objects)",
           "collision": "no collision-free approach at any tilt and depth",
           "widens": "the object reaches out farther below the fingertips than between the pads",
           "hidden": "a fingertip would land where a neighbour hides the space",
           "far": "held scoring.arm_scale or more from the centre of mass on contacts that need "
                  "more than the safe friction",
           "wedge": "both contacts slope the same way along the pads by more than "
                    "scoring.wedge_angle: a wedge the squeeze pushes out between the pads",
           "pads": "its pads would meet a slope, an edge or nothing (robust strategy)"}
DEPTHS = ("full depth", "shallow fallback", "flat pass")

# the scene score's weights (clutter.py): score points
CLEARANCE_CAP = 0.02       # m, room around the fingers that counts in full
CLEARANCE_WEIGHT = 10.0    # points for a grasp with CLEARANCE_CAP of room or more
COVERED_WEIGHT = 50.0      # points an object loses when another lies over all of it
TILT_WEIGHT = 20.0         # points a grasp from the side loses against one from above

# a pad's landing is blind when more than this share of its zone is space no camera saw free
BLIND_SHARE = 0.5


def safe_friction(params: PlanParams) -> float:
    """The friction coefficient above which a grasp is in the second friction tier:
    tan(scoring.safe_contact_angle) with the collision check on, no limit with it off (the
    paper's plain ranking)."""
    return math.tan(params.scoring.safe_contact_angle) if params.collision.enabled else math.inf


def wedge_limit(params: PlanParams) -> float:
    """The friction a wedge may need at most: tan(scoring.wedge_angle) with the collision check
    on, no limit with it off."""
    return math.tan(params.scoring.wedge_angle) if params.collision.enabled else math.inf


def wedge_friction(side_normals: np.ndarray, closing: np.ndarray,
                   approach: np.ndarray) -> np.ndarray:
    """(n,) the friction coefficient a wedge needs: side_normals (n, 2, 2, 3) the outline's
    outward normals behind and ahead of each of a pair's two contacts (normals.side_normals:
    over the pads' half width), closing and approach (n, 3) each pair's unit axes, at right
    angles (a gripper frame's x and z).

    Seen along the approach, each side's slope along the pads' width y = approach x closing is
    the angle atan2(n . y, |n . closing|), signed by the side of y it faces. A contact slopes
    by the smaller of its two sides when both lean the same way, else not at all (a pad beside
    a corner rests on the straight side). The mean of the two contacts' slopes is the wedge:
    when both slope the same way (an off-centre chord of a ball, a bottle's shoulder), the
    pads' squeeze pushes the object along y, toward where it narrows, and friction must carry
    the tangent of that mean or the object slides out between the pads (a pair askew on a
    wedge adds as much to one slope as it takes from the other). Two parallel faces seen askew
    slope opposite ways: their mean is 0, the squeeze turns the object square between the pads
    instead. Returns |tan(mean)| = |sum sin / sum cos| of the two contacts' slopes."""
    axes = np.stack([closing, cross(approach, closing)], axis=2)          # (n, 3, 2): x, y
    xy = side_normals @ axes[:, None]                                   # (n, 2, 2 sides, x y)
    t = xy[..., 1] / np.maximum(np.abs(xy[..., 0]), 1e-12)              # each side's tan
    behind, ahead = t[..., 0], t[..., 1]
    t = np.where(behind * ahead > 0,                    # both sides lean the same way
                 np.where(np.abs(behind) <= np.abs(ahead), behind, ahead), 0.0)      # (n, 2)
    cos = 1.0 / np.sqrt(1.0 + t * t)
    return np.abs((t * cos).sum(axis=1) / cos.sum(axis=1))


def far(lever_arms, arm_scale: float) -> np.ndarray:
    """Held ``arm_scale`` or more from the centre of mass (strategy hold's lever arm, m): the
    fallback's depth tier within an object, the last resort across a scene. NaN (not measured):
    not far."""
    return np.asarray(lever_arms, dtype=float) >= arm_scale


@dataclass(frozen=True)
class Policy:
    """The thresholds of one object's ranking (see the module docstring), from PlanParams."""

    unseen_landing: float
    min_pad_patch: float
    min_touch_inset: float
    thin_penalty: float
    safe_friction: float
    arm_scale: float = math.inf
    top_down_first: bool = False        # PlanParams' default is on (config.CollisionParams)
    weight_centroid: float = 0.0        # w_B of the hold score (its B counts the lever arm)
    vertical_arm: float = 0.0           # scoring.vertical_arm
    wedge_limit: float = math.inf       # tan(scoring.wedge_angle) with the collision check
    landing_room: float = 0.0           # collision.landing_room (0: no blind-room tier)
    opening: float = math.inf           # gripper.max_opening: the fingers' width open

    @classmethod
    def of(cls, params: PlanParams) -> "Policy":
        cp, sp = params.collision, params.scoring
        return cls(cp.unseen_landing, cp.min_pad_patch, cp.min_touch_inset, cp.thin_penalty,
                   safe_friction(params), sp.arm_scale, cp.top_down_first,
                   sp.weight_centroid if sp.strategy == "hold" else 0.0, sp.vertical_arm,
                   wedge_limit(params), cp.landing_room, params.gripper.max_opening)

    def height_penalty(self, lever_arm, height_arm) -> np.ndarray:
        """The points of the hold score that a pose loses to the height between its grasp centre
        and the centre of mass (scoring.vertical_arm of it counted in the lever arm, B on its
        fixed scale arm_scale); 0 where either is not measured."""
        arm = np.nan_to_num(np.asarray(lever_arm, dtype=float))
        if self.vertical_arm <= 0 or not math.isfinite(self.arm_scale):
            return np.zeros(arm.shape)
        full = np.hypot(arm, self.vertical_arm * np.nan_to_num(np.asarray(height_arm, dtype=float)))
        return self.weight_centroid * (centroid_score(arm, self.arm_scale)
                                       - centroid_score(full, self.arm_scale))

    @property
    def grades_landing(self) -> bool:
        """Whether the landing tier can demote anything (unseen_landing below 1, or a room)."""
        return self.unseen_landing < 1.0 or self.landing_room > 0.0

    # each test's verdict on the table's columns (NaN: not measured, never demoted)
    def unseen(self, landing_unseen, width) -> np.ndarray:
        """The landing tier: more than unseen_landing of a pad's landing zone unseen, or a blind
        landing (more than BLIND_SHARE of it unseen) with less than landing_room between the
        contacts and the open fingers ((opening - width) / 2 on each side)."""
        share = np.asarray(landing_unseen, dtype=float)
        room = (self.opening - np.asarray(width, dtype=float)) / 2
        return (share > self.unseen_landing) | ((share > BLIND_SHARE) & (room < self.landing_room))

    def side(self, tilt) -> np.ndarray:
        """From the side: the approach tilted more than TOP_DOWN_CONE (NaN: not searched, no),
        when collision.top_down_first is on."""
        return np.abs(np.nan_to_num(np.asarray(tilt, dtype=float))) > TOP_DOWN_CONE \
            if self.top_down_first else np.zeros(np.shape(tilt), dtype=bool)

    def hopeless(self, lever_arm, mu_required) -> np.ndarray:
        """The far reject: held arm_scale or more from the centre of mass (:func:`far`) on
        contacts that need more than the safe friction. Known before the pose search (a pair's
        arm and normals), so such a pair is never searched."""
        return far(lever_arm, self.arm_scale) & slippery(mu_required, self.safe_friction)

    def wedged(self, mu_wedge) -> np.ndarray:
        """The wedge reject: a wedge (:func:`wedge_friction`) that needs more than wedge_limit.
        Known before the pose search, so such a pair is never searched."""
        return np.asarray(mu_wedge, dtype=float) > self.wedge_limit

    def thin(self, pad_patch, pad_inset) -> np.ndarray:
        return (np.asarray(pad_patch) < self.min_pad_patch) | \
            (np.asarray(pad_inset) < self.min_touch_inset)

    def tiers(self, table, thin=None) -> np.ndarray:
        """(n, 4) int: each row's (depth, friction, landing, pads) tier (``thin``: the rows' thin
        verdicts, when already known)."""
        if thin is None:
            thin = self.thin(table.pad_patch, table.pad_inset)
        depth = np.maximum(table.depth_pass, far(table.lever_arm, self.arm_scale).astype(np.int64))
        return np.column_stack([depth, slippery(table.mu_required, self.safe_friction),
                                self.unseen(table.landing_unseen, table.width),
                                thin & (self.thin_penalty <= 0)]).astype(np.int64)

    def order(self, table) -> np.ndarray:
        """The rows that are grasps (no hard reject), best first."""
        ok = np.flatnonzero(table.status == "")
        thin = self.thin(table.pad_patch, table.pad_inset)
        penalised = table.score - np.where(thin & (self.thin_penalty > 0), self.thin_penalty, 0.0) \
            - self.height_penalty(table.lever_arm, table.height_arm)
        tiers = self.tiers(table, thin)[ok]
        keys = (np.arange(len(ok)), thin[ok], -penalised[ok], self.side(table.tilt[ok]),
                *tiers.T[::-1])
        return ok[np.lexsort(keys)]

    def reason(self, tier, mu: float, landing: float, inset: float, patch: float,
               score: float, where: "Placement" = None) -> str:
        """Why a grasp of tier ``tier`` (depth, friction, landing, pads) with these test values
        (NaN: not measured; ``where``: its lever arm, the pass that found it and its tilt, when
        known) came where it did, in one line."""
        where = where or Placement()
        arm, depth_pass = where.arm, where.depth_pass
        depth, slippery, unseen, _ = (int(t) for t in tier)
        thin = bool(self.thin(patch, inset))
        distant = bool(far(arm, self.arm_scale))
        found = DEPTHS[depth]
        if distant and depth == 1:      # the tier says only that it is not the flat pass
            found = {0: "at full depth", 1: DEPTHS[1]}.get(depth_pass,
                                                            "full depth or shallow fallback")
        parts = [found, f"mu {mu:.2f} {'>' if slippery else '<='} {self.safe_friction:.2f}"]
        if np.isfinite(arm):
            parts.append(f"lever arm {1000 * arm:.0f} mm"
                         + (f" >= {1000 * self.arm_scale:.0f} (the fallback's tier)" if distant else ""))
        if np.isfinite(landing):
            parts.append(f"landing {100 * landing:.0f}% unseen" + (
                (f" > {100 * self.unseen_landing:.0f}%" if landing > self.unseen_landing else
                 f" > {100 * BLIND_SHARE:.0f}% with less than {1000 * self.landing_room:.0f} mm"
                 " between the object and the open fingers") if unseen else ""))
        if np.isfinite(inset):
            parts.append(f"touch {1000 * inset:.1f} mm inside the tips"
                         + (f" < {1000 * self.min_touch_inset:.1f}" if thin else ""))
        if self.side(where.tilt):
            parts.append(f"from the side (tilt {math.degrees(abs(where.tilt)):.0f} deg > "
                         f"{math.degrees(TOP_DOWN_CONE):.0f}: after the top-down ones)")
        pen = self.thin_penalty if thin and self.thin_penalty > 0 else 0.0
        lost = float(self.height_penalty(arm, where.height))
        if lost > 0:
            parts.append(f"grasp centre {1000 * where.height:.0f} mm off the centre of mass's height")
        return (f"tier {tier_name(tier)}: {', '.join(parts)}; score {score:.2f}"
                + (f" - {pen:g}" if pen else "") + (f" - {lost:.2f} (height)" if lost > 0 else ""))

    def row_reason(self, table, row: int) -> str:
        """:meth:`reason` of row ``row`` of a candidate table, or why it was rejected."""
        if table.status[row]:
            extra = f" ({table.pads_reason[row]})" if table.pads_reason[row] else ""
            return "rejected: " + REJECTS[table.status[row]] + extra
        return self.reason(self.tiers(table)[row], table.mu_required[row],
                           table.landing_unseen[row], table.pad_inset[row], table.pad_patch[row],
                           table.score[row], Placement(table.lever_arm[row],
                                                       int(table.depth_pass[row]), table.tilt[row],
                                                       table.height_arm[row]))


@dataclass(frozen=True)
class Placement:
    """Where a grasp sits, for its reason: the lever arm (m), the pass that found it (0 full
    depth, 1 shallow fallback, 2 flat pass) and the approach's tilt (rad); NaN / None: not
    known; the height between the grasp centre and the centre of mass (m)."""

    arm: float = math.nan
    depth_pass: int | None = None
    tilt: float = math.nan
    height: float = math.nan


def tier_name(tier) -> str:
    """'0.0.0.0' style: depth.friction.landing.pads (0 is the best of each)."""
    return ".".join(str(int(t)) for t in tier)


def scene_tiers(grasps, pad_overlap: float, safe_friction: float, min_pad_patch: float,
                gripper, arm_scale: float = math.inf) -> np.ndarray:
    """(G, 3) int: a scene's grasps' (last resort, friction, thin patch) tier; the last resort:
    contacts on the fingertips, or (strategy hold) a lever arm of ``arm_scale`` or more, as in
    an object's own depth tier."""
    last = (gripper.tip_depth + grasps.depth_offsets < pad_overlap - 1e-9) \
        | far(grasps.lever_arms, arm_scale)
    thin = grasps.pad_patches < min_pad_patch          # nan (not measured): not thin
    return np.column_stack([last, grasps.slippery(safe_friction), thin]).astype(np.int64)


def scene_order(tiers: np.ndarray, scene_scores: np.ndarray) -> np.ndarray:
    """The scene's grasps, best first: by tier, then scene score, then their order."""
    return np.lexsort((np.arange(len(scene_scores)), -scene_scores, *np.asarray(tiers).T[::-1]))


def capped_along(scene_scores: np.ndarray, owners: np.ndarray) -> np.ndarray:
    """Each object's grasps' scene scores capped by the grasp before it of the same object (so no
    object's later grasp passes its earlier one)."""
    out = np.array(scene_scores, dtype=float)
    for k in np.unique(owners):
        at = np.flatnonzero(owners == k)
        out[at] = np.minimum.accumulate(out[at])
    return out
