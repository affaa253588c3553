"""The tracker's own table of human body proportions (fractions of stature H).

The tracker uses this table for two things only: the *average* templates of the first frame
(head crust, torso template, limb template radii) and the priors of the Bayesian network
(``tracker.bayes_net``). It is never fitted to the bench's subjects.

Sources
-------
Segment lengths, as fractions of stature, are Drillis & Contini (1966) as tabulated by
D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed. (2009), Fig. 4.1.
The heights of the landmarks above the floor read from that figure:

===================  =======  ==============================================
landmark             height   used for
===================  =======  ==============================================
top of head          1.000
chin                 0.870    the model's neck joint (top of the model torso)
shoulder (acromion)  0.818    (cross-check: model shoulder = centroid + 0.69·λT2)
hip (trochanter)     0.530    the model's hip joint (bottom of the model torso)
knee                 0.285
ankle                0.039
===================  =======  ==============================================

so head (neck joint to top) = 0.130, torso (hip to neck) = 0.340, thigh = 0.245,
calf = 0.246, upper arm 0.186, forearm 0.146, hand 0.108, foot length 0.152, shoulder
width 0.259, hip width 0.191 (all Winter). The model places the shoulder joints at
±d_shoulder·λT1 (``BodyModel``, ``body.D_SHOULDER`` = 1.36), so the shoulder width fixes the
average torso's λT1 = 0.259 / (2·1.36) H (``TORSO_HALF_FRACTION``).

Widths (radii) are not in Winter's figure. They only size the first frame's templates (the
tracker measures every width from the data, paper 4.2), so approximate values suffice:
radius = circumference / (2π) of the median adult circumferences of the ANSUR II survey
(Gordon et al. 2014; male medians: head breadth 15.5 cm, chest depth 25 cm, biceps 31 cm,
forearm 28 cm, thigh 58 cm, calf 38 cm, stature 175.6 cm), divided by that stature and
rounded. They are documented approximations, not fitted to anything.

The spread of the proportions between people (``LENGTH_CV``) is the coefficient of variation
of segment length relative to stature; about 4-5 % in anthropometric surveys (e.g. ANSUR II
segment lengths / stature); we use 0.045.
"""

from __future__ import annotations

from types import MappingProxyType

from .body import D_SHOULDER, BodyModel

__all__ = ["LENGTH_FRACTION", "RADIUS_FRACTION", "TORSO_HALF_FRACTION", "ANKLE_HEIGHT_FRACTION",
           "HAND_LENGTH_FRACTION", "FOOT_LENGTH_FRACTION", "LENGTH_CV", "WIDTH_CV", "WIDTH_CAP", "LENGTH_FLOOR", "REFERENCE_STATURE_M",
           "average_body"]

#: Full part lengths (joint to joint; head: neck joint to top) as fractions of stature.
LENGTH_FRACTION = MappingProxyType({
    "head": 1.000 - 0.870,
    "torso": 0.870 - 0.530,
    "upper_arm": 0.186,
    "lower_arm": 0.146,
    "thigh": 0.530 - 0.285,
    "calf": 0.285 - 0.039,
})

#: Radii of the round parts as fractions of stature (ANSUR II circumferences / 2π / stature).
RADIUS_FRACTION = MappingProxyType({
    "head": 0.155 / 2 / 1.756,          # half the head breadth
    "upper_arm": 0.31 / 6.2832 / 1.756,
    "lower_arm": 0.28 / 6.2832 / 1.756,
    "thigh": 0.58 / 6.2832 / 1.756,
    "calf": 0.38 / 6.2832 / 1.756,
})

#: Torso half-depth (x) and half-width (y) as fractions of stature: the chest depth, and the
#: shoulder width through the model's own shoulder factor (``body.D_SHOULDER``), so that the
#: average body's shoulders lie the table's shoulder width apart. (Until issue 12 the width used
#: 1.44, because the acquisition's torso growth followed the average's width: with 1.36 it grew
#: to the width cap at the chest and stopped short; ``acquisition.fit_torso`` now measures the
#: width across the body and bounds the growth by the hull's own runs.)
TORSO_HALF_FRACTION = (0.25 / 2 / 1.756, 0.259 / (2 * D_SHOULDER))

ANKLE_HEIGHT_FRACTION = 0.039          # Winter: ankle joint above the floor
HAND_LENGTH_FRACTION = 0.108           # Winter: wrist to fingertip
FOOT_LENGTH_FRACTION = 0.152           # Winter: heel to toe
LENGTH_CV = 0.045                      # between-person spread of length / stature
#: between-person spread of widths (breadths, depths, limb radii) relative to stature: about
#: 8 % (ANSUR II chest breadth / stature and limb circumferences / stature, rounded up).
#: Acquisition lets no width grow beyond ``WIDTH_CAP`` = 1 + 3·WIDTH_CV times the average
#: of the stature: the visual hull's ghost volume beside the torso and limbs is as full as
#: flesh and would otherwise be grown into.
WIDTH_CV = 0.08
WIDTH_CAP = 1.0 + 3.0 * WIDTH_CV
#: Acquisition grows the torso to at least ``LENGTH_FLOOR`` = 1 - 3·LENGTH_CV times the average
#: length of the stature whatever the fill (``acquisition.fit_torso``, switch
#: ``torso_length_floor``): the fill-driven growth stopped at the waist, which is narrower than the
#: chest the cross-section had grown to (a walk's first frame: 0.28 m of a 0.62 m torso)
LENGTH_FLOOR = 1.0 - 3.0 * LENGTH_CV
REFERENCE_STATURE_M = 1.70             # an average adult, for noise levels in metres


def average_body(stature_m: float = REFERENCE_STATURE_M) -> BodyModel:
    """Returns the BodyModel of an average person of the given stature (m) from this table."""
    H = float(stature_m)
    lam = []
    for part in ("torso", "head", "l_upper_arm", "r_upper_arm", "l_lower_arm", "r_lower_arm",
                 "l_thigh", "r_thigh", "l_calf", "r_calf"):
        key = part[2:] if part[:2] in ("l_", "r_") else part
        half_len = LENGTH_FRACTION[key] * H / 2.0
        if key == "torso":
            a, b = TORSO_HALF_FRACTION
            lam.append((a * H, b * H, half_len))
        else:
            r = min(RADIUS_FRACTION[key] * H, half_len)
            lam.append((r, r, half_len))
    return BodyModel(lam=tuple(lam))
