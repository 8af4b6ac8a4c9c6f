"""Settings of the execution simulation: one dataclass, one place for defaults."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SimCfg:
    """Simulation settings (SI units).

    Contact (``contact_model="hydroelastic_with_fallback"``, SAP): the finger pads and the
    table are *compliant hydroelastic*; the object is compliant when it is one convex
    piece (a point cloud's hull) and *rigid hydroelastic* when it is several convex
    pieces of its mesh (thin wall chunks have no room for a pressure field); the task's
    other fixtures are rigid hydroelastic, except those the task's tool goes into
    (``soft_fixture_modulus_Pa``: compliant). A grasp between two flat pads makes a pressure
    patch per finger, so it resists torsion about the closing axis; with point contact
    each pad touches at one point, there is no torsional friction and a grasped object
    swings about the finger axis. Rigid-rigid pairs (object on a fixture) and the robot's
    links fall back to point contact.

    Grip: each finger pushes with ``grip_force_N`` (its actuator saturates there), pad
    friction ``friction`` (rubber-like, mu = 1). Holding needs the friction 2 mu F to carry
    the object's weight and the torsional friction of the two pad patches to carry the
    gravity torque about the closing axis, which grows with the distance from G to the
    object's centre of mass.
    """

    time_step_s: float = 4e-3
    """Discrete MultibodyPlant step (SAP). 4 ms: on the eight final plans it gives the same
    held / within-target verdicts as 1 ms and 2 ms, slip within ~0.1 cm and 2 deg of them,
    at about 4x less wall time than 1 ms (``benchmarks/bench_sim.py --set time_step_s=...``);
    SAP's implicit contact and PD stay stable there."""
    arm_damping: float = 0.3
    """Viscous joint damping of the arm joints, N m s/rad."""
    finger_damping: float = 5.0
    """Viscous damping of the finger joints, N s/m."""
    torque_limit_Nm: tuple[float, ...] | None = None
    """Arm torque limits (6,); None: the robot model's effort limits."""
    grip_force_N: float = 20.0
    """Force per finger while closed (the finger actuators saturate at this): the robot
    model's finger effort limit (20 N, an assumption of models/piper/README.md)."""
    kp_arm: tuple[float, ...] = (800.0, 800.0, 800.0, 200.0, 200.0, 200.0)
    """Proportional gains of the joint PD (implicit in SAP), N m/rad."""
    kd_arm: tuple[float, ...] = (40.0, 40.0, 40.0, 8.0, 8.0, 8.0)
    """Derivative gains, N m s/rad."""
    couple_fingers: bool = True
    """Couple the two finger joints (SAP coupler constraint) so they move symmetrically."""
    payload_feedforward: bool = True
    """Include the grasped object (at the planned grasp) in the inverse-dynamics feedforward
    from the start of the plan (``controller.py``)."""
    kp_finger: float = 4000.0
    kd_finger: float = 40.0
    a_max: tuple[float, ...] = (6.0, 6.0, 6.0, 12.0, 12.0, 12.0)
    """Joint acceleration limits used to time the plan, rad/s^2."""
    v_scale: float = 0.5
    """Fraction of the robot's velocity limits used when timing the plan."""
    friction: float = 1.0
    """Coulomb friction of the finger pads on the object (rubber pads); the task's
    ``object_friction`` replaces it (``job.object_physics``)."""
    support_friction: float = 0.5
    object_mass_kg: float = 0.2
    """Object mass, kg, when neither the task (``task.json`` ``object_mass_kg``) nor
    ``jfto simulate --mass`` gives one (``job.object_physics``)."""
    object_inertia_kg_m2: tuple | None = None
    """(3, 3) rotational inertia about the centre of mass in O's axes, kg m^2 (the task's
    ``object_inertia_kg_m2``); None: from the closed mesh (else the convex hull) at uniform
    density. The centre of mass is the mesh's at uniform density either way."""
    convex_pieces: bool = True
    """Collision shape from the mesh's convex pieces (``object_shape.convex_pieces``); False:
    one convex hull (fatter than a non-convex object)."""
    piece_size_m: float = 0.025
    """Patch size of the pieces of concave mesh components (thin shells)."""
    max_sagitta_m: float | None = 0.002
    """A patch's hull may reach at most this far out of the real solid, else it is split
    (``object_shape.convex_pieces``); None: fixed-size patches (the cup's hull chunks then
    reach 7 mm into its bore, the solder holder's 6.6 mm into the tube the iron enters)."""
    soft_fixture_modulus_Pa: dict = field(default_factory=lambda: {"foam_block": 5e4, "iron_holder": 1e4})
    """Hydroelastic modulus (Pa) of the task fixtures that yield, applied when the task names
    the fixture in an intended tool contact (``task.json`` ``extra.contact_phases``): the
    demonstrated contact is part of the task and every demonstration goes into the fixture,
    so a rigid one is a wall the task cannot be done against. The drill's bit goes 4 cm into
    the foam block: 5e4 Pa is in the range of flexible polyurethane foam's compressive
    modulus (~1e4-1e5 Pa). The soldering iron seats 4.5-5.8 mm into its holder's tube in the
    12 demonstrations (measured against the holder's convex pieces): a bench holder is a
    loose coil spring the iron slides into by hand; 1e4 Pa makes the seating cost ~3 N in
    simulation. This value was chosen after the foam's 5e4 Pa gave 5.7 N, which turned the
    iron 15 deg in the grip (the final solder plan): the real holder's stiffness decides
    which is right. Both moduli are assumptions (no datasheet of the task's foam or holder). The other
    fixtures stay rigid: the saw's wood block (the saw rides on it, 8 N in simulation) and the
    nail (steel; the 12 demonstrations come within 0.3-5.8 mm of it without going in, and
    the hammer plans pass 6 mm above it: nothing to yield)."""
    intended_contact_margin_s: float | None = None
    """Slack around each intended contact window (the phases of ``contact_phases`` mapped to
    the plan's waypoint times); None: one plan waypoint interval."""
    hydroelastic_modulus_Pa: float = 2e6
    resolution_hint_m: float = 0.01
    hunt_crossley_dissipation: float = 10.0
    open_wide: bool = True
    """Approach with the fingers fully open when that is clear of the object and the scene
    at the grasp and along the approach (``demo_plans.gripper_penetration`` <= 1 mm), else
    with the plan's ``opening``: a planned opening a few mm wider than the part leaves no
    margin for the 1-2 mm the arm lags its reference during the approach."""
    pregrasp_distance_m: float = 0.06
    """Back-off of the pre-grasp pose along -z of G (the approach direction)."""
    settle_s: float = 0.3
    approach_s: float = 1.0
    close_s: float = 0.6
    """Least time from the start of closing to the start of the plan; at least the ramp
    (``open / close_speed_mps``) plus ``close_settle_s``."""
    close_speed_mps: float = 0.1
    """Rate at which the commanded opening shrinks (both fingers together; the model's
    finger joints are limited to 0.1 m/s each). A step command instead slams the first
    finger into the object at ~1 m/s and pushes it before the other finger arrives."""
    close_settle_s: float = 0.3
    hold_s: float = 0.5
    record_hz: float = 50.0
    scene_voxel_m: float = 0.015
    """Edge of the boxes the scene cloud becomes (fixtures); 0 disables them."""
    max_scene_boxes: int = 1500
    drop_distance_m: float = 0.03
    """The object counts as dropped once it moves this far from its grasped pose in G."""
    extra: dict = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"kp": np.asarray(self.kp_arm, float), "kd": np.asarray(self.kd_arm, float),
                "a_max": np.asarray(self.a_max, float)}
