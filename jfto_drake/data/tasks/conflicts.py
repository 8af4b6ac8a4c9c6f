"""Per-task notes on which human grasps conflict with which part of the motion (the design).

Each demonstration's human grasp is drawn from a family of places a person holds the
object (``specs``: ``human``) and kept only when the Piper reaches it at rest (IK within
joint limits with 0.1 rad to spare, gripper 3 mm clear of the scene cloud): every human
grasp is feasible at frame 0. The motion itself is designed around the *reference* grasp,
so the human grasps break later, at the phase where the motion turns the wrist (pour,
strikes, strokes, lobes). The measured first failing phase per grasp is in ``task.json``
``extra.grasp_conflicts.measured`` (written by the generator, ``reach.follow_demo``) and
the table in ``data/README_tasks.md`` (``python -m jfto_drake.data.tasks.reach``).
"""
from __future__ import annotations

GRASP_CONFLICTS: dict[str, str] = {
    "hammer": "Humans hold the handle near its end, across it or wrapped round the end, at the roll they like. "
              "The hammer lies on its side on a tool rest, the handle end over the edge, so these grasps are "
              "reachable at rest; bringing the hammer up and over the nail (phase ~0.15-0.45) turns the wrist, "
              "and most run into a joint limit or need a wrist flip (a joint jump). The reference grasp holds the "
              "handle end along the handle, so the strikes are wrist pitches.",
    "cup": "Humans grasp the body from the side at any roll of the hand. Reachable at rest from the robot's side; "
           "the pour (a 95-115 deg roll toward the bowl, phase ~0.3-0.6) then needs more wrist roll than the Piper "
           "has for most of them. The reference grasp closes across the body 30-35 deg down, so the pour is a "
           "pure wrist roll within range.",
    "saw": "Humans hold the grip across its thickness, the hand from behind or above. The saw stands on the rear "
           "of its teeth and the heel of its handle on a tool rest; the grasps are reachable there, but turning "
           "the saw toward the cut just after lifting it (phase ~0.18-0.2) swings most of these grippers down "
           "into the tool rest, the others into joint limits. The reference grasp holds the grip with the "
           "approach along the blade.",
    "figure8": "Rim pinches anywhere on the human's reachable side of the bowl, from above or tilted out: reachable "
               "at rest, but on the figure-eight's lobes (phase ~0.1-0.3) most run into joint limits. The "
               "reference pinch is on the near rim, 60 deg down.",
    "drill": "Humans hold the pistol grip across it. The drill stands upright on a stand; the grasps are "
             "reachable there, and about half fail when the drill is tilted toward the foam and pushed "
             "(phase ~0.15-0.3: joint limits). The reference grasp pinches the body from behind, approach along "
             "the bit, so drilling is a push along the approach.",
    "solder": "Pencil grasps across the handle's overhanging end, at any angle round it. The iron lies on its "
              "switch ridge and finger guard on a tool rest; reachable there, and every one fails when the iron "
              "is turned tip-down toward the holder (phase ~0.13-0.29). The reference grasp holds the handle's "
              "back end along the iron, so the insertion is a push along the approach.",
    "metertape": "Pinches across the case (closing along the reel axis), from top-down toward the side. Reachable "
                 "at rest; a few hit joint limits at the far end of the carry (|y_W| ~ 0.2 m, phase ~0.2-0.4). The "
                 "reference grasp pinches the case 60 deg down from the robot's side.",
    "metertape_multimodal": "Same grasps as metertape: reachable at rest; on the lower, longer detours round the "
                            "obstacle nearly all hit joint limits or bring the gripper onto the obstacle "
                            "(phase ~0.15-0.5).",
}
